"""The Markdown report: each table beside the paper's numbers, the trends, the machine."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cdviz.experiments.rows import GROUPS
from cdviz.experiments.trends import headline


def _headline_lines(results: Mapping[str, Any]) -> list[str]:
    h = results.get("headline") or headline(results["experiments"])
    checks = results.get("checks", [])
    judged = [c for c in checks if c.get("judged", c["holds"] is not None)]
    agree = sum(1 for c in judged if c["holds"])
    lines = [
        "## Headline",
        "",
        f"- Verified plans: {h['verified_rows']} of {h['rows']} rows.",
        f"- Trends of the paper: {agree} {'agrees' if agree == 1 else 'agree'}, "
        f"{len(judged) - agree} {'goes' if len(judged) - agree == 1 else 'go'} the other way, "
        f"{len(checks) - len(judged)} not judged (a row gave no verified plan).",
    ]
    verified = {
        r["key"] for r in results["experiments"] if r.get("ours", {}).get("verified", False)
    }

    def caveat(*keys: str) -> str:
        bad = [k for k in keys if k not in verified]
        return f" **Not a solution: `{'`, `'.join(bad)}` unverified.**" if bad else ""

    for key, ratio in h.get("mcd_over_shortest_displacement", {}).items():
        paper = h["paper_mcd_over_shortest_displacement"][key]
        lines.append(
            f"- abcd MCD `{key}` total displacement / shortest path's: {format_value(ratio)} "
            f"(paper: {format_value(paper)}).{caveat(key, 't1_shortest')}"
        )
    for key, ratio in h.get("mcr_over_shortest_count", {}).items():
        paper = h["paper_mcr_over_shortest_count"][key]
        lines.append(
            f"- abcd MCR `{key}` displaced count / shortest path's: {format_value(ratio)} "
            f"(paper: {format_value(paper)}).{caveat(key, 't2_shortest')}"
        )
    if "displacement_ms_per_obstacle" in h:
        lines.append(
            f"- Displacement stage per overlapped obstacle: "
            f"{format_value(h['displacement_ms_per_obstacle'])} ms (paper: about "
            f"{format_value(h['paper_displacement_ms_per_obstacle'])} ms with fmincon; ratio "
            f"{format_value(h['ratio_displacement_per_obstacle'])})."
        )
    return [*lines, ""]


def format_value(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        # Short times and ratios keep two significant digits or more.
        if value != 0 and abs(value) < 0.01:
            digits += 2
        elif value != 0 and abs(value) < 1:
            digits += 1
        return f"{value:.{digits}f}"
    return str(value)


# Columns: header, where the number comes from ("ours", "paper", "ratio" or "row"), its name.
_Column = tuple[str, str, str]
_TIME = [
    ("overlap stage [s]", "ours", "overlap_stage_s"),
    ("paper overlap stage [s]", "paper", "overlap_stage_s"),
    ("ratio ours/paper", "ratio", "overlap_stage_s"),
    ("of which build [s]", "ours", "overlap_build_s"),
    ("MPC loop [s]", "ours", "overlap_solve_s"),
    ("ratio MPC loop/paper", "ratio", "overlap_solve_s"),
    ("MPC steps", "ours", "overlap_steps"),
    ("iterations", "ours", "overlap_iterations"),
]
_DISPLACEMENT = [
    ("total displacement [m]", "ours", "total_displacement"),
    ("paper total displacement [m]", "paper", "total_displacement"),
]
_COUNT = [
    ("displaced", "ours", "displaced_count"),
    ("paper displaced", "paper", "displaced_count"),
]
_TAIL = [
    ("displacement stage [s]", "ours", "displacement_stage_s"),
    ("wall [s]", "row", "wall_s"),
    ("verified", "ours", "verified"),
]
COLUMNS: dict[str, list[_Column]] = {
    "table1": [*_TIME, *_DISPLACEMENT, *_COUNT[:1], *_TAIL],
    "table2": [*_TIME, *_COUNT, ("total displacement [m]", "ours", "total_displacement"), *_TAIL],
    "disk": [*_COUNT, *_DISPLACEMENT, ("overlap stage [s]", "ours", "overlap_stage_s"), *_TAIL],
    "scenes": [*_COUNT, *_TIME, ("total displacement [m]", "ours", "total_displacement"), *_TAIL],
    "weights": [
        *_COUNT,
        ("heavy displaced", "ours", "heavy_displaced"),
        ("paper heavy displaced", "paper", "heavy_displaced"),
        ("light displaced", "ours", "light_displaced"),
        ("total displacement [m]", "ours", "total_displacement"),
        ("overlap stage [s]", "ours", "overlap_stage_s"),
        *_TAIL,
    ],
    "quick": [
        ("overlap stage [s]", "ours", "overlap_stage_s"),
        ("total displacement [m]", "ours", "total_displacement"),
        ("displaced", "ours", "displaced_count"),
        ("path length [m]", "ours", "path_length"),
        *_TAIL,
    ],
}
"""The report's table columns per group: (header, source, name) with source one of
``ours``, ``paper``, ``ratio`` (ours/paper) or ``row`` (the record itself)."""


def _cell(record: Mapping[str, Any], source: str, name: str) -> str:
    if source == "row":
        return format_value(record.get(name))
    return format_value(record.get(source, {}).get(name))


def _settings_cell(r: Mapping[str, Any]) -> str:
    s = r.get("settings")
    if not s:
        return "—"
    seed = "" if r.get("seed", "default") == "default" else f", seed={r['seed']}"
    return f"{s['objective']}, L={s['horizon']}, M_x={s['M_x']:g}, M_i={s['M_i']:g}{seed}"


def _table(group: str, records: Sequence[Mapping[str, Any]]) -> list[str]:
    columns = COLUMNS[group]
    header = ["experiment", "settings", *(c[0] for c in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in records:
        label = f"{r['label']} (`{r['key']}`)"
        if r["status"] not in ("ok",):
            label += f" **{r['status']}**"
        cells = [label, _settings_cell(r), *(_cell(r, src, name) for _, src, name in columns)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


_INTRO = """\
## Read this first

- **The worlds are reconstructions.** The paper publishes no coordinates; `abcd`,
  `abcd-disk`, `roomba`, `world19` and `two-rooms` are reconstructions of the character of
  the scenes it shows, written by seeded recipes (`tools/make_worlds.py`); each world's
  `description` says what it reconstructs. Obstacle counts, sizes and positions differ
  from the paper's, so numbers can agree in trend and order of magnitude, not digit for
  digit.
- **Times are not like for like.** The paper's overlap-stage time is, in its words,
  "essentially the code generation time" of FORCESPRO on the machine below; ours is
  CasADi building (or loading) the NLP plus the receding-horizon MPC loop, on this machine.
  Every time has its ratio ours/paper. Solvers are compiled with gcc once per structure
  (robot, horizon, objective, budgets) and cached, on disk and in the process: the "of
  which build" column is a compile (cold cache), a load from disk, or about 0 when an
  earlier row built the same structure; "MPC loop" excludes it. "Overlap stage" and
  "build" are the first solve's; "MPC loop" and "displacement stage" are medians over the
  repeated solves (see the top of the report; the paper's times are averages). The cores
  may be shared with other work (see the load average below).
- **M_x or M_i?** Tables 1 and 2 label the varied weight "M_x", but the text says M_i was
  varied (Table 1: "We set M_x=4.07 and use M_i=0.3, M_i=0.5 and M_i=0.7"; Table 2:
  "We use M_x=0.5, M_i=0.5 ... increased to M_i=0.7"). We vary M_i and keep each world's
  M_x: our state term is a smooth distance to the goal (see `cdviz.overlap`), not the
  paper's literal ||x||^2, so M_x values do not carry over. Table 2's last row says 0.9
  where the text says 0.7 gave the 9-obstacle solution; we run 0.9, the table's value.
- **Other inconsistencies in the paper:** the MCR figure's caption calls (a)-(b) a
  13-obstacle solution where the text says 12; the circular-robot caption calls the
  8-obstacle solution the one "with smaller displacement magnitude" where the text says
  it is greater (6.61 m vs 3.45 m). We compare with the text.
- **cdviz's MCR is steered beyond the paper.** By default `cdviz.plan.solve` lets the
  MCR overlap stage follow a grid path that pays per unit of weight for each movable
  obstacle it enters (`OverlapOptions.mcr_route`). Rows marked "plain MPC" (`seed=off`)
  run the paper's plain receding-horizon MPC instead; the trend verdicts use the default
  rows.
- The shortest-path rows ignore the movable obstacles in the overlap stage (no overlap
  cost); the displacement stage then clears whatever that path crosses. The paper does not
  give its horizon; we use L=21 in Table 1 and L=10 in Table 2.
"""


def _repeats_agree(records: Sequence[Mapping[str, Any]]) -> str:
    flags = {r["key"]: r["ours"].get("repeats_agree") for r in records if r.get("ours")}
    if all(v is None for v in flags.values()):
        return "not repeated"
    differ = [k for k, v in flags.items() if v is False]
    return "yes" if not differ else "no, they differ for " + ", ".join(f"`{k}`" for k in differ)


def _code_line(code: Mapping[str, Any] | None) -> str:
    if code is None:
        return "Code: not recorded."
    if not code.get("commit"):
        return "Code: not a git checkout."
    line = f"Code: cdviz commit `{code['commit']}`"
    if code.get("uncommitted"):
        line += " with uncommitted changes in " + ", ".join(f"`{p}`" for p in code["uncommitted"])
    return line + "."


def report_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of a results dict (as written to ``results.json``)."""
    records = results["experiments"]
    m = results["machine"]
    lines = [
        "# cdviz: the paper's experiments",
        "",
        f"Generated by `python -m cdviz.experiments` (`cdviz experiments`) on "
        f"{results['created']} in {results['elapsed_s']:.1f} s"
        + (" (quick run: one small experiment, not the paper's)." if results["quick"] else "."),
        f"Each experiment was solved {results.get('repeats', 1)} time(s); the plans agree "
        f"between repeats: {_repeats_agree(records)}.",
        "Raw numbers: `results.json`; plans: `plans/`; figures: `figures/`.",
        _code_line(results.get("code")),
        "",
        *_headline_lines(results),
        _INTRO,
        "## Machine",
        "",
        "| | this run | the paper |",
        "|---|---|---|",
        f"| platform | {m['platform']} | Ubuntu 18.04 LTS |",
        f"| CPU | {m['cpu']} | Intel Core i7-10510U @ 1.80GHz |",
        f"| cores | {m['cores']} ({m['usable_cores']} usable by this process) | 8 |",
        f"| load average at start (1, 5, 15 min) | "
        f"{', '.join(str(v) for v in m.get('load_average', [])) or 'unknown'} | — |",
        f"| software | Python {m['python']}, CasADi {m['casadi']}, numpy {m['numpy']}, "
        f"shapely {m['shapely']}, cdviz {m['cdviz']} | MATLAB R2021a, FORCESPRO, fmincon |",
        "",
    ]
    checks = results.get("checks", [])
    for group, title in GROUPS.items():
        rows = [r for r in records if r["group"] == group]
        if not rows:
            continue
        lines += [f"## {title}", "", *_table(group, rows), ""]
        failed = [r for r in rows if r["error"] or r.get("ours", {}).get("problems")]
        for r in failed:
            problems = "; ".join(r.get("ours", {}).get("problems", [])) or r["error"]
            lines.append(f"- `{r['key']}` {r['status']}: {problems}")
        keys = {r["key"] for r in rows}
        for c in checks:
            if not set(c["keys"]) <= keys:
                continue
            if c["holds"] is None:
                lines.append(f"- Trend *{c['statement']}*: not checked (a row failed).")
            elif not c.get("judged", True):
                said = "agree" if c["holds"] else "go the other way"
                rows_named = ", ".join(f"`{k}`" for k in c["unverified"])
                lines.append(
                    f"- Trend *{c['statement']}*: **not judged**, {rows_named} gave no "
                    f"verified plan; taken at face value its numbers would {said}."
                )
            elif c["holds"]:
                lines.append(f"- Trend *{c['statement']}*: **agrees** with the paper.")
            else:
                lines.append(
                    f"- Trend *{c['statement']}*: **goes the other way here.** "
                    f"Possible reason: {c['why_not']}."
                )
        for r in rows:
            ids = r.get("ours", {}).get("displaced_ids")
            if ids is not None:
                lines.append(f"- `{r['key']}` displaced: {', '.join(ids) or 'none'}.")
        lines.append("")
        for r in rows:
            if r.get("figure"):
                lines += [f"![{r['label']}]({r['figure']})", ""]
    return "\n".join(lines).rstrip() + "\n"
