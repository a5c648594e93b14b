"""`cdviz generate`: seeded world families that are valid, reproducible and blocked as promised.

The route claims are checked here with shapely, independently of the
generator's own checks (same soundness argument as tests/test_worlds.py):

- *No route*: the robot contains its inscribed disk. Obstacles grown by that
  radius less 1 cm (a buffer lies inside the exact grown shape) over-estimate
  the free space; if the disk centre's start and goal lie in different parts of
  it, the robot cannot pass.
- *A route*: a disk of the robot's enclosing radius holds it at every heading.
  Obstacles grown by that radius plus 1 cm under-estimate the free space; if
  start and goal lie in one part, the robot can pass.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from cdviz.cli import main
from cdviz.generate import FAMILIES, generate, generate_world
from cdviz.geometry import footprint, min_enclosing_circle, transform_points
from cdviz.world import Circle, Obstacle, World, load_world

SLACK = 0.01  # [m]


def _disk(w: World, inscribed: bool) -> tuple[np.ndarray, float]:
    shape = w.robot.shape
    if isinstance(shape, Circle):
        return np.zeros(2), shape.radius
    if inscribed:
        line = shapely.maximum_inscribed_circle(shape.body_polygon(), 1e-4)
        return np.asarray(line.coords[0]), float(line.length)
    return min_enclosing_circle(np.asarray(shape.body_polygon().exterior.coords[:-1]))


def _same_part(w: World, obstacles: list[Obstacle], inscribed: bool) -> bool:
    centre, r = _disk(w, inscribed)
    radius = r - SLACK if inscribed else r + SLACK
    free = shapely.box(*w.bounds).buffer(-radius, join_style="mitre")
    grown = [footprint(o.shape, o.pose).buffer(radius, quad_segs=16) for o in obstacles]
    if grown:
        free = free.difference(shapely.union_all(grown))
    a = Point(transform_points(centre, w.robot.start)[0])
    b = Point(transform_points(centre, w.robot.goal)[0])
    return any(p.covers(a) and p.covers(b) for p in shapely.get_parts(free))


def blocked(w: World) -> bool:
    """No collision-free route among every obstacle (sound)."""
    return not _same_part(w, list(w.obstacles), inscribed=True)


def open_route(w: World, obstacles: list[Obstacle]) -> bool:
    """A collision-free route among ``obstacles`` (sound)."""
    return _same_part(w, obstacles, inscribed=False)


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    out = tmp_path_factory.mktemp("generated")
    # four of remove, so that its first world with an open passage (index 3) is among them
    return {
        family: generate(family, 4 if family == "remove" else 3, 7, out / family)
        for family in FAMILIES
    }


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_world_loads_and_keeps_its_route_claim(
    family: str, generated: dict[str, list[Path]]
) -> None:
    """Each file validates, obstacles are apart, in bounds, off start and goal, and the
    family's claim for that world holds: blocked ones have no free route but one among
    fixed obstacles, open ones a free route."""
    for index, path in enumerate(generated[family]):
        w = load_world(path)  # validation: start/goal in bounds and free of fixed obstacles
        assert 0 < len(w.obstacles) <= 60
        box = shapely.box(*w.bounds)
        placed = [footprint(o.shape, o.pose) for o in w.obstacles]
        robot = [footprint(w.robot.shape, p) for p in (w.robot.start, w.robot.goal)]
        for poly in placed:
            assert box.contains(poly)
            assert not any(poly.intersects(r) for r in robot)
        for a, b in itertools.combinations(placed, 2):
            assert not a.intersects(b)
        if FAMILIES[family].blocked_at(index):
            assert "no collision-free route" in w.description
            assert blocked(w), path.name
            assert open_route(w, list(w.fixed)), path.name
        else:
            assert "a collision-free route exists" in w.description
            assert open_route(w, list(w.obstacles)), path.name


def test_families_use_what_they_promise(generated: dict[str, list[Path]]) -> None:
    """Motions, weights, bounds and fixed walls appear in the families that name them."""
    worlds = {f: [load_world(p) for p in paths] for f, paths in generated.items()}
    assert all(
        o.motion == "rotate"
        for w in worlds["doors-rotate"]
        for o in w.obstacles
        if o.id.startswith("door")
    )
    assert all(o.motion == "translate" for w in worlds["sliders"] for o in w.movable)
    assert all(o.max_displacement is not None for w in worlds["bounded"] for o in w.movable)
    assert all(any(o.weight >= 2 for o in w.movable) for w in worlds["rooms"])
    for family in ("doorways", "rooms", "doors-rotate", "sliders"):
        assert all(len(w.fixed) == 4 for w in worlds[family])
    for family in ("circles-sparse", "circles-dense", "boxes", "polygons", "bounded"):
        assert all(not w.fixed for w in worlds[family])
    kinds = {o.shape.type for w in worlds["polygons"] for o in w.obstacles}
    assert kinds == {"circle", "box", "polygon"}
    # remove: every movable obstacle is a removable box with no bound; only it uses remove
    assert all(
        o.motion == "remove" and o.max_displacement is None and o.shape.type == "box"
        for w in worlds["remove"]
        for o in w.movable
    )
    assert all(o.weight in (1.0, 2.0, 3.0) for w in worlds["remove"] for o in w.movable)
    assert not any(
        o.motion == "remove"
        for f, ws in worlds.items()
        if f != "remove"
        for w in ws
        for o in w.obstacles
    )


def test_remove_family_is_a_grid_of_removable_boxes_mostly_blocked() -> None:
    """`remove` worlds are grids of equal boxes on one pitch, 5-7 rows wall to wall; worlds
    3, 7, 11 have a free route and the others none; both weight modes (all 1, mixed) occur;
    and the same (seed, index) gives the same world, another seed another one."""
    family = FAMILIES["remove"]
    assert [family.blocked_at(k) for k in range(8)] == [True] * 3 + [False] + [True] * 3 + [False]
    worlds = [generate_world("remove", 5, k) for k in range(12)]
    modes = set()
    for k, w in enumerate(worlds):
        sides = {o.shape.size for o in w.obstacles}
        assert len(sides) == 1, w.name  # one cell size
        ys = sorted({o.pose[1] for o in w.obstacles})
        pitch = min(b - a for a, b in itertools.pairwise(ys))
        rows = round((w.bounds[3] - w.bounds[1]) / pitch)
        assert 5 <= rows <= 7, w.name
        if family.blocked_at(k):
            assert blocked(w) and open_route(w, list(w.fixed)), w.name
        else:
            assert open_route(w, list(w.obstacles)), w.name
        modes.add(all(o.weight == 1.0 for o in w.movable))
    assert modes == {True, False}
    assert worlds[2] == generate_world("remove", 5, 2)
    assert worlds[2] != generate_world("remove", 6, 2)


def test_rotate_only_doors_open_with_a_quarter_turn(generated: dict[str, list[Path]]) -> None:
    """Turning each hinged door a quarter turn about its hinge (its only motion) opens a
    route among the walls, without the panel touching a wall."""
    for path in generated["doors-rotate"]:
        w = load_world(path)
        doors = [o for o in w.obstacles if o.id.startswith("door")]
        assert len(doors) == 2 and all(o.motion == "rotate" for o in doors)
        opened = [dataclasses.replace(o, pose=(o.pose[0], o.pose[1], 0.0)) for o in doors]
        walls = [footprint(o.shape, o.pose) for o in w.fixed]
        for door in opened:
            assert not any(footprint(door.shape, door.pose).intersects(wall) for wall in walls)
        assert open_route(w, [*w.fixed, *opened]), path.name


def test_same_seed_same_bytes_other_seed_other_worlds(tmp_path: Path) -> None:
    """Generating twice with one seed writes identical files; another seed differs."""
    a = generate("polygons", 2, 3, tmp_path / "a")
    b = generate("polygons", 2, 3, tmp_path / "b")
    c = generate("polygons", 2, 4, tmp_path / "c")
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    assert [p.read_bytes() for p in a] != [p.read_bytes() for p in c]


def test_robots_family_covers_every_shape_and_model() -> None:
    """Nine consecutive worlds of `robots` use each robot shape with each model once."""
    combos = {
        (w.robot.shape.type, w.robot.model)
        for w in (generate_world("robots", 0, k) for k in range(9))
    }
    assert combos == {
        (s, m) for s in ("circle", "box", "polygon") for m in ("omni", "dct", "unicycle")
    }


def test_obstacles_option_caps_the_count(tmp_path: Path) -> None:
    """`--obstacles N` bounds the count; the CLI prints one line per file written."""
    status = main(
        [
            "generate",
            "circles-dense",
            "--count",
            "2",
            "--seed",
            "1",
            "--obstacles",
            "20",
            "-o",
            str(tmp_path),
        ]
    )
    assert status == 0
    files = sorted(tmp_path.glob("*.json"))
    assert [p.name for p in files] == ["circles-dense-s1-000.json", "circles-dense-s1-001.json"]
    assert all(len(load_world(p).obstacles) <= 20 for p in files)
    w = generate_world("circles-sparse", 0, 0, robot="polygon", model="unicycle")
    assert (w.robot.shape.type, w.robot.model) == ("polygon", "unicycle")


def test_unknown_family_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown family exits 2 and lists the families."""
    with pytest.raises(SystemExit) as raised:
        main(["generate", "mazes", "-o", "x"])
    assert raised.value.code == 2
    assert "circles-dense" in capsys.readouterr().err
