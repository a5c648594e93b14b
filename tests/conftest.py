"""Shared fixtures: a small fixed world's data, independent of the shipped worlds' contents."""

from __future__ import annotations

import copy
from typing import Any

import pytest

# A world whose layout the tests rely on (field paths, a fixed wall to collide with);
# the shipped worlds may change, this does not.
SAMPLE_WORLD: dict[str, Any] = {
    "format": "cdviz.world",
    "version": 1,
    "name": "sample",
    "description": "A box robot, three movable obstacles (circle, box, polygon), one fixed wall.",
    "bounds": [0, -3, 10, 3],
    "robot": {
        "shape": {"type": "box", "size": [0.6, 0.4]},
        "model": "omni",
        "start": [1, 0, 0],
        "goal": [9, 0, 0],
    },
    "obstacles": [
        {"id": "c1", "shape": {"type": "circle", "radius": 0.7}, "pose": [4, 0.2, 0]},
        {"id": "b1", "shape": {"type": "box", "size": [0.8, 1.6]}, "pose": [6, -1.2, 0.3]},
        {
            "id": "p1",
            "shape": {"type": "polygon", "vertices": [[-0.5, -0.5], [0.6, -0.4], [0.1, 0.7]]},
            "pose": [6.2, 1.0, 0],
        },
        {
            "id": "wall",
            "shape": {"type": "box", "size": [0.4, 2.0]},
            "pose": [4, 2.0, 0],
            "movable": False,
        },
    ],
    "planner": {
        "objective": "mcd",
        "horizon": 21,
        "dt": 0.1,
        "M_x": 0.5,
        "M_i": 0.5,
        "M_u": 0.1,
        "M_g": 10,
    },
}


@pytest.fixture
def world_data() -> dict[str, Any]:
    """SAMPLE_WORLD's data; each test gets its own copy to corrupt."""
    return copy.deepcopy(SAMPLE_WORLD)
