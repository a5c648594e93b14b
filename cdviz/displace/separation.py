"""Convex polygons and the separating-axis signed distance between them (batched numpy).

The bound is the largest gap over the edge normals of both polygons: a lower
bound of the true distance between separated convex polygons, so a constraint
on it is conservative. Its gradient in a rigid pose change (dx, dy, dtheta) of
the moving polygon is analytic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry


@dataclass
class Convex:
    """A convex polygon with counter-clockwise vertices and outward edge normals."""

    vertices: np.ndarray  # (V, 2)
    normals: np.ndarray  # (V, 2); normal k belongs to edge vertices[k] -> vertices[k + 1]


def convex(points: np.ndarray) -> Convex:
    """The :class:`Convex` of a convex ring (V, 2), either orientation, closed or not."""
    v = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(v) > 1 and v[0, 0] == v[-1, 0] and v[0, 1] == v[-1, 1]:
        v = v[:-1]
    nxt = np.concatenate([v[1:], v[:1]])
    if np.sum(v[:, 0] * nxt[:, 1] - nxt[:, 0] * v[:, 1]) < 0:
        v = v[::-1]
        nxt = np.concatenate([v[1:], v[:1]])
    edge = nxt - v
    length = np.hypot(edge[:, 0], edge[:, 1])
    keep = length > 1e-12
    v, edge, length = v[keep], edge[keep], length[keep]
    normals = np.column_stack([edge[:, 1], -edge[:, 0]]) / length[:, None]
    return Convex(v, normals)


def polygon_convex(polygon: BaseGeometry) -> Convex:
    """The :class:`Convex` of a convex shapely polygon's exterior."""
    return convex(shapely.get_coordinates(polygon.exterior))


def pad(array: np.ndarray, size: int) -> np.ndarray:
    """Rows of ``array`` padded to ``size`` by repeating its first row."""
    if len(array) == size:
        return array
    return np.vstack([array, np.repeat(array[:1], size - len(array), axis=0)])


def rot(theta: float) -> np.ndarray:
    """The 2 x 2 rotation matrix of ``theta`` [rad]."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


BATCH_ELEMENTS = 4_000_000
"""Most elements of one (angles, pairs, axes, vertices) temporary of the batched distances
(32 MB); more pairs are taken in batches."""


class Pairs:
    """Obstacle convex parts against fixed convex pieces, padded for batched numpy.

    For pair p with moving part A (body frame) and fixed piece B (world frame),
    the signed distance lower bound is the largest gap over the edge normals of
    both: gap(n) = min_b n.b - max_a n.a for n an outward normal of A, and
    min_a m.a - max_b m.b for m an outward normal of B.
    """

    def __init__(self, parts: Sequence[Convex], pieces: Sequence[Convex], pair_index):
        # Each part and piece padded once, then gathered per pair. Padding repeats the
        # first vertex / normal: supports and gaps are unchanged.
        used_a, at_a = np.unique([i for i, _ in pair_index], return_inverse=True)
        used_b, at_b = np.unique([j for _, j in pair_index], return_inverse=True)
        va = max(len(parts[i].vertices) for i in used_a)
        vb = max(len(pieces[j].vertices) for j in used_b)
        P = len(pair_index)
        self.A = np.stack([pad(parts[i].vertices, va) for i in used_a])[at_a]
        self.An = np.stack([pad(parts[i].normals, va) for i in used_a])[at_a]
        self.B = np.stack([pad(pieces[j].vertices, vb) for j in used_b])[at_b]
        self.Bn = np.stack([pad(pieces[j].normals, vb) for j in used_b])[at_b]
        self.Bt = self.B.transpose(0, 2, 1).copy()  # (P, 2, Vb)
        self.NB = -self.Bn  # (P, Vb, 2) fixed axes: the inward normals of B
        # A's support along its own normals and B's along its own are the same in any
        # pose (A's normals turn with it), so those projections are taken once:
        # max_a n_k.a = An_k.A_k in A's frame, max_b m_l.b = Bn_l.B_l.
        self.hA = np.einsum("pvi,pvi->pv", self.An, self.A)  # (P, Va)
        self.hB = np.einsum("pvi,pvi->pv", self.Bn, self.B)  # (P, Vb)
        self.Bnt = self.Bn.transpose(0, 2, 1).copy()  # (P, 2, Vb)
        self.rows = np.arange(P)

    @classmethod
    def all_against_all(cls, parts: Sequence[Convex], pieces: Sequence[Convex]) -> Pairs:
        """Every part of the moving obstacle against every fixed piece."""
        return cls(parts, pieces, [(i, j) for i in range(len(parts)) for j in range(len(pieces))])

    def __len__(self) -> int:
        return len(self.rows)

    def min_distance_at(self, thetas: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The smallest bound over all pairs with A turned to each of ``thetas`` (M,)."""
        return min_distance_at(self, thetas, c)

    def distance(self, R: np.ndarray, c: np.ndarray, grad: bool = True):
        """Signed distance lower bounds (P,) and their gradients (P, 3) in (dx, dy, dtheta).

        Over all axes n (A's outward normals, turning with A, then B's inward
        normals, fixed): gap(n) = min_b n.b - max_a n.a; the bound is the largest.
        Many pairs of many vertices are taken in batches of ``BATCH_ELEMENTS``.
        """
        P, va, vb = len(self.rows), self.A.shape[1], self.B.shape[1]
        batch = max(1, BATCH_ELEMENTS // ((va + vb) * max(va, vb)))
        if P <= batch:
            return self._distance(slice(None), R, c, grad)
        parts = [self._distance(slice(p, p + batch), R, c, grad) for p in range(0, P, batch)]
        sd = np.concatenate([q[0] for q in parts])
        return sd, (np.concatenate([q[1] for q in parts]) if grad else None)

    def _distance(self, sl: slice, R: np.ndarray, c: np.ndarray, grad: bool):
        """:meth:`distance` over the pairs ``sl``.

        A's axes n = R An: gap = min_b n.b - (hA + n.c); B's outward normals m:
        gap = min_a m.a - hB (the inward axis -m of the class docstring). Only the
        cross projections depend on the pose.
        """
        nA = self.An[sl] @ R.T  # (P, Va, 2) A's normals, turned
        A = self.A[sl] @ R.T + c  # (P, Va, 2)
        cross_a = nA @ self.Bt[sl]  # (P, Va, Vb): A's axes on B's vertices
        cross_b = A @ self.Bnt[sl]  # (P, Va, Vb): A's vertices on B's normals
        gap_a = cross_a.min(axis=2) - self.hA[sl] - nA @ c  # (P, Va)
        gap_b = cross_b.min(axis=1) - self.hB[sl]  # (P, Vb)
        rows = self.rows[: len(A)]
        ka, kb = gap_a.argmax(axis=1), gap_b.argmax(axis=1)
        sa, sb = gap_a[rows, ka], gap_b[rows, kb]
        use_a = sa >= sb  # ties go to A's axis
        sd = np.where(use_a, sa, sb)
        if not grad:
            return sd, None
        # The axis n (pointing from A to B), the support point b* of B on a turning
        # axis, a* of A on a fixed one.
        n = np.where(use_a[:, None], nA[rows, ka], -self.Bn[sl][rows, kb])
        b_star = self.B[sl][rows, cross_a[rows, ka].argmin(axis=1)]
        a_star = A[rows, cross_b[rows, :, kb].argmin(axis=1)]
        g = np.empty((len(rows), 3))
        g[:, :2] = -n
        # A turning axis: d gap / d theta = (J n).(b* - c); a fixed one: -n . J (a* - c).
        turning = -n[:, 1] * (b_star[:, 0] - c[0]) + n[:, 0] * (b_star[:, 1] - c[1])
        fixed = -(-n[:, 0] * (a_star[:, 1] - c[1]) + n[:, 1] * (a_star[:, 0] - c[0]))
        g[:, 2] = np.where(use_a, turning, fixed)
        return sd, g


def min_distance_at(pairs: Pairs, thetas: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The smallest signed distance bound over all pairs, for A turned to each of thetas (M,)."""
    cos, sin = np.cos(thetas), np.sin(thetas)
    R = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (M, 2, 2)
    P, va, vb = len(pairs.rows), pairs.A.shape[1], pairs.B.shape[1]
    per_pair = len(thetas) * (va + vb) * max(va, vb)
    batch = max(1, BATCH_ELEMENTS // max(per_pair, 1))
    best = np.full(len(thetas), np.inf)
    for p0 in range(0, P, batch):
        sl = slice(p0, p0 + batch)
        A = np.einsum("mij,pvj->mpvi", R, pairs.A[sl]) + c  # (M, p, Va, 2)
        nA = np.einsum("mij,pvj->mpvi", R, pairs.An[sl])
        NB = np.broadcast_to(pairs.NB[sl], (len(thetas), *pairs.NB[sl].shape))
        N = np.concatenate([nA, NB], axis=2)  # (M, p, K, 2)
        gap = (N @ pairs.Bt[sl][None]).min(axis=3) - (N @ A.swapaxes(-1, -2)).max(axis=3)
        best = np.minimum(best, gap.max(axis=2).min(axis=1))  # gap: (M, p, K)
    return best
