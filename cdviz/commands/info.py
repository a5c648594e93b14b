"""``cdviz info WORLD``: a summary table of a world, then one line per obstacle."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from collections.abc import Sequence

from cdviz.commands.console import EXIT_BAD_INPUT, EXIT_OK, error, print_rows, say, world_help
from cdviz.errors import WorldError
from cdviz.world import Box, Circle, Obstacle, Shape, World, load_world

DESCRIPTION_WIDTH = 100
"""Longest description `cdviz info` prints [characters]."""
OBSTACLE_COLUMNS = ("obstacle", "shape", "pose", "motion", "weight", "max move")
"""Header of the per-obstacle table."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz info``."""
    parser = subparsers.add_parser(
        "info",
        help="print a short summary of a world and one line per obstacle",
        description="Print a summary table of a world: bounds, robot, obstacles, planner; "
        "then one line per obstacle: shape, pose, motion (rigid, translate, rotate, remove; "
        "'fixed' for a fixed one), weight and the largest displacement allowed.",
    )
    parser.add_argument("world", metavar="WORLD", help=world_help())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``cdviz info``: print the summary rows and the obstacle table."""
    try:
        world = load_world(args.world)
    except WorldError as problem:
        error(problem)
        return EXIT_BAD_INPUT
    print_rows(info_rows(world))
    if world.obstacles:
        say("")
        for line in _columns([OBSTACLE_COLUMNS, *(obstacle_row(o) for o in world.obstacles)]):
            say(line)
    return EXIT_OK


def _num(value: float) -> str:
    return f"{value:g}"


def _pose(pose: Sequence[float]) -> str:
    return f"({_num(pose[0])}, {_num(pose[1])}, {_num(pose[2])} rad)"


def describe_shape(shape: Shape) -> str:
    """A short human description of a shape, e.g. ``box 0.6 x 0.4 m``."""
    if isinstance(shape, Circle):
        return f"circle r={_num(shape.radius)} m"
    if isinstance(shape, Box):
        return f"box {_num(shape.size[0])} x {_num(shape.size[1])} m"
    return f"polygon, {len(shape.vertices)} vertices, area {_num(round(shape.area, 4))} m^2"


def info_rows(world: World) -> list[tuple[str, str]]:
    """The (label, value) rows that ``cdviz info`` prints for a world."""
    from cdviz.dynamics import DEFAULT_LIMITS

    xmin, ymin, xmax, ymax = world.bounds
    limits = {**DEFAULT_LIMITS[world.robot.model], **world.robot.limits}
    movable = world.movable
    heavy = [o for o in movable if o.weight > 1.0]
    kinds = Counter(o.shape.type for o in world.obstacles)
    motions = Counter(o.motion for o in movable)
    p = world.planner
    rows = [
        ("name", world.name),
        (
            "bounds",
            f"x {_num(xmin)} .. {_num(xmax)}, y {_num(ymin)} .. {_num(ymax)} "
            f"({_num(xmax - xmin)} x {_num(ymax - ymin)} m)",
        ),
        ("robot shape", describe_shape(world.robot.shape)),
        (
            "robot model",
            f"{world.robot.model}, limits "
            + ", ".join(f"{k}={_num(v)}" for k, v in limits.items()),
        ),
        ("start", _pose(world.robot.start)),
        ("goal", _pose(world.robot.goal)),
        (
            "straight line",
            f"{_num(round(math.dist(world.robot.start[:2], world.robot.goal[:2]), 3))} m",
        ),
        (
            "obstacles",
            f"{len(world.obstacles)}: {len(movable)} movable, {len(world.fixed)} fixed, "
            f"{len(heavy)} heavy (movable, weight > 1)",
        ),
        ("shape types", ", ".join(f"{k} {kinds[k]}" for k in sorted(kinds)) or "none"),
        ("motions", ", ".join(f"{k} {motions[k]}" for k in sorted(motions)) or "none"),
        (
            "planner",
            f"objective {p.objective}, horizon {p.horizon}, dt {_num(p.dt)} s, "
            f"M_x {_num(p.M_x)}, M_i {_num(p.M_i)}, M_u {_num(p.M_u)}, M_g {_num(p.M_g)}",
        ),
    ]
    if world.description:
        text = " ".join(world.description.split())
        if len(text) > DESCRIPTION_WIDTH:
            text = text[: DESCRIPTION_WIDTH - 3].rstrip() + "..."
        rows.insert(1, ("description", text))
    return rows


def obstacle_row(obstacle: Obstacle) -> tuple[str, ...]:
    """One obstacle's cells under :data:`OBSTACLE_COLUMNS`.

    A fixed obstacle's motion and weight are ignored by the planner, so they show as
    ``fixed`` and ``-``; a removable one is lifted away, never moved a distance, so it
    has no largest displacement (``-``).
    """
    if not obstacle.movable:
        motion, weight, reach = "fixed", "-", "-"
    else:
        motion, weight = obstacle.motion, _num(obstacle.weight)
        if obstacle.removable:
            reach = "-"
        elif obstacle.max_displacement is None:
            reach = "no limit"
        else:
            reach = f"{_num(obstacle.max_displacement)} m"
    return (
        obstacle.id,
        describe_shape(obstacle.shape),
        _pose(obstacle.pose),
        motion,
        weight,
        reach,
    )


def _columns(rows: Sequence[Sequence[str]]) -> list[str]:
    """Rows of cells as lines, each column padded to its widest cell (two spaces apart)."""
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    return [
        "  ".join(f"{c:<{w}}" for c, w in zip(row, widths, strict=True)).rstrip() for row in rows
    ]
