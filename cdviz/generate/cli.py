"""``cdviz generate``: the parser (registered by :mod:`cdviz.cli`) and the command."""

from __future__ import annotations

import argparse
import textwrap

from cdviz.errors import CdvizError
from cdviz.generate.families import FAMILIES
from cdviz.generate.worlds import DEFAULT_OBSTACLES, ROBOT_SHAPES, generate
from cdviz.world import (
    MODELS,
)


def families_help() -> str:
    """The family list for ``--help`` and the README."""
    lines = [f"  {f.name:<15} {f.summary}" for f in FAMILIES.values()]
    return "families:\n" + "\n".join(lines)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz generate``."""
    parser = subparsers.add_parser(
        "generate",
        help="write seeded families of world files for studies",
        description=textwrap.fill(
            "Write COUNT seeded worlds of a family to DIR (same seed, same bytes). "
            "Every world is validated, its obstacles are apart and clear of start and goal, and "
            "its route claim is checked with shapely: 'blocked' families have no collision-free "
            "route but one among their fixed obstacles; open ones have a collision-free route.",
            88,
        ),
        epilog=families_help()
        + f"\n\nRobots: shapes {', '.join(ROBOT_SHAPES)}; models {', '.join(MODELS)}.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("family", choices=sorted(FAMILIES), metavar="FAMILY", help="see below")
    parser.add_argument("--count", type=int, default=10, help="worlds to write (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the family (default 0)")
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument(
        "--obstacles",
        type=int,
        metavar="N",
        help=f"most obstacles per world (default: the family's, <= {DEFAULT_OBSTACLES})",
    )
    parser.add_argument("--robot", choices=sorted(ROBOT_SHAPES), help="robot shape (default box)")
    parser.add_argument("--model", choices=MODELS, help="robot model (default omni)")
    parser.set_defaults(func=run_cli)


def run_cli(args: argparse.Namespace) -> int:
    """``cdviz generate``: write the worlds, print one line per file."""
    if args.count < 0:
        raise CdvizError(f"--count must be >= 0, found {args.count}")
    paths = generate(
        args.family,
        args.count,
        args.seed,
        args.out,
        obstacles=args.obstacles,
        robot=args.robot,
        model=args.model,
    )
    for path in paths:
        print(path)
    return 0


__all__ = ["add_parser", "families_help", "run_cli"]
