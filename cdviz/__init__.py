"""cdviz: constraint displacement motion planning (MCD / MCR) with a browser editor."""

from __future__ import annotations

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

__version__ = "0.1.0"

__all__ = [
    "Box",
    "CancelledError",
    "CdvizError",
    "Circle",
    "Obstacle",
    "PlannerSettings",
    "Polygon",
    "Robot",
    "SolverError",
    "World",
    "WorldError",
    "__version__",
    "load_world",
    "save_world",
]
