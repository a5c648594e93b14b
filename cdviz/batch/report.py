"""``cdviz batch report RESULTS``: per-group summary tables and plots of a results file.

**Gap.** A row's optimality gap is ``(ours - ref) / ref`` against the
``reference`` row of the same world (same file bytes) and objective: for
``mcr`` the displaced obstacles' summed weights (their count when weights are
1), for ``mcd`` the summed displacement [m]. Both rows must be verified. A plan
that moves something where the reference moves nothing has an infinite gap
(``inf``; the plots leave it out and say how many). A study without the ``reference`` strategy has no gaps; the table says so.
A negative MCD gap means the local plan beat the grid reference, which is
resolution-optimal, not a bound on the continuous optimum.

**Per group** (default: family, objective, strategy, horizon, M_i): tasks,
failed rows, verified share (of all the group's tasks, failed ones included),
then median and p95 of gap, displacement [m], displaced count and task time [s]
over the group's verified rows.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cdviz.batch.store import NAMES, Store
from cdviz.errors import CdvizError

DEFAULT_GROUPS: tuple[str, ...] = ("family", "objective", "strategy", "horizon", "M_i")
COMPARED = {"mcr": "displaced_weight", "mcd": "total_displacement"}
"""The number each objective's gap compares."""


def gap(ours: float, ref: float) -> float:
    """(ours - ref) / ref; 0/0 is 0 and x/0 is inf."""
    if ref == 0:
        return 0.0 if ours == 0 else math.inf
    return (ours - ref) / ref


def with_gaps(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows, each with ``gap`` set where a verified reference row pairs with it."""
    refs = {
        (r["world_hash"], r["objective"]): r
        for r in rows
        if r["strategy"] == "reference" and r["status"] == "done" and r["verified"]
    }
    out = []
    for r in rows:
        row = dict(r)
        ref = refs.get((r["world_hash"], r["objective"]))
        key = COMPARED.get(r["objective"])
        ok = r["status"] == "done" and r["verified"] and r["strategy"] != "reference"
        row["gap"] = gap(r[key], ref[key]) if ok and ref is not None and key else None
        out.append(row)
    return out


def _stats(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    """Median and p95 (the sample at or above 95 %, no interpolation, so inf stays inf)."""
    present = sorted(v for v in values if v is not None and not math.isnan(v))
    if not present:
        return None, None
    p95 = present[max(0, math.ceil(0.95 * len(present)) - 1)]
    return float(np.median(present)), float(p95)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.3e}"
    return str(value)


def summary(rows: Sequence[Mapping[str, Any]], groups: Sequence[str]) -> list[dict[str, Any]]:
    """One dict per group: its keys, tasks, failed, verified share and (median, p95) statistics."""
    for g in groups:
        if g not in NAMES and g != "gap":
            raise CdvizError(f"--by: unknown column {g!r}; columns are {', '.join(NAMES)}")
    buckets: dict[tuple[Any, ...], list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        buckets[tuple(r[g] for g in groups)].append(r)
    table = []
    for key in sorted(buckets, key=lambda k: tuple(str(v) for v in k)):
        members = buckets[key]
        good = [r for r in members if r["status"] == "done" and r["verified"]]
        entry: dict[str, Any] = dict(zip(groups, key, strict=True))
        entry["tasks"] = len(members)
        entry["failed"] = sum(r["status"] == "failed" for r in members)
        entry["verified"] = len(good) / len(members)
        for name, column in (
            ("gap", "gap"),
            ("displacement", "total_displacement"),
            ("count", "displaced_count"),
            ("time_s", "time_s"),
        ):
            entry[name] = _stats([r[column] for r in good])
        gaps = [r["gap"] for r in members if r["gap"] is not None]
        entry["gap_rows"] = len(gaps)
        table.append(entry)
    return table


def format_table(table: Sequence[Mapping[str, Any]], groups: Sequence[str]) -> str:
    """The summary as an aligned text table (median / p95 per statistic)."""
    head = [
        *groups,
        "tasks",
        "failed",
        "verified",
        "gap med/p95",
        "disp [m] med/p95",
        "count med/p95",
        "time [s] med/p95",
    ]
    lines = []
    for e in table:
        pairs = [
            f"{_fmt(e[n][0])} / {_fmt(e[n][1])}" for n in ("gap", "displacement", "count", "time_s")
        ]
        lines.append(
            [
                *(_fmt(e[g]) for g in groups),
                str(e["tasks"]),
                str(e["failed"]),
                f"{e['verified']:.0%}",
                *pairs,
            ]
        )
    widths = (
        [max(len(h), *(len(line[k]) for line in lines)) for k, h in enumerate(head)]
        if lines
        else [len(h) for h in head]
    )

    def fmt(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *(fmt(line) for line in lines)])


def report(
    path: str | Path, groups: Sequence[str] = DEFAULT_GROUPS, plots: str | Path | None = None
) -> str:
    """Read a results file; return the text report and write the figures.

    Args:
        path: the SQLite results file of ``cdviz batch``.
        groups: columns to group by.
        plots: directory for the figures; default ``<results stem>-plots`` beside the file.

    Raises:
        CdvizError: the file does not exist or is not a results file.
    """
    path = Path(path)
    if not path.is_file():
        raise CdvizError(f"{path}: no such results file")
    with Store(path) as store:
        rows = with_gaps(store.rows([n for n in NAMES if n != "plan"]))
        failures = store.failures()
    if not rows:
        return f"{path}: no rows yet"
    table = summary(rows, groups)
    parts = [
        f"{path}: {len(rows)} rows, {sum(r['status'] == 'done' for r in rows)} done, "
        f"{sum(r['status'] == 'failed' for r in rows)} failed, {len(failures)} failed attempts logged",
        "",
        format_table(table, groups),
    ]
    if not any(r["gap"] is not None for r in rows):
        parts.append(
            "\nno gaps: add the 'reference' strategy to the study to compare against the grid optimum"
        )
    reasons = Counter(str(r["reason"]).split(":")[0] for r in rows if r["status"] == "failed")
    if reasons:
        parts.append(
            "\nfailed rows by reason: " + ", ".join(f"{k} {n}" for k, n in reasons.most_common())
        )
    out = Path(plots) if plots else path.with_name(path.stem + "-plots")
    try:
        written = write_plots(rows, table, groups, out)
    except ImportError:
        written = []
        parts.append("\nno figures: matplotlib is not installed (pip install 'cdviz[plot]')")
    if written:
        parts.append("\nfigures: " + ", ".join(str(p) for p in written))
    return "\n".join(parts)


def _label(entry: Mapping[str, Any], groups: Sequence[str]) -> str:
    return " ".join(_fmt(entry[g]) for g in groups if entry[g] is not None)


def write_plots(
    rows: Sequence[Mapping[str, Any]],
    table: Sequence[Mapping[str, Any]],
    groups: Sequence[str],
    out: Path,
) -> list[Path]:
    """Gap distributions per group and task time against obstacle count; returns the files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    by_group: dict[str, list[float]] = defaultdict(list)
    infinite: Counter[str] = Counter()
    for r in rows:
        if r["gap"] is not None:
            if math.isfinite(r["gap"]):
                by_group[_label(r, groups)].append(r["gap"])
            else:
                infinite[_label(r, groups)] += 1
    if by_group or infinite:
        # A group whose every gap is infinite still gets its row, empty but labelled.
        labels = sorted(set(by_group) | set(infinite))
        fig, ax = plt.subplots(figsize=(8, 0.5 * len(labels) + 1.5))
        ax.boxplot([by_group.get(k) or [math.nan] for k in labels], vert=False, showmeans=True)
        ticks = [f"{k} ({infinite[k]} inf)" if infinite[k] else k for k in labels]
        ax.set_yticks(range(1, len(labels) + 1), ticks, fontsize=8)
        ax.axvline(0.0, color="grey", lw=0.8)
        ax.set_xlabel("optimality gap (ours - reference) / reference")
        ax.set_title("gap against the grid reference, per group (verified pairs)")
        fig.tight_layout()
        written.append(out / "gap_distribution.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    series: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
    for r in rows:
        if r["status"] == "done" and r["obstacles"] is not None and r["time_s"] is not None:
            name = f"{r['strategy']} {r['objective']}"
            series[name][0].append(r["obstacles"])
            series[name][1].append(r["time_s"])
    for name in sorted(series):
        ax.scatter(*series[name], s=14, alpha=0.7, label=name)
    ax.set_xlabel("obstacles in the world")
    ax.set_ylabel("task time [s]")
    ax.set_title("time against obstacle count (finished tasks)")
    if series:
        ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(out / "time_vs_obstacles.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written


__all__ = ["COMPARED", "DEFAULT_GROUPS", "gap", "report", "summary", "with_gaps", "write_plots"]
