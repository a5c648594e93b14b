"""Tolerances and discretisation constants that several modules must agree on.

One place, so that stage 1, stage 2, the check and the references measure the
same thing: what stage 2 clears is what :mod:`cdviz.plan`'s check accepts.
"""

from __future__ import annotations

TOUCH_DEPTH = 1e-6
"""Circle depth above which an obstacle counts as touched at a state [m]."""
AREA_TOLERANCE = 1e-6
"""Overlap area the check accepts (touching is allowed) [m^2]."""
DYNAMICS_TOLERANCE = 1e-6
"""How far a plan's states may differ from re-simulating its controls [m, rad]."""
GOAL_TOLERANCE = 0.1
"""The final position must be this close to the goal [m] (twice the overlap stage's 0.05 m)."""
SWEPT_MAX_ANGLE = 0.05
"""Largest rotation between two poses joined by a convex hull in swept checks [rad]."""
CIRCLE_SEGMENTS = 64
"""Segments of the polygon that stands for a circle in shapely checks (circumscribed)."""
OVERLAP_AREA = 1e-9
"""An intersection larger than this counts as an overlap [m^2] (stage 2 and the references)."""
SWEEP_MARGIN = 1e-3
"""Largest distance the real path between two dense samples may stray from their chord
before more samples are taken [m]; what remains is covered by growing the swept robot."""
MIN_SUBSTEPS = 4
"""Fewest dense samples per step in the swept checks."""
MAX_SUBSTEPS = 64
"""Most dense samples per step (bounds the cost of the check at extreme limits and dt)."""
