"""``python -m cdviz.experiments`` (and ``cdviz experiments``): run the rows, write the report."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cdviz.errors import CdvizError
from cdviz.experiments.rows import FULL, QUICK, Experiment
from cdviz.experiments.runner import rewrite_report, run_experiments


def main(
    argv: Sequence[str] | None = None,
    *,
    prog: str = "python -m cdviz.experiments",
    default_out: Path | None = None,
) -> int:
    """``python -m cdviz.experiments --out DIR [--quick] [--worlds DIR] [--only KEY ...]
    [--repeats N] [--report-only]``; exit 0 when every row gave a verified plan, 1 otherwise.

    ``prog``: the program name its help and errors show (``cdviz experiments`` from the
    CLI); ``default_out``: where to write without ``--out`` (else ``--out`` is required).
    """
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Run the paper's experiments on the shipped worlds; write a report.",
    )
    if default_out is None:
        parser.add_argument("--out", required=True, type=Path, help="output directory")
    else:
        parser.add_argument(
            "--out",
            type=Path,
            default=default_out,
            help=f"output directory (default: {default_out})",
        )
    parser.add_argument("--quick", action="store_true", help="one small experiment only")
    parser.add_argument("--worlds", type=Path, default=None, help="read worlds from this dir")
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="KEY", help="run only these experiment keys"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="solves per experiment for the timings (default 3, or 1 with --quick)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="solve the rows in parallel on a local Dask cluster of N workers (cdviz.batch); "
        "finished rows are kept in DIR/experiments.sqlite and a re-run skips them",
    )
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDR", help="or on an existing Dask cluster"
    )
    parser.add_argument(
        "--retries", type=int, default=1, help="with --workers: extra attempts after a failure"
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=1800.0,
        metavar="S",
        help="with --workers: limit per row, its repeats included [s]",
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite report.md from the results.json in --out, without solving",
    )
    args = parser.parse_args(argv)
    if args.report_only:
        try:
            rewrite_report(args.out)
        except CdvizError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        print(f"wrote {args.out / 'report.md'}")
        return 0
    chosen = None
    if args.only:
        known = {e.key: e for e in (*FULL, *QUICK)}
        missing = [k for k in args.only if k not in known]
        if missing:
            parser.error(f"unknown experiment keys {missing}; known: {', '.join(known)}")
        chosen = [known[k] for k in args.only]
    if args.workers is not None or args.scheduler is not None:
        return _on_cluster(args, chosen)
    try:
        results = run_experiments(
            args.out,
            quick=args.quick,
            worlds_dir=args.worlds,
            experiments=chosen,
            repeats=args.repeats,
            log=lambda line: print(line, file=sys.stderr, flush=True),
        )
    except CdvizError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return _summary(args.out, results)


def _summary(out: Path, results: dict[str, Any]) -> int:
    bad = [r["key"] for r in results["experiments"] if r["status"] != "ok"]
    print(f"wrote {out / 'report.md'} and {out / 'results.json'}")
    if bad:
        print(f"not ok: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0


def _on_cluster(args: argparse.Namespace, chosen: list[Experiment] | None) -> int:
    """The rows solved on Dask by :mod:`cdviz.batch.experiments` (same outputs)."""
    from cdviz.batch.experiments import run_experiments_on_cluster
    from cdviz.batch.spec import Study

    if args.workers is not None and args.workers < 1:
        print(f"error: --workers: found {args.workers}; expected an integer >= 1", file=sys.stderr)
        return 2
    cluster = Study(workers=args.workers, scheduler=args.scheduler, retries=max(0, args.retries))
    try:
        results = run_experiments_on_cluster(
            args.out,
            cluster,
            quick=args.quick,
            worlds_dir=args.worlds,
            experiments=chosen,
            repeats=args.repeats,
            time_limit=args.time_limit,
        )
    except CdvizError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if results is None:
        print("interrupted: finished rows are kept; run again to finish", file=sys.stderr)
        return 130
    return _summary(args.out, results)
