"""``cdviz info WORLD``: a summary table of a world."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from collections.abc import Sequence

from cdviz.commands.console import EXIT_BAD_INPUT, EXIT_OK, error, print_rows, world_help
from cdviz.errors import WorldError
from cdviz.world import Box, Circle, Shape, World, load_world

DESCRIPTION_WIDTH = 100
"""Longest description `cdviz info` prints [characters]."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz info``."""
    parser = subparsers.add_parser(
        "info",
        help="print a short summary of a world",
        description="Print a summary table of a world: bounds, robot, obstacles, planner.",
    )
    parser.add_argument("world", metavar="WORLD", help=world_help())
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``cdviz info``: print the summary rows."""
    try:
        world = load_world(args.world)
    except WorldError as problem:
        error(problem)
        return EXIT_BAD_INPUT
    print_rows(info_rows(world))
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
