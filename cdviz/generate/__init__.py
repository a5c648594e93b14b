"""Seeded families of worlds for studies: ``cdviz generate FAMILY --count N --seed S -o DIR``.

Each family builds worlds of one kind (fields of circles, boxes, polygons,
walls with doorways, rooms with heavy furniture, rotate-only doors,
translate-only sliders, displacement bounds, every robot shape and model, grids
of removable boxes) in a corridor, from a :class:`numpy.random.Generator` seeded by (family, seed,
index), so the same seed writes byte-identical files.

Every world is checked before it is written:

- :func:`cdviz.world.validate_world` (start and goal in bounds and clear of
  fixed obstacles, every field in range);
- obstacles are pairwise apart, inside the bounds, and clear of the robot at
  start and goal;
- the family's route claim, with exact shapely geometry (:func:`surely_blocked`,
  :func:`surely_open`): a *blocked* family has no collision-free route among all
  obstacles but one among its fixed obstacles (so moving obstacles is both needed
  and enough); an *open* family has a collision-free route.

A sampled layout that fails a check is redrawn from the same generator, so the
result stays a function of the seed. The route checks are sound, not exact: a
world that passes ``surely_blocked`` has no route, one that passes
``surely_open`` has one.

The ``remove`` family is the classic grid minimum constraint removal: cells of
removable boxes (``motion="remove"``) wall to wall, a few fixed pillars, dead-end
passages; its worlds are blocked except every fourth (index 3, 7, ...), which
has one open passage (:meth:`Family.blocked_at`).
"""

from __future__ import annotations

from cdviz.generate.checks import check_generated as check_generated
from cdviz.generate.checks import surely_blocked as surely_blocked
from cdviz.generate.checks import surely_open as surely_open
from cdviz.generate.cli import add_parser as add_parser
from cdviz.generate.cli import families_help as families_help
from cdviz.generate.families import FAMILIES as FAMILIES
from cdviz.generate.families import Family as Family
from cdviz.generate.worlds import COMBOS as COMBOS
from cdviz.generate.worlds import DEFAULT_OBSTACLES as DEFAULT_OBSTACLES
from cdviz.generate.worlds import ROBOT_SHAPES as ROBOT_SHAPES
from cdviz.generate.worlds import generate as generate
from cdviz.generate.worlds import generate_world as generate_world

__all__ = [
    "COMBOS",
    "DEFAULT_OBSTACLES",
    "FAMILIES",
    "ROBOT_SHAPES",
    "Family",
    "add_parser",
    "check_generated",
    "families_help",
    "generate",
    "generate_world",
    "surely_blocked",
    "surely_open",
]
