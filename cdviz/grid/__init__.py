"""Global references on a grid: exact MCR and resolution-optimal MCD.

The two-stage planner is local. These solvers give the best answer on a
discretised configuration space, so a user can see how far a local plan is
from it. This package never imports :mod:`cdviz.plan`; reference *plans* and gap
reports live above it in :mod:`cdviz.compare`.

**The discretisation** (:mod:`~cdviz.grid.lattice`). A grid over x and y with
spacing ``resolution``, aligned so the start is a node, and for a non-circular
robot ``headings`` evenly spaced headings starting at the start heading. Edges
join the 8 neighbours in x, y at one heading (straight translations) and
neighbouring headings at one x, y (turns in place); the goal joins the grid nodes
within 1.5 steps by a straight move then a turn in place, checked with shapely.

**What a node and an edge carry** (:mod:`~cdviz.grid.cspace`,
:mod:`~cdviz.grid.raster`, :mod:`~cdviz.grid.occupancy`). The set of *items* the
robot's footprint overlaps there. For MCR an item is a movable obstacle; for MCD
an item is one candidate pose of one movable obstacle. The footprint is the
shapely footprint the verification uses (circles circumscribed by 64-gons),
checked through configuration-space obstacles: a point ``(x, y)`` at heading
theta overlaps an obstacle iff it lies inside the Minkowski sum of the obstacle's
convex parts and the robot's reflected convex parts at theta. Translations are
exact (segment against that sum); turns in place use hulls of the parts at the
ends of short pieces grown by the arc's sagitta plus the sagitta of
:func:`cdviz.geometry.swept_footprint`'s own pieces, so every set is a superset
of what ``swept_footprint`` would report (conservative). A circular robot is the
disk around the displacement stage's 32-gon around the 64-gon (0.6 % larger than
the radius), also conservative. Contact closer than 1e-9 m is touching, not
overlap. Fixed obstacles and the world bounds block nodes and edges.

**The search** (:mod:`~cdviz.grid.graph`, :mod:`~cdviz.grid.search`,
:mod:`~cdviz.grid.outcome`). Labels are (node, item set) with the set a Python
int bitset. Nodes with the same set joined by edges that add nothing are
contracted into one region first, so the search runs over regions. Best-first
with dominance pruning (a label is dropped when its region already holds a label
whose set is a subset), ordered by max(cost, bottleneck bound) where the
bottleneck bound of a region is the least, over its paths to the goal, of the
largest single-edge cost (read off a minimum spanning tree): the first label to
reach the goal is optimal on this discretisation (Hauser's exact MCR,
:mod:`~cdviz.grid.mcr`). A greedy pass (one
label per region, ordered by cost) runs first and gives an upper bound for
pruning and the answer if the exact search runs out of time; then the smallest
key still open is a valid lower bound. The path's length is not optimised (ties
break on fewer region hops).

**MCD** (:mod:`~cdviz.grid.mcd`). Each movable obstacle gets a small set of
candidate poses: its own pose (cost 0) and pushes in ``directions`` directions at
``distances`` (rotations for ``motion="rotate"`` obstacles), each kept only if it
stays in bounds, respects ``max_displacement`` and adds no overlap with fixed
obstacles or with other obstacles at their original poses. The label's set holds
every (obstacle, candidate) pair the path so far overlaps; its cost is, summed
over obstacles, the cheapest candidate the path has not ruled out. So the search
minimises, over grid paths and one candidate per obstacle, the summed
displacement distance [m] subject to every obstacle clearing the whole path at
its candidate. It does not model two displaced obstacles landing on each other
(checked afterwards; the next cheapest compatible candidates are tried) nor
displacements off the candidate set. A ``motion="remove"`` obstacle has one
candidate besides its own pose: removed, costing its weight, with no footprint
(no room needed). The exact search runs in rounds (:mod:`~cdviz.grid.lazy`):
a relaxation that keeps only each obstacle's price level, whose optimum is a
lower bound; the path it finds is priced exactly, and the obstacles priced
differently are tracked exactly in the next round, until the relaxed optimum is
feasible (optimal) or time runs out (the best path and a lower bound).

**What the bounds bound.** ``lower_bound`` bounds the grid problem's own optimum
(grid paths, the conservative footprint, MCD's candidate pushes snapped to the
grid), not what the displacement stage then needs along a path: stage 2 often
clears a path with less than the grid's candidate cost. :mod:`cdviz.compare`
labels it so. :func:`reference_grid` picks the grid a reference uses when none is
given (fine for small worlds, coarser for large ones; the result says which).

**Seeds and motion** (:mod:`~cdviz.grid.seed`, :mod:`~cdviz.grid.motion`). The
exact-MCR path resampled as waypoints steers the overlap stage
(``cdviz.plan.solve(..., seed="mcr-exact")``); :func:`path_motion` turns a grid
path into states and controls of the robot's model.
"""

from __future__ import annotations

from cdviz.grid.lattice import reference_grid
from cdviz.grid.mcd import Candidate, candidates, default_distances, solve_mcd
from cdviz.grid.mcr import solve_mcr
from cdviz.grid.motion import check_followable, path_motion
from cdviz.grid.result import CostKind, Method, ReferenceResult
from cdviz.grid.seed import route_waypoints, seed_resolution, seed_route

__all__ = [
    "Candidate",
    "CostKind",
    "Method",
    "ReferenceResult",
    "candidates",
    "check_followable",
    "default_distances",
    "path_motion",
    "reference_grid",
    "route_waypoints",
    "seed_resolution",
    "seed_route",
    "solve_mcd",
    "solve_mcr",
]
