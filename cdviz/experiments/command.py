"""``python -m cdviz.experiments`` (and ``cdviz experiments``): run the rows, write the report."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cdviz.errors import CdvizError
from cdviz.experiments.rows import FULL, QUICK
from cdviz.experiments.runner import rewrite_report, run_experiments


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m cdviz.experiments --out DIR [--quick] [--worlds DIR] [--only KEY ...]
    [--repeats N] [--report-only]``; exit 0 when every row gave a verified plan, 1 otherwise."""
    parser = argparse.ArgumentParser(
        prog="python -m cdviz.experiments",
        description="Run the paper's experiments on the shipped worlds; write a report.",
    )
    parser.add_argument("--out", required=True, type=Path, help="output directory")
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
    bad = [r["key"] for r in results["experiments"] if r["status"] != "ok"]
    print(f"wrote {args.out / 'report.md'} and {args.out / 'results.json'}")
    if bad:
        print(f"not ok: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
