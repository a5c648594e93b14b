"""The paper's experiments on the shipped reconstructions: tables, figures and a report.

:func:`run_experiments` solves each experiment with :func:`cdviz.plan.solve`
(the world's planner settings changed with :func:`dataclasses.replace`),
draws one figure per experiment with :mod:`cdviz.render`, and writes

- ``results.json``: every raw number, the settings used, the paper's numbers;
- ``report.md``: each table beside the paper's numbers, the ratio ours/paper
  for every time, the machine, and whether each trend agrees with the paper;
- ``figures/<key>.png`` and ``plans/<key>.json``.

Run it as ``python -m cdviz.experiments --out DIR [--quick]`` (or
``cdviz experiments --out DIR``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cdviz.errors import CancelledError, CdvizError
from cdviz.world import PlannerSettings, World, load_world

if TYPE_CHECKING:
    from cdviz.plan import Seed

FORMAT = "cdviz.experiments"
VERSION = 1

FIGURE_WIDTH = 1200
"""Width of each experiment's figure [pixels]; the height follows the world's aspect."""

Solver = Callable[[World, PlannerSettings], Any]
"""Something that solves a world: ``solve(world, settings) -> Plan`` (or a Plan JSON dict)."""

PAPER_MACHINE = (
    "Intel Core i7-10510U CPU @ 1.80GHz x 8, 16 GB RAM, Ubuntu 18.04 LTS; overlap stage "
    "with FORCESPRO (its time is 'essentially the code generation time'), displacement "
    "stage with MATLAB fmincon (about 1 s per overlapping obstacle)"
)


@dataclass(frozen=True)
class Experiment:
    """One solve: a world, the settings changed from its planner, the paper's numbers."""

    key: str
    """Unique name; also the figure and plan file names."""
    group: str
    """The table it belongs to (``GROUPS``)."""
    world: str
    """Shipped world name (or file stem under ``worlds_dir``)."""
    label: str
    """Row label, in the paper's notation."""
    settings: Mapping[str, Any] = field(default_factory=dict)
    """Fields of :class:`PlannerSettings` replaced in the world's planner."""
    weights: str = "file"
    """Obstacle weights: ``file`` as in the world, ``equal`` all set to 1."""
    paper: Mapping[str, Any] = field(default_factory=dict)
    """The paper's numbers for this row (same names as the metrics)."""
    seed: Seed = "default"
    """How the overlap stage is steered: ``default`` (cdviz's :func:`cdviz.plan.solve`
    defaults; MCR follows a weighted grid path) or a ``seed`` value of
    :func:`cdviz.plan.solve` (``off``: the paper's plain MPC)."""


GROUPS: dict[str, str] = {
    "table1": "Table 1: MCD, L-shaped robot, abcd",
    "table2": "Table 2: MCR, L-shaped robot, abcd",
    "disk": "Circular robot, abcd-disk: minimum displacement vs fewest obstacles",
    "scenes": "roomba and world19: solution size and time",
    "weights": "two-rooms: MCR with equal vs object-specific weights (the Discussion)",
    "quick": "Quick check: tutorial, shortest path vs MCD",
}

FULL: tuple[Experiment, ...] = (
    # Table 1. The text: "We set M_x=4.07 and use M_i=0.3, M_i=0.5 and M_i=0.7"; the
    # table's column says M_x. The shortest path ignores the movable obstacles; the
    # text says it displaces 13 obstacles.
    Experiment(
        "t1_shortest",
        "table1",
        "abcd",
        "shortest path",
        {"objective": "shortest", "horizon": 21},
        paper={"overlap_stage_s": 3.75, "total_displacement": 21.71, "displaced_count": 13},
    ),
    Experiment(
        "t1_L11_Mi0.7",
        "table1",
        "abcd",
        "L=11, M_i=0.7",
        {"objective": "mcd", "horizon": 11, "M_i": 0.7},
        paper={"overlap_stage_s": 6.98, "total_displacement": 19.52},
    ),
    Experiment(
        "t1_L21_Mi0.3",
        "table1",
        "abcd",
        "L=21, M_i=0.3",
        {"objective": "mcd", "horizon": 21, "M_i": 0.3},
        paper={"overlap_stage_s": 13.35, "total_displacement": 20.01},
    ),
    Experiment(
        "t1_L21_Mi0.5",
        "table1",
        "abcd",
        "L=21, M_i=0.5",
        {"objective": "mcd", "horizon": 21, "M_i": 0.5},
        paper={"overlap_stage_s": 13.34, "total_displacement": 18.63},
    ),
    Experiment(
        "t1_L21_Mi0.7",
        "table1",
        "abcd",
        "L=21, M_i=0.7",
        {"objective": "mcd", "horizon": 21, "M_i": 0.7},
        paper={"overlap_stage_s": 13.38, "total_displacement": 17.72},
    ),
    # Table 2. The text: M_x=0.5, M_i=0.5 gives 12 obstacles, M_i=0.7 gives 9; the
    # table's rows say M_x=0.5 and M_x=0.9.
    Experiment(
        "t2_shortest",
        "table2",
        "abcd",
        "shortest path",
        {"objective": "shortest", "horizon": 10},
        paper={"overlap_stage_s": 3.69, "displaced_count": 13},
    ),
    Experiment(
        "t2_L10_Mi0.5",
        "table2",
        "abcd",
        "L=10, M_i=0.5",
        {"objective": "mcr", "horizon": 10, "M_i": 0.5},
        paper={"overlap_stage_s": 6.87, "displaced_count": 12},
    ),
    Experiment(
        "t2_L10_Mi0.9",
        "table2",
        "abcd",
        "L=10, M_i=0.9",
        {"objective": "mcr", "horizon": 10, "M_i": 0.9},
        paper={"overlap_stage_s": 6.91, "displaced_count": 9},
    ),
    # The circular robot: "13 obstacles are displaced with the combined displacement
    # magnitude being 3.45 m. An 8-obstacle solution ... 6.61 m".
    Experiment(
        "disk_mcd",
        "disk",
        "abcd-disk",
        "MCD (minimum displacement)",
        {"objective": "mcd"},
        paper={"displaced_count": 13, "total_displacement": 3.45},
    ),
    Experiment(
        "disk_mcr",
        "disk",
        "abcd-disk",
        "MCR (fewest obstacles)",
        {"objective": "mcr"},
        paper={"displaced_count": 8, "total_displacement": 6.61},
    ),
    # "While the overlap stage takes 10.2 seconds for [roomba], the computation time for
    # [world19] is 13.2 seconds"; 2-obstacle and 8-obstacle MCD solutions.
    Experiment(
        "roomba_mcd",
        "scenes",
        "roomba",
        "roomba, MCD",
        {"objective": "mcd"},
        paper={"overlap_stage_s": 10.2, "displaced_count": 2},
    ),
    Experiment(
        "world19_mcd",
        "scenes",
        "world19",
        "world19, MCD",
        {"objective": "mcd"},
        paper={"overlap_stage_s": 13.2, "displaced_count": 8},
    ),
    # The Discussion: 17 obstacles, 6 large and heavy. Equal weights: "a large object
    # must be removed"; heavy ones weighted 10: "removes two smaller obstacles".
    Experiment(
        "rooms_equal",
        "weights",
        "two-rooms",
        "MCR, all weights 1",
        {"objective": "mcr"},
        weights="equal",
        paper={"displaced_count": 1, "heavy_displaced": 1},
    ),
    Experiment(
        "rooms_weighted",
        "weights",
        "two-rooms",
        "MCR, heavy weights 10",
        {"objective": "mcr"},
        paper={"displaced_count": 2, "heavy_displaced": 0},
    ),
)

_PLAIN_TWINS = ("t2_L10_Mi0.5", "t2_L10_Mi0.9", "disk_mcr", "rooms_equal", "rooms_weighted")
# cdviz's MCR follows a weighted grid path by default (beyond the paper); each MCR row is
# also run with the paper's plain MPC (seed="off") beside it.
FULL = tuple(
    row
    for e in FULL
    for row in (
        (e, dataclasses.replace(e, key=f"{e.key}_plain", label=f"{e.label}, plain MPC", seed="off"))
        if e.key in _PLAIN_TWINS
        else (e,)
    )
)

QUICK: tuple[Experiment, ...] = (
    Experiment("quick_shortest", "quick", "tutorial", "shortest path", {"objective": "shortest"}),
    Experiment("quick_mcd", "quick", "tutorial", "MCD", {"objective": "mcd"}),
)

# Numbers copied from each row's result, and the metrics they come from.
_METRICS = (
    "reached_goal",
    "goal_error",
    "displaced_count",
    "total_displacement",
    "total_rotation",
    "path_length",
    "overlap_stage_s",
    "displacement_stage_s",
    "overlap_steps",
    "overlap_iterations",
    "overlap_status",
    "touched_count",
    "overlapped_count",
)


# --------------------------------------------------------------------------- running


def machine_info() -> dict[str, Any]:
    """Where the experiments ran: platform, CPU model, cores, Python and library versions."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count() or 0

    def version(module: str) -> str:
        try:
            return str(__import__(module).__version__)
        except (ImportError, AttributeError):
            return "not installed"

    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        load = []
    return {
        "load_average": load,
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count() or 0,
        "usable_cores": usable,
        "python": platform.python_version(),
        "casadi": version("casadi"),
        "numpy": version("numpy"),
        "shapely": version("shapely"),
        "matplotlib": version("matplotlib"),
        "cdviz": version("cdviz"),
    }


def code_version() -> dict[str, Any]:
    """The git commit of the cdviz checkout that ran, and its uncommitted solver/world files.

    Empty fields when cdviz is not run from a git checkout (an installed wheel).
    """
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--", "cdviz", "worlds"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": "", "uncommitted": []}
    changed = sorted(
        path
        for path in (line[3:].strip() for line in status.splitlines() if line[:2].strip())
        if not path.startswith("cdviz/app/")  # the editor does not touch the solve
    )
    return {"commit": commit, "uncommitted": changed}


def _load(name: str, worlds_dir: Path | None) -> World:
    if worlds_dir is None:
        return load_world(name)
    return load_world(Path(worlds_dir) / f"{name}.json")


def _prepare(world: World, experiment: Experiment) -> tuple[World, PlannerSettings]:
    """The world with the experiment's weights, and the planner settings to solve with."""
    unknown = set(experiment.settings) - {f.name for f in dataclasses.fields(PlannerSettings)}
    if unknown:
        raise CdvizError(f"experiment {experiment.key}: unknown settings {sorted(unknown)}")
    settings = dataclasses.replace(world.planner, **experiment.settings)
    if experiment.weights == "equal":
        world = dataclasses.replace(
            world, obstacles=tuple(dataclasses.replace(o, weight=1.0) for o in world.obstacles)
        )
    elif experiment.weights != "file":
        raise CdvizError(
            f"experiment {experiment.key}: weights {experiment.weights!r}; allowed: file, equal"
        )
    return world, settings


def _heavy_ids(world: World) -> set[str]:
    """Movable obstacles that are heavier than the rest (weight > 1 in the world file)."""
    return {o.id for o in world.movable if o.weight > 1.0}


def run_one(
    experiment: Experiment,
    *,
    worlds_dir: Path | None = None,
    solve: Solver | None = None,
    repeats: int = 1,
) -> tuple[dict[str, Any], World | None, Any]:
    """Solve one experiment, ``repeats`` times for the timings.

    The first solve gives the plan, the overlap-stage time and its build time (a cold
    or cached build, as the run found it); the MPC loop and displacement-stage times are
    the medians over all solves, each run's times are kept under ``<name>_runs``, and
    ``repeats_agree`` says whether every solve gave the same displacements.

    Returns:
        The result record (settings, our numbers, the paper's, ratios, status),
        the world as drawn (original weights), and the plan (None if it failed).
    """
    record: dict[str, Any] = {
        "key": experiment.key,
        "group": experiment.group,
        "world": experiment.world,
        "label": experiment.label,
        "weights": experiment.weights,
        "paper": dict(experiment.paper),
        "status": "ok",
        "error": "",
    }
    try:
        original = _load(experiment.world, worlds_dir)
    except CdvizError as error:
        record.update(status="missing world", error=str(error))
        return record, None, None
    world, settings = _prepare(original, experiment)
    record["settings"] = dataclasses.asdict(settings)
    record["obstacles"] = len(world.obstacles)
    record["movable"] = len(world.movable)
    if solve is None:
        from cdviz.plan import solve as plan_solve

        solve = plan_solve
    record["seed"] = experiment.seed

    def solve_once() -> Any:
        assert solve is not None
        if experiment.seed == "default":
            return solve(world, settings)
        return solve(world, settings, seed=experiment.seed)  # type: ignore[call-arg]

    started = time.perf_counter()
    try:
        plan = solve_once()
    except (CancelledError, KeyboardInterrupt):
        raise
    except Exception as error:  # noqa: BLE001 - one failed row must not lose the others
        record.update(status="solve failed", error=f"{type(error).__name__}: {error}")
        record["wall_s"] = time.perf_counter() - started
        return record, original, None
    record["wall_s"] = time.perf_counter() - started
    data = _plan_dict(plan)
    metrics = data.get("metrics", {})
    ours: dict[str, Any] = {k: metrics[k] for k in _METRICS if k in metrics}
    # Extra timings (build vs MPC loop) when the plan carries them.
    for key, value in metrics.items():
        if key.endswith("_s") and key not in ours and isinstance(value, (int, float)):
            ours[key] = value
    if repeats > 1:
        datas = [data]
        try:
            for _ in range(repeats - 1):
                again = solve_once()
                datas.append(_plan_dict(again))
        except (CancelledError, KeyboardInterrupt):
            raise
        except Exception as error:  # noqa: BLE001 - the first solve stands
            ours["repeat_error"] = f"{type(error).__name__}: {error}"
        for key in _REPEATED:
            runs = [d.get("metrics", {}).get(key) for d in datas]
            if all(isinstance(v, (int, float)) for v in runs):
                ours[f"{key}_runs"] = runs
                ours[key] = statistics.median(runs)
        ours["repeats_agree"] = all(_same_solution(data, d) for d in datas[1:])
    displaced = [str(d["id"]) for d in data.get("displaced", [])]
    heavy = _heavy_ids(original)
    ours["displaced_ids"] = displaced
    ours["held_up_steps"] = _held_up_steps(data.get("states", []))
    ours["heavy_displaced"] = sum(1 for d in displaced if d in heavy)
    ours["light_displaced"] = len(displaced) - ours["heavy_displaced"]
    ours.setdefault("displaced_count", len(displaced))
    ours["verified"] = bool(data.get("verified", False))
    ours["problems"] = [str(p) for p in data.get("problems", [])]
    record["ours"] = ours
    record["ratio"] = _ratios(ours, experiment.paper)
    if not ours["verified"]:
        record["status"] = "unverified"
    return record, original, plan


def _plan_dict(plan: Any) -> dict[str, Any]:
    """Plan JSON v1 data of a Plan (anything with ``to_dict()``) or of a plan dict."""
    return plan.to_dict() if hasattr(plan, "to_dict") else dict(plan)


_REPEATED = ("overlap_solve_s", "displacement_stage_s")
"""Times taken as the median over repeated solves."""


def _same_solution(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether two plans displace the same obstacles to the same poses (1e-6)."""
    moved_a = {d["id"]: d["to"] for d in a.get("displaced", [])}
    moved_b = {d["id"]: d["to"] for d in b.get("displaced", [])}
    return moved_a.keys() == moved_b.keys() and all(
        math.dist(moved_a[k], moved_b[k]) <= 1e-6 for k in moved_a
    )


def _held_up_steps(states: Sequence[Sequence[float]]) -> int:
    """MPC steps in which the robot moved less than a tenth of its median step: held up."""
    xy = [(float(s[0]), float(s[1])) for s in states]
    steps = sorted(math.dist(a, b) for a, b in zip(xy, xy[1:], strict=False))
    if not steps:
        return 0
    median = steps[len(steps) // 2]
    return sum(1 for d in steps if d < 0.1 * median)


def _ratios(ours: Mapping[str, Any], paper: Mapping[str, Any]) -> dict[str, float]:
    """ours / paper for every time; the MPC loop alone is also set against the paper's
    overlap-stage time (whose build, code generation, is not separated in the paper)."""
    ratios: dict[str, float] = {}
    for key, value in paper.items():
        if not (key.endswith("_s") and isinstance(value, (int, float)) and value > 0):
            continue
        if isinstance(ours.get(key), (int, float)):
            ratios[key] = float(ours[key]) / value
        if key == "overlap_stage_s" and isinstance(ours.get("overlap_solve_s"), (int, float)):
            ratios["overlap_solve_s"] = float(ours["overlap_solve_s"]) / value
    return ratios


def _figure_size(world: World) -> tuple[int, int]:
    """Pixels for a two-panel figure: FIGURE_WIDTH wide, tall enough for the panels' aspect."""
    from cdviz.render import STACK_ASPECT, world_aspect

    aspect = world_aspect(world)
    width = FIGURE_WIDTH
    if aspect > STACK_ASPECT:  # panels stacked
        return width, int(min(1400, 2 * width / aspect + 180))
    return width, int(min(1400, max(360, width / 2 / aspect + 140)))


def run_experiments(
    out_dir: str | Path,
    *,
    quick: bool = False,
    worlds_dir: str | Path | None = None,
    solve: Solver | None = None,
    experiments: Sequence[Experiment] | None = None,
    figures: bool = True,
    repeats: int | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the paper's experiments and write report.md, results.json, figures and plans.

    Args:
        out_dir: directory to write into (created).
        quick: run only the small ``QUICK`` set (tutorial: shortest vs MCD).
        worlds_dir: read ``<name>.json`` worlds from here instead of the shipped ones.
        solve: the planner, ``solve(world, settings) -> Plan``; :func:`cdviz.plan.solve`
            by default.
        experiments: run these instead of ``FULL`` / ``QUICK``.
        figures: draw one figure per experiment (needs matplotlib).
        repeats: solves per experiment for the timings (see :func:`run_one`); by default
            3 for the full set and 1 for ``quick``.
        log: called with one line per finished experiment.

    Returns:
        The results (what ``results.json`` holds).
    """
    out = Path(out_dir)
    (out / "plans").mkdir(parents=True, exist_ok=True)
    chosen = tuple(experiments) if experiments is not None else QUICK if quick else FULL
    repeats = (1 if quick else 3) if repeats is None else repeats
    if repeats < 1:
        raise CdvizError(f"repeats: found {repeats}; expected an integer >= 1")
    keys = [e.key for e in chosen]
    if len(set(keys)) != len(keys):
        raise CdvizError(f"experiment keys must be unique, got {keys}")
    started = time.perf_counter()
    records: list[dict[str, Any]] = []
    for experiment in chosen:
        record, world, plan = run_one(
            experiment,
            worlds_dir=None if worlds_dir is None else Path(worlds_dir),
            solve=solve,
            repeats=repeats,
        )
        if plan is not None:
            data = _plan_dict(plan)
            (out / "plans" / f"{experiment.key}.json").write_text(json.dumps(data, indent=1))
            record["plan"] = f"plans/{experiment.key}.json"
        if figures and world is not None and plan is not None:
            from cdviz.render import render

            drawn = dataclasses.replace(world, name=f"{world.name} [{experiment.label}]")
            path = render(
                drawn, plan, out / "figures" / f"{experiment.key}.png", size=_figure_size(world)
            )
            record["figure"] = str(path.relative_to(out))
        records.append(record)
        if log is not None:
            log(_log_line(record))
    results = {
        "format": FORMAT,
        "version": VERSION,
        "quick": quick,
        "repeats": repeats,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "elapsed_s": time.perf_counter() - started,
        "machine": machine_info(),
        "code": code_version(),
        "paper_machine": PAPER_MACHINE,
        "experiments": records,
        "checks": trend_checks(records),
        "headline": headline(records),
    }
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / "report.md").write_text(report_markdown(results))
    return results


def rewrite_report(out_dir: str | Path) -> dict[str, Any]:
    """Re-judge the trends and rewrite report.md from an existing results.json (no solving).

    Raises:
        CdvizError: when ``out_dir`` holds no readable results.json.
    """
    path = Path(out_dir) / "results.json"
    try:
        results = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise CdvizError(f"{path}: cannot read experiment results ({error})") from error
    if results.get("format") != FORMAT:
        raise CdvizError(f"{path}: format {results.get('format')!r}; expected {FORMAT!r}")
    for record in results["experiments"]:
        if record.get("ours"):
            record["ratio"] = _ratios(record["ours"], record["paper"])
    results["checks"] = trend_checks(results["experiments"])
    results["headline"] = headline(results["experiments"])
    path.write_text(json.dumps(results, indent=1) + "\n")
    (Path(out_dir) / "report.md").write_text(report_markdown(results))
    return results


def _log_line(record: Mapping[str, Any]) -> str:
    ours = record.get("ours")
    if not ours:
        return f"{record['key']}: {record['status']} {record['error']}"
    return (
        f"{record['key']}: {record['status']}, {ours.get('displaced_count')} displaced, "
        f"{_num(ours.get('total_displacement'))} m, overlap stage "
        f"{_num(ours.get('overlap_stage_s'))} s, wall {_num(record.get('wall_s'))} s"
    )


# --------------------------------------------------------------------------- trends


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
            f"- abcd MCD `{key}` total displacement / shortest path's: {_num(ratio)} "
            f"(paper: {_num(paper)}).{caveat(key, 't1_shortest')}"
        )
    for key, ratio in h.get("mcr_over_shortest_count", {}).items():
        paper = h["paper_mcr_over_shortest_count"][key]
        lines.append(
            f"- abcd MCR `{key}` displaced count / shortest path's: {_num(ratio)} "
            f"(paper: {_num(paper)}).{caveat(key, 't2_shortest')}"
        )
    if "displacement_ms_per_obstacle" in h:
        lines.append(
            f"- Displacement stage per overlapped obstacle: "
            f"{_num(h['displacement_ms_per_obstacle'])} ms (paper: about "
            f"{_num(h['paper_displacement_ms_per_obstacle'])} ms with fmincon; ratio "
            f"{_num(h['ratio_displacement_per_obstacle'])})."
        )
    return [*lines, ""]


# --------------------------------------------------------------------------- report


def _num(value: Any, digits: int = 2) -> str:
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
        return _num(record.get(name))
    return _num(record.get(source, {}).get(name))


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


# --------------------------------------------------------------------------- command line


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


__all__ = [
    "FULL",
    "GROUPS",
    "code_version",
    "headline",
    "QUICK",
    "Experiment",
    "machine_info",
    "report_markdown",
    "rewrite_report",
    "run_experiments",
    "run_one",
    "trend_checks",
]

if __name__ == "__main__":
    raise SystemExit(main())
