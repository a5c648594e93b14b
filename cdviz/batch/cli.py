"""``cdviz batch``: run a study on Dask; ``cdviz batch report RESULTS``: summarise it.

Flags override the study file's fields. Exit codes: 0 every task of this run
finished with a plan, 1 some became failed rows (they are in the store, with
their reasons), 2 bad input, 130 interrupted (finished rows are saved).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import textwrap
from typing import Any

from cdviz.batch.spec import SETTING_NAMES, STRATEGIES, Study, StudyError, check_study, parse_values
from cdviz.world import OBJECTIVES

EXAMPLES = """\
examples:
  cdviz generate doorways --count 20 --seed 1 -o gen
  cdviz batch gen tutorial --objectives mcd,mcr --strategies best,reference --out study.sqlite
  cdviz batch --study study.toml --scheduler tcp://head:8786
  cdviz batch report study.sqlite --plots figures

A WORLD is a file, a glob ('gen/*.json'), a directory (its *.json) or a shipped world's
name. 'report' as the first word summarises a results file instead of running.

strategies:
""" + "\n".join(f"  {k:<10} {v}" for k, v in STRATEGIES.items())


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``cdviz batch`` (and its ``report`` form)."""
    p = subparsers.add_parser(
        "batch",
        help="run a study (worlds x objectives x strategies x settings x repeats) on Dask",
        description=textwrap.fill(
            "Run the cross product of worlds, objectives, strategies, planner settings "
            "and repeats on a Dask cluster (a local one by default), one row per task in a SQLite "
            "file, written as each task finishes; a re-run skips rows already there.",
            88,
        ),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("worlds", nargs="*", metavar="WORLD", help="worlds, or: report RESULTS")
    p.add_argument("--study", metavar="FILE.toml", help="a study file (flags override it)")
    p.add_argument("--objectives", help=f"comma-separated: {', '.join(OBJECTIVES)} (default mcd)")
    p.add_argument("--strategies", help="comma-separated (default: best); see below")
    p.add_argument("--horizon", help="MPC horizons L, e.g. 11,21 or 11:31:10")
    p.add_argument("--mi", help="overlap weights M_i, e.g. 0.5,0.9 or 0.3:0.9:0.2")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUES",
        help=f"sweep another setting ({', '.join(SETTING_NAMES)}), e.g. --set M_g=5,10",
    )
    p.add_argument("--repeats", type=int, help="runs of each cell (default 1)")
    p.add_argument("--time-limit", type=float, metavar="S", help="per task [s] (default 120)")
    p.add_argument("--retries", type=int, help="extra attempts after a failure (default 1)")
    p.add_argument("--resolution", type=float, metavar="M", help="reference grid [m] (default 0.1)")
    p.add_argument("--out", metavar="RESULTS", help="results file (default results.sqlite)")
    p.add_argument("--workers", type=int, metavar="N", help="local workers (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDR", help="existing Dask scheduler, tcp://HOST:8786")
    p.add_argument("--name", help="study name stored with each row")
    p.add_argument("--retry-failed", action="store_true", help="re-run failed rows too")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--plots", metavar="DIR", help="report: where to write figures")
    p.add_argument(
        "--by", help="report: group columns (default family,objective,strategy,horizon,M_i)"
    )
    p.set_defaults(func=run_cli)


def _study(args: argparse.Namespace) -> Study:
    """The study file (if any) with the flags applied."""
    from cdviz.batch.spec import load_study

    study = load_study(args.study) if args.study else Study()
    source = "command line"
    changes: dict[str, Any] = {}
    if args.worlds:
        changes["worlds"] = tuple(args.worlds)
    for name in ("objectives", "strategies"):
        if getattr(args, name):
            changes[name] = tuple(v.strip() for v in getattr(args, name).split(",") if v.strip())
    for name in (
        "repeats",
        "time_limit",
        "retries",
        "resolution",
        "out",
        "workers",
        "scheduler",
        "name",
    ):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    settings = dict(study.settings)
    if args.horizon:
        settings["horizon"] = parse_values(args.horizon, source, "--horizon")
    if args.mi:
        settings["M_i"] = parse_values(args.mi, source, "--mi")
    for item in args.set:
        name, _, values = item.partition("=")
        if not values:
            raise StudyError(source, "--set", item, "expected NAME=VALUES, e.g. M_g=5,10")
        settings[name.strip()] = parse_values(values, source, f"--set {name.strip()}")
    changes["settings"] = settings
    study = dataclasses.replace(study, **changes)
    check_study(study, source)
    if not study.worlds:
        raise StudyError(
            source, "worlds", "<none>", "give worlds on the command line or in --study"
        )
    return study


def run_cli(args: argparse.Namespace) -> int:
    """``cdviz batch ...``: run a study, or ``report`` on a results file."""
    try:
        if args.worlds[:1] == ["report"]:
            return _report(args)
        study = _study(args)
        from cdviz.batch.spec import expand, summarise

        tasks = expand(study)
    except StudyError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    from cdviz.batch.engine import run_study

    print(f"study {study.name!r}: {summarise(tasks)} -> {study.out}", flush=True)
    outcome = run_study(
        study, tasks, retry_failed=args.retry_failed, show_progress=not args.no_progress
    )
    rate = outcome.done + outcome.failed
    print(
        f"{outcome.done} done, {outcome.failed} failed ({outcome.retried} retried attempts), "
        f"{outcome.skipped} skipped, in {outcome.elapsed_s:.1f} s "
        f"(cluster start and warm-up {outcome.startup_s:.1f} s)"
        + (f", {rate / outcome.run_s:.2f} tasks/s" if rate and outcome.run_s else "")
    )
    if outcome.interrupted:
        return 130
    return 1 if outcome.failed else 0


def _report(args: argparse.Namespace) -> int:
    from cdviz.batch.report import DEFAULT_GROUPS, report

    if len(args.worlds) != 2:
        raise StudyError(
            "command line", "report", args.worlds[1:], "usage: cdviz batch report RESULTS"
        )
    groups = tuple(args.by.split(",")) if args.by else DEFAULT_GROUPS
    print(report(args.worlds[1], groups=groups, plots=args.plots))
    return 0


__all__ = ["add_parser", "run_cli"]
