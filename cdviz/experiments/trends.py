"""The paper's trends, judged on our numbers, and the headline figures beside the paper's."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class _Trend:
    statement: str
    keys: tuple[str, ...]
    holds: Callable[[Mapping[str, Mapping[str, Any]]], bool]
    why: str | Callable[[Mapping[str, Mapping[str, Any]]], str]
    """What may explain it going the other way (said only when it does); a callable
    builds the text from the rows' numbers."""

    def explain(self, ours: Mapping[str, Mapping[str, Any]]) -> str:
        if isinstance(self.why, str):
            return self.why
        try:
            return self.why(ours)
        except (KeyError, TypeError, ValueError):
            return "unknown"


def _value(ours: Mapping[str, Mapping[str, Any]], key: str, name: str) -> float:
    return float(ours[key][name])


_LOCAL_ONLY = (
    "the overlap stage is a local method (receding-horizon NMPC, one initial guess), so a "
    "small change of weight or world can land it in a different local optimum"
)
_LOCAL = f"{_LOCAL_ONLY}; and our world is a reconstruction, not the paper's"
_PROXY = (
    "the overlap stage minimises the overlap depth of conservative bounding circles, a "
    "proxy for the exact displacement the second stage computes afterwards; less circle "
    "overlap need not mean less exact displacement"
)
_MCR = (
    "the MCR cost h(L) = eta L / (L + eps) is nearly a step, so its gradient says little "
    "until an obstacle is touched; and when the robot is held up, cdviz's MCR relaxes the "
    "weights of untouched obstacles (OverlapOptions.mcr_patience, mcr_relax) so that it "
    "can push on, which lets it touch obstacles it would otherwise avoid"
)

TRENDS: tuple[_Trend, ...] = (
    _Trend(
        "every MCD row displaces less in total than the shortest path",
        ("t1_shortest", "t1_L11_Mi0.7", "t1_L21_Mi0.3", "t1_L21_Mi0.5", "t1_L21_Mi0.7"),
        lambda r: all(
            _value(r, k, "total_displacement") < _value(r, "t1_shortest", "total_displacement")
            for k in ("t1_L11_Mi0.7", "t1_L21_Mi0.3", "t1_L21_Mi0.5", "t1_L21_Mi0.7")
        ),
        f"{_PROXY}; {_LOCAL}",
    ),
    _Trend(
        "with L=21, a larger M_i gives no more total displacement (paper: 20.01 > 18.63 > 17.72 m)",
        ("t1_L21_Mi0.3", "t1_L21_Mi0.5", "t1_L21_Mi0.7"),
        lambda r: (
            _value(r, "t1_L21_Mi0.3", "total_displacement")
            >= _value(r, "t1_L21_Mi0.5", "total_displacement")
            >= _value(r, "t1_L21_Mi0.7", "total_displacement")
        ),
        f"{_PROXY}; {_LOCAL}",
    ),
    _Trend(
        "the shorter look-ahead L=11 displaces more than L=21 at M_i=0.7 (paper: 19.52 > 17.72 m)",
        ("t1_L11_Mi0.7", "t1_L21_Mi0.7"),
        lambda r: (
            _value(r, "t1_L11_Mi0.7", "total_displacement")
            > _value(r, "t1_L21_Mi0.7", "total_displacement")
        ),
        "a shorter horizon is not always worse for a local method: it commits later to a "
        f"side of each obstacle; {_LOCAL}",
    ),
    _Trend(
        "the MPC loop takes longer with L=21 than with L=11 (the paper's overlap stage: "
        "13.4 s vs 7.0 s)",
        ("t1_L11_Mi0.7", "t1_L21_Mi0.7"),
        lambda r: (
            _value(r, "t1_L21_Mi0.7", "overlap_solve_s")
            > _value(r, "t1_L11_Mi0.7", "overlap_solve_s")
        ),
        lambda r: (
            "our loop time is the number of MPC steps times the time per step, and a shorter "
            "horizon can need more steps and iterations: here L=11 ran "
            f"{r['t1_L11_Mi0.7']['overlap_steps']} steps with "
            f"{r['t1_L11_Mi0.7']['overlap_iterations']} solver iterations, L=21 "
            f"{r['t1_L21_Mi0.7']['overlap_steps']} steps with "
            f"{r['t1_L21_Mi0.7']['overlap_iterations']}; the rows ran one after another on "
            "shared cores, so a row's loop time also depends on what else ran (the paper's "
            "time is mostly code generation, which grows with L)"
        ),
    ),
    _Trend(
        "every MCR row displaces fewer obstacles than the shortest path (paper: 12, 9 < 13)",
        ("t2_shortest", "t2_L10_Mi0.5", "t2_L10_Mi0.9"),
        lambda r: all(
            _value(r, k, "displaced_count") < _value(r, "t2_shortest", "displaced_count")
            for k in ("t2_L10_Mi0.5", "t2_L10_Mi0.9")
        ),
        f"{_MCR}; {_LOCAL}",
    ),
    _Trend(
        "a larger M_i in MCR displaces no more obstacles (paper: 12 at 0.5, 9 at 0.9)",
        ("t2_L10_Mi0.5", "t2_L10_Mi0.9"),
        lambda r: (
            _value(r, "t2_L10_Mi0.9", "displaced_count")
            <= _value(r, "t2_L10_Mi0.5", "displaced_count")
        ),
        f"{_MCR}; {_LOCAL}",
    ),
    _Trend(
        "abcd-disk: MCD displaces less in total than MCR (paper: 3.45 m < 6.61 m)",
        ("disk_mcd", "disk_mcr"),
        lambda r: (
            _value(r, "disk_mcd", "total_displacement")
            < _value(r, "disk_mcr", "total_displacement")
        ),
        lambda r: (
            "MCD's path is "
            f"{r['disk_mcd']['path_length']:.2f} m and touches "
            f"{r['disk_mcd']['displaced_count']} obstacles, MCR's {r['disk_mcr']['path_length']:.2f} m "
            f"and {r['disk_mcr']['displaced_count']}: with h(L) = L the MCD cost grows only "
            "linearly with overlap depth, weakly against the progress terms, so it keeps to "
            "the short way through the middle rows, while MCR's nearly-step cost per new "
            f"obstacle pays for a detour around them; {_PROXY}; {_LOCAL}"
        ),
    ),
    _Trend(
        "abcd-disk: MCR displaces fewer obstacles than MCD (paper: 8 < 13)",
        ("disk_mcd", "disk_mcr"),
        lambda r: (
            _value(r, "disk_mcr", "displaced_count") < _value(r, "disk_mcd", "displaced_count")
        ),
        f"{_MCR}; {_LOCAL}",
    ),
    _Trend(
        "two-rooms, equal weights: the MCR solution displaces a heavy (large) obstacle",
        ("rooms_equal",),
        lambda r: _value(r, "rooms_equal", "heavy_displaced") >= 1,
        "the MCR cost is not a pure count: h(L) = eta L / (L + eps) approaches eta only for "
        "depths well above eps, so two shallow touches of small obstacles can cost less than "
        "a deep pass through a large one, and the two routes also differ in the progress "
        f"terms; {_LOCAL}",
    ),
    _Trend(
        "two-rooms, heavy ones weighted 10: the MCR solution displaces no heavy obstacle",
        ("rooms_weighted",),
        lambda r: _value(r, "rooms_weighted", "heavy_displaced") == 0,
        lambda r: (
            (
                f"the robot was held up for {r['rooms_weighted']['held_up_steps']} MPC steps "
                "(see the figure); a held-up MCR robot relaxes the weights of untouched "
                "obstacles step by step (OverlapOptions.mcr_patience, mcr_relax), and a "
                "relaxed heavy obstacle is no longer ten times dearer"
                if r["rooms_weighted"]["held_up_steps"]
                else "the robot was never held up, so the MCR cost itself preferred the heavy "
                "obstacle: its nearly-step cost is paid once per obstacle, however deep"
            )
            + f"; {_LOCAL}"
        ),
    ),
    _Trend(
        "quick check: MCD displaces no more in total than the shortest path",
        ("quick_shortest", "quick_mcd"),
        lambda r: (
            _value(r, "quick_mcd", "total_displacement")
            <= _value(r, "quick_shortest", "total_displacement") + 1e-9
        ),
        f"{_PROXY}; {_LOCAL_ONLY}",
    ),
)


def trend_checks(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For each paper trend whose rows ran: does it hold in our numbers?

    A trend over MCR rows that have plain-MPC twins (``<key>_plain``) is judged twice:
    on cdviz's default rows, and again with the twins in their place.
    """
    ours = {r["key"]: r["ours"] for r in records if r.get("ours")}
    present = {r["key"] for r in records}
    checks: list[dict[str, Any]] = []
    for trend in TRENDS:
        variants = [("", {k: k for k in trend.keys})]
        if any(f"{k}_plain" in present for k in trend.keys):
            twin = {k: f"{k}_plain" if f"{k}_plain" in present else k for k in trend.keys}
            variants.append(("plain MPC: ", twin))
        for prefix, rename in variants:
            keys = [rename[k] for k in trend.keys]
            if not set(keys) <= present:
                continue
            # The trend's own row names, bound to this variant's rows.
            rows = {k: ours[rename[k]] for k in trend.keys if rename[k] in ours}
            holds: bool | None = None
            if len(rows) == len(trend.keys):
                try:
                    holds = bool(trend.holds(rows))
                except (KeyError, TypeError, ValueError):
                    holds = None
            # A row that is not a verified plan is no solution: shown, not judged.
            unverified = [k for k in keys if not ours.get(k, {}).get("verified", False)]
            checks.append(
                {
                    "statement": prefix + trend.statement,
                    "keys": keys,
                    "holds": holds,
                    "judged": holds is not None and not unverified,
                    "unverified": unverified,
                    "why_not": "" if holds or holds is None else trend.explain(rows),
                }
            )
    return checks


def headline(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The few numbers a reader wants first, each beside the paper's (also in results.json)."""
    ours = {r["key"]: r["ours"] for r in records if r.get("ours")}
    out: dict[str, Any] = {
        "rows": len(records),
        "verified_rows": sum(1 for o in ours.values() if o.get("verified")),
    }
    base = ours.get("t1_shortest", {}).get("total_displacement")
    if base:
        out["mcd_over_shortest_displacement"] = {
            key: ours[key]["total_displacement"] / base
            for key in ("t1_L11_Mi0.7", "t1_L21_Mi0.3", "t1_L21_Mi0.5", "t1_L21_Mi0.7")
            if key in ours and "total_displacement" in ours[key]
        }
        out["paper_mcd_over_shortest_displacement"] = {
            "t1_L11_Mi0.7": 19.52 / 21.71,
            "t1_L21_Mi0.3": 20.01 / 21.71,
            "t1_L21_Mi0.5": 18.63 / 21.71,
            "t1_L21_Mi0.7": 17.72 / 21.71,
        }
    base = ours.get("t2_shortest", {}).get("displaced_count")
    if base:
        out["mcr_over_shortest_count"] = {
            key: ours[key]["displaced_count"] / base
            for key in ("t2_L10_Mi0.5", "t2_L10_Mi0.9", "t2_L10_Mi0.5_plain", "t2_L10_Mi0.9_plain")
            if key in ours and "displaced_count" in ours[key]
        }
        out["paper_mcr_over_shortest_count"] = {
            "t2_L10_Mi0.5": 12 / 13,
            "t2_L10_Mi0.9": 9 / 13,
            "t2_L10_Mi0.5_plain": 12 / 13,
            "t2_L10_Mi0.9_plain": 9 / 13,
        }
    seconds = sum(float(o.get("displacement_stage_s", 0.0)) for o in ours.values())
    overlapped = sum(
        int(o.get("overlapped_count", o.get("displaced_count", 0))) for o in ours.values()
    )
    if overlapped:
        out["displacement_ms_per_obstacle"] = 1000.0 * seconds / overlapped
        out["paper_displacement_ms_per_obstacle"] = 1000
        out["ratio_displacement_per_obstacle"] = out["displacement_ms_per_obstacle"] / 1000.0
    return out
