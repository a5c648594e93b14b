"""Stage 2: the least displacement of each obstacle the trajectory overlaps.

The robot's dense poses (N, 3) are swept between consecutive poses into convex
pieces (:mod:`~cdviz.displace.swept`). An overlapped obstacle whose ``motion``
is ``remove`` is lifted away (a :class:`Displacement` with ``removed=True``, no
NLP, no room needed; it is in nobody's way after). Every other movable obstacle
whose exact footprint overlaps a piece is moved, one at a time in the order the path meets
them (:mod:`~cdviz.displace.stage`), to the nearest pose (in its allowed
``motion``, within its ``max_displacement``) that clears every piece by
``MARGIN``, stays in the world bounds and overlaps no other obstacle at its
current pose (fixed ones, ones already placed, ones the path does not touch)
(:mod:`~cdviz.displace.scene`). Obstacles still waiting their turn are not in
the way: they move later and then avoid the ones placed before them.

- **Circles** (:mod:`~cdviz.displace.circle`) get the optimum in closed form:
  the nearest point to the centre outside the forbidden region.
- **Polygons** (:mod:`~cdviz.displace.polygon`, the NLP in
  :mod:`~cdviz.displace.polygon_nlp`) minimise the summed squared vertex
  displacement (the paper's objective) over a rigid pose change subject to a
  separating-axis signed distance (:mod:`~cdviz.displace.separation`) >= the
  margin from each nearby convex piece (SLSQP), from several starts.

The separating-axis distance is a lower bound of the true distance between
separated convex polygons, so its constraint is conservative; shapely has the
last word on every result. What cannot be cleared is returned in
``unresolved`` with a reason, never dropped.
"""

from __future__ import annotations

from cdviz.displace.parts import CIRCLE_PIECE_SEGMENTS as CIRCLE_PIECE_SEGMENTS
from cdviz.displace.results import BOUND_REASON as BOUND_REASON
from cdviz.displace.results import Displacement as Displacement
from cdviz.displace.results import DisplacementResult as DisplacementResult
from cdviz.displace.scene import MARGIN as MARGIN
from cdviz.displace.stage import CostBound as CostBound
from cdviz.displace.stage import bound_now as bound_now
from cdviz.displace.stage import run_displacement_stage as run_displacement_stage
from cdviz.displace.swept import swept_pieces as swept_pieces

__all__ = [
    "BOUND_REASON",
    "CIRCLE_PIECE_SEGMENTS",
    "CostBound",
    "MARGIN",
    "Displacement",
    "DisplacementResult",
    "run_displacement_stage",
    "bound_now",
    "swept_pieces",
]
