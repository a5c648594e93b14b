"""The ``cdviz`` command: one subcommand per job, each a ``_cmd_<name>(args) -> int``.

This module builds the parser and dispatches. The small commands live here; the
bigger ones (``info``, ``solve``) have a module each in :mod:`cdviz.commands`, with
``add_parser(subparsers)`` and ``run(args)``, and ``generate`` and ``batch`` live
in their own packages.

Exit codes: 0 success, 2 bad input (an invalid world, a usage error), 1 other
failures. Errors are one line on stderr, ``error: <file>: <field>: found <value>;
<allowed>``.

To add a command, write ``_add_<name>(subparsers)`` that registers its parser with
``func=_cmd_<name>`` and call it from :func:`build_parser`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cdviz import __version__
from cdviz.commands import info, solve
from cdviz.commands.console import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK
from cdviz.commands.console import error as _error
from cdviz.commands.console import say as _say
from cdviz.commands.console import world_help as _world_help
from cdviz.commands.info import describe_shape, info_rows
from cdviz.commands.solve import DEFAULT_TIME_BUDGET_S, STRATEGIES, planner_settings
from cdviz.errors import CdvizError, WorldError
from cdviz.world import (
    MAX_COORDINATE,
    MAX_FILE_BYTES,
    MAX_JSON_DEPTH,
    MAX_OBSTACLES,
    MAX_POLYGON_VERTICES,
    MIN_LIMIT,
    MIN_SHAPE_SIZE,
    load_world,
)

_cmd_info = info.run
_cmd_solve = solve.run
"""The command functions that moved, under this module's ``_cmd_<name>`` names."""

# --------------------------------------------------------------------------- validate


def _add_validate(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="check world files; one line per world",
        description="Check world files against world format v1. Prints one OK line per valid "
        "world and one error line (stderr) per invalid one; exits 2 if any is invalid.",
        epilog=f"Caps: files up to {MAX_FILE_BYTES} bytes, {MAX_OBSTACLES} obstacles, "
        f"{MAX_POLYGON_VERTICES} vertices per polygon, |coordinates| <= {MAX_COORDINATE:g} m, "
        f"nesting <= {MAX_JSON_DEPTH}. Floors: shapes >= {MIN_SHAPE_SIZE:g} m across, robot "
        f"limits >= {MIN_LIMIT:g}. Files are UTF-8 without a byte-order mark. "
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
        _say(
            f"OK {argument}: {world.name!r}, {len(world.obstacles)} obstacles "
            f"({len(world.movable)} movable, {len(world.fixed)} fixed)"
        )
    return status


# --------------------------------------------------------------------------- serve


def _add_serve(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="open the interactive editor in the browser (viser)",
        description="Start the editor: drag obstacles, start and goal; solve in a worker "
        "thread; watch the trajectory and the displaced obstacles.",
    )
    parser.add_argument("world", nargs="?", default="abcd", metavar="WORLD", help=_world_help())
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    parser.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="also accept browser connections from this origin (e.g. http://lab-pc:8080; "
        "repeatable; '*' accepts any). By default only pages served by this editor may "
        "connect, so other web pages cannot drive it.",
    )
    parser.set_defaults(func=_cmd_serve)


def _cmd_serve(args: argparse.Namespace) -> int:
    load_world(args.world)  # a bad world fails here with the usual one-line error
    from cdviz.app import serve

    serve(args.world, host=args.host, port=args.port, allow_origins=args.allow_origin)
    return EXIT_OK


# --------------------------------------------------------------------------- render


def _add_render(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="draw a world and a plan like the paper's figures (PNG, SVG, PDF)",
        description="Draw a world, and a plan if given: the trajectory with overlapped "
        "obstacles, then the displaced obstacles in cyan with their old poses faint. "
        "Needs matplotlib (pip install 'cdviz[plot]').",
    )
    parser.add_argument("world", metavar="WORLD", help=_world_help())
    parser.add_argument("plan", nargs="?", metavar="PLAN.json", help="a plan written by solve")
    parser.add_argument(
        "-o", "--output", required=True, metavar="FILE", help="out.png, out.svg or out.pdf"
    )
    parser.add_argument(
        "--size", default="1600x800", help="WIDTHxHEIGHT in pixels (default 1600x800)"
    )
    parser.add_argument(
        "--stage",
        choices=("both", "overlap", "displaced"),
        default="both",
        help="with a plan: draw the overlap stage, the displaced obstacles, or both panels "
        "(default both)",
    )
    parser.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    from cdviz.render import render

    world = load_world(args.world)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise WorldError("--size", "", args.size, "expected WIDTHxHEIGHT, e.g. 1600x800") from None
    plan = None
    if args.plan:
        from cdviz.plan import load_plan

        plan = load_plan(args.plan)
    path = render(world, plan, args.output, size=(width, height), stage=args.stage)
    print(f"wrote {path}")
    return EXIT_OK


# --------------------------------------------------------------------------- experiments


def _add_experiments(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "experiments",
        help="reproduce the paper's tables on the shipped worlds; write a report",
        description="Run the paper's experiments (tables 1 and 2, the disk robot, roomba, "
        "world19, two-rooms) and write report.md, results.json and figures. Exits 1 if any "
        "row gave no verified plan. Options are those of `python -m cdviz.experiments`.",
        add_help=False,
    )
    # Every option is forwarded to cdviz.experiments.main (see main() below).
    parser.set_defaults(func=_cmd_experiments, options=[])


def _cmd_experiments(args: argparse.Namespace) -> int:
    from cdviz.experiments import main as experiments_main

    return experiments_main(
        list(args.options), prog="cdviz experiments", default_out=Path("experiments")
    )


# --------------------------------------------------------------------------- gap


def _add_gap(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "gap",
        help="compare the two-stage result with the grid references (exact MCR, MCD)",
        description="For each world: the two-stage result, the reference result, the gap "
        "(ours - ref) / ref between verified plans and both times. A world or a side that "
        "fails gives its row an error; the table is still printed (exit code 1).",
    )
    parser.add_argument("worlds", nargs="+", metavar="WORLD", help=_world_help())
    parser.add_argument(
        "--resolution",
        type=float,
        default=None,
        help="grid resolution [m] (default: the finest grid within the references' size "
        "budget, per world; the table says which)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="per reference search, grid build included [s] (default 8)",
    )
    parser.add_argument("--json", metavar="OUT.json", help="also write the rows as JSON")
    parser.set_defaults(func=_cmd_gap)


def _cmd_gap(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from cdviz.compare import REFERENCE_TIME_LIMIT, gap_report, gap_table

    limit = REFERENCE_TIME_LIMIT if args.time_limit is None else args.time_limit
    reports: list[dict] = []
    for argument in args.worlds:
        try:
            world = load_world(argument)
            reports.append(gap_report(world, resolution=args.resolution, time_limit=limit))
        except CdvizError as error:  # one bad world is that row's error, not the table's
            reports.append({"world": argument, "error": str(error)})
    print(gap_table(reports))
    if args.json:
        Path(args.json).write_text(json.dumps(reports, indent=2, default=str) + "\n")
    failed = any(
        "error" in r
        or any("error" in r[o][side] for o in ("mcr", "mcd") for side in ("ours", "reference"))
        for r in reports
    )
    return EXIT_FAILURE if failed else EXIT_OK


# --------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="cdviz",
        description="Constraint displacement motion planning (MCD / MCR): plan a path "
        "through movable obstacles, then displace (or remove) the fewest / least.",
        epilog="Run 'cdviz COMMAND --help' for a command's options. Exit codes: 0 success, "
        "1 failure (e.g. no verified plan), 2 bad input (an invalid world or option), "
        "130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"cdviz {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_validate(subparsers)
    info.add_parser(subparsers)
    solve.add_parser(subparsers)
    _add_serve(subparsers)
    _add_render(subparsers)
    _add_experiments(subparsers)
    _add_gap(subparsers)
    _add_study_commands(subparsers)
    return parser


def _add_study_commands(subparsers: argparse._SubParsersAction) -> None:
    """`generate` and `batch` keep their parsers in their own modules (issue 13)."""
    from cdviz import generate
    from cdviz.batch import cli as batch_cli

    generate.add_parser(subparsers)
    batch_cli.add_parser(subparsers)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``cdviz`` command line; returns the exit code."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command == "experiments":
        args.options = extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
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


__all__ = [  # with the names cdviz.cli had before info and solve moved to cdviz.commands
    "DEFAULT_TIME_BUDGET_S",
    "STRATEGIES",
    "build_parser",
    "describe_shape",
    "info_rows",
    "main",
    "planner_settings",
]


if __name__ == "__main__":
    sys.exit(main())
