"""cdviz: constraint displacement motion planning (MCD / MCR) with a browser editor.

The surface to reach for first::

    import cdviz
    world = cdviz.load_world("abcd")
    plan = cdviz.solve(world)          # the default planner: a verified-or-explained Plan
    print(plan.verified, plan.metrics.total_displacement)

``solve`` and the plan names load the solver stack (CasADi) on first use, so that
``import cdviz`` and the world tools (``cdviz validate``) stay light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from cdviz.cancel import CancelToken as CancelToken
from cdviz.errors import CancelledError as CancelledError
from cdviz.errors import CdvizError as CdvizError
from cdviz.errors import SolverError as SolverError
from cdviz.errors import WorldError as WorldError
from cdviz.world import Box as Box
from cdviz.world import Circle as Circle
from cdviz.world import Obstacle as Obstacle
from cdviz.world import PlannerSettings as PlannerSettings
from cdviz.world import Polygon as Polygon
from cdviz.world import Robot as Robot
from cdviz.world import World as World
from cdviz.world import load_world as load_world
from cdviz.world import save_world as save_world

if TYPE_CHECKING:
    from cdviz.planner import solve as solve
    from cdviz.result import Plan as Plan
    from cdviz.result import PlanMetrics as PlanMetrics
    from cdviz.result import load_plan as load_plan
    from cdviz.result import save_plan as save_plan
    from cdviz.verify import verify_plan as verify_plan

__version__ = "0.1.0"

# Names that need the solver stack, and the module each comes from (loaded on first use).
_LAZY = {
    "solve": "cdviz.planner",
    "Plan": "cdviz.result",
    "PlanMetrics": "cdviz.result",
    "load_plan": "cdviz.result",
    "save_plan": "cdviz.result",
    "verify_plan": "cdviz.verify",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        if name == "solve":
            # Whoever asks for solve will solve: the planner's search process starts now
            # and does its second of imports while this one imports the planner.
            from cdviz.search_process import start

            start()

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cdviz' has no attribute {name!r}")


__all__ = [
    "Box",
    "CancelToken",
    "CancelledError",
    "CdvizError",
    "Circle",
    "Obstacle",
    "Plan",
    "PlanMetrics",
    "PlannerSettings",
    "Polygon",
    "Robot",
    "SolverError",
    "World",
    "WorldError",
    "__version__",
    "load_plan",
    "load_world",
    "save_plan",
    "save_world",
    "solve",
    "verify_plan",
]
