"""The ``cdviz`` command: one subcommand per job, each a ``_cmd_<name>(args) -> int``.

Exit codes: 0 success, 2 bad input (an invalid world, a usage error), 1 other
failures. Errors are one line on stderr, ``error: <file>: <field>: found <value>;
<allowed>``.

To add a command, write ``_add_<name>(subparsers)`` that registers its parser with
``func=_cmd_<name>`` and call it from :func:`build_parser`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from collections.abc import Sequence

from cdviz import __version__
from cdviz.errors import CdvizError, WorldError
from cdviz.world import (
    MAX_COORDINATE,
    MAX_FILE_BYTES,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    Box,
    Circle,
    Shape,
    World,
    load_world,
    shipped_worlds,
)

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

DESCRIPTION_WIDTH = 100
"""Longest description `cdviz info` prints [characters]."""
WORLD_HELP = "a world file, or the name of a shipped world ({names})"


def _world_help() -> str:
    try:
        names = ", ".join(shipped_worlds())
    except OSError:  # pragma: no cover - a broken install still gets help
        names = "none found"
    return WORLD_HELP.format(names=names)


def _error(message: object) -> None:
    """Print one error line to stderr."""
    print(f"error: {message}", file=sys.stderr)


# --------------------------------------------------------------------------- validate


def _add_validate(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="check world files; one line per world",
        description="Check world files against world format v1. Prints one OK line per valid "
        "world and one error line (stderr) per invalid one; exits 2 if any is invalid.",
        epilog=f"Caps: files up to {MAX_FILE_BYTES} bytes, {MAX_OBSTACLES} obstacles, "
        f"{MAX_POLYGON_VERTICES} vertices per polygon, |coordinates| <= {MAX_COORDINATE:g} m. "
        "The JSON Schema ships as cdviz/schema/world.schema.json.",
    )
    parser.add_argument("worlds", nargs="+", metavar="WORLD", help=_world_help())
    parser.set_defaults(func=_cmd_validate)


def _cmd_validate(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for argument in args.worlds:
        try:
            world = load_world(argument)
        except WorldError as error:
            _error(error)
            status = EXIT_BAD_INPUT
            continue
        print(
            f"OK {argument}: {world.name!r}, {len(world.obstacles)} obstacles "
            f"({len(world.movable)} movable, {len(world.fixed)} fixed)"
        )
    return status


# --------------------------------------------------------------------------- info


def _add_info(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "info",
        help="print a short summary of a world",
        description="Print a summary table of a world: bounds, robot, obstacles, planner.",
    )
    parser.add_argument("world", metavar="WORLD", help=_world_help())
    parser.set_defaults(func=_cmd_info)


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


def _cmd_info(args: argparse.Namespace) -> int:
    try:
        world = load_world(args.world)
    except WorldError as error:
        _error(error)
        return EXIT_BAD_INPUT
    rows = info_rows(world)
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    return EXIT_OK


# --------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="cdviz",
        description="Constraint displacement motion planning (MCD / MCR): plan a path "
        "through movable obstacles, then displace the fewest / least.",
    )
    parser.add_argument("--version", action="version", version=f"cdviz {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_validate(subparsers)
    _add_info(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``cdviz`` command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.func(args)
    except WorldError as error:
        _error(error)
        return EXIT_BAD_INPUT
    except CdvizError as error:
        _error(error)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
