"""What a grid reference returns: :class:`ReferenceResult` and the option types."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

Method = Literal["exact", "greedy"]
CostKind = Literal["weight", "count"]


@dataclass(frozen=True, eq=False)
class ReferenceResult:
    """A reference solution on a grid (exact or greedy, MCR or MCD)."""

    objective: str
    """``mcr`` (fewest / lightest obstacles) or ``mcd`` (least summed displacement)."""
    method: str
    """``exact`` (best-first with dominance) or ``greedy`` (one label per region)."""
    status: str
    """``optimal``, ``time_limit`` (best found, with a lower bound), ``greedy`` or ``infeasible``."""
    message: str
    """One human line."""
    path: np.ndarray
    """Robot poses start .. goal (N, 3); consecutive poses are grid edges; empty if infeasible."""
    obstacle_ids: tuple[str, ...]
    """Movable obstacles the path overlaps (MCR: to remove; MCD: to displace)."""
    cost: float
    """MCR: summed weight (or count); MCD: summed candidate displacement [m] plus the
    weights of removed obstacles; inf if none."""
    lower_bound: float
    """A proven lower bound on the optimal cost on this discretisation."""
    optimal: bool
    """Whether ``cost`` is proven optimal on this discretisation."""
    nodes_expanded: int
    """Labels popped and expanded by the searches (greedy plus exact)."""
    labels: int
    """Labels created by the searches."""
    elapsed_s: float
    """Wall time of the whole call [s]."""
    build_s: float
    """Time spent rasterising and contracting the grid [s]."""
    resolution: float
    """Grid spacing in x and y [m]."""
    headings: int
    """Headings per grid point (1 for circular robots)."""
    grid_nodes: int
    """Grid nodes (x, y, heading), blocked ones included."""
    regions: int
    """Regions the search ran over after contraction."""
    cost_kind: str = "weight"
    """MCR: ``weight`` (sum of obstacle weights) or ``count``; MCD: ``distance``."""
    greedy_cost: float = math.inf
    """Cost the greedy pass found (the upper bound the exact search started from)."""
    targets: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    """MCD: (obstacle id, new pose) per displaced obstacle; MCR: ()."""
    conflicts: tuple[tuple[str, str], ...] = ()
    """MCD: pairs of displaced obstacles whose chosen candidates still overlap."""
    removed: tuple[str, ...] = ()
    """MCD: obstacles (``motion="remove"``) the search lifts away, each costing its weight;
    they are in ``obstacle_ids`` but not in ``targets``. MCR removes every obstacle in
    ``obstacle_ids`` and leaves this empty."""

    @property
    def feasible(self) -> bool:
        """Whether the search found a path."""
        return len(self.path) > 0

    @property
    def gap_bound(self) -> float:
        """(cost - lower bound) / lower bound; 0 when optimal, inf when the bound is 0."""
        if self.optimal:
            return 0.0
        if self.lower_bound <= 0:
            return math.inf if self.cost > 0 else 0.0
        return (self.cost - self.lower_bound) / self.lower_bound

    def to_dict(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {
            "objective": self.objective,
            "method": self.method,
            "status": self.status,
            "message": self.message,
            "path": np.asarray(self.path).tolist(),
            "obstacle_ids": list(self.obstacle_ids),
            "cost": num(self.cost),
            "cost_kind": self.cost_kind,
            "lower_bound": num(self.lower_bound),
            "optimal": self.optimal,
            "greedy_cost": num(self.greedy_cost),
            "nodes_expanded": self.nodes_expanded,
            "labels": self.labels,
            "elapsed_s": self.elapsed_s,
            "build_s": self.build_s,
            "resolution": self.resolution,
            "headings": self.headings,
            "grid_nodes": self.grid_nodes,
            "regions": self.regions,
            "targets": [[i, list(p)] for i, p in self.targets],
            "conflicts": [list(c) for c in self.conflicts],
            "removed": list(self.removed),
        }
