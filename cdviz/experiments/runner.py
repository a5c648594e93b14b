"""Running the rows: solve each with :func:`cdviz.plan.solve`, draw it, write the results.

:func:`run_experiments` solves each experiment (the world's planner settings
changed with :func:`dataclasses.replace`), draws one figure per experiment with
:mod:`cdviz.render`, and writes ``results.json`` (every raw number, the settings
used, the paper's numbers), ``report.md`` (:mod:`cdviz.experiments.report`),
``figures/<key>.png`` and ``plans/<key>.json``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cdviz.errors import CancelledError, CdvizError
from cdviz.experiments.provenance import code_version, machine_info
from cdviz.experiments.reading import METRICS, PlanReading, read_plan
from cdviz.experiments.report import format_value, report_markdown
from cdviz.experiments.rows import FULL, PAPER_MACHINE, QUICK, Experiment
from cdviz.experiments.trends import headline, trend_checks
from cdviz.world import PlannerSettings, World, load_world

FORMAT = "cdviz.experiments"
VERSION = 1

FIGURE_WIDTH = 1200
"""Width of each experiment's figure [pixels]; the height follows the world's aspect."""

Solver = Callable[[World, PlannerSettings], Any]
"""Something that solves a world: ``solve(world, settings) -> Plan`` (or a Plan JSON dict)."""

_REPEATED = ("overlap_solve_s", "displacement_stage_s")
"""Times taken as the median over repeated solves."""


def _load(name: str, worlds_dir: Path | None) -> World:
    if worlds_dir is None:
        return load_world(name)
    return load_world(Path(worlds_dir) / f"{name}.json")


def prepare(world: World, experiment: Experiment) -> tuple[World, PlannerSettings]:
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
    world, settings = prepare(original, experiment)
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
    first = read_plan(plan)
    ours = _metric_numbers(first)
    if repeats > 1:
        _add_repeats(ours, first, _solve_again(solve_once, repeats, ours))
    _add_outcome(ours, first, _heavy_ids(original))
    record["ours"] = ours
    record["ratio"] = _ratios(ours, experiment.paper)
    if not ours["verified"]:
        record["status"] = "unverified"
    return record, original, plan


def _metric_numbers(reading: PlanReading) -> dict[str, Any]:
    """The plan's ``METRICS``, and its extra timings (build vs MPC loop) when it has them."""
    metrics = reading.metrics
    ours: dict[str, Any] = {k: metrics[k] for k in METRICS if k in metrics}
    for key, value in metrics.items():
        if key.endswith("_s") and key not in ours and isinstance(value, (int, float)):
            ours[key] = value
    return ours


def _solve_again(
    solve_once: Callable[[], Any], repeats: int, ours: dict[str, Any]
) -> list[PlanReading]:
    """``repeats - 1`` more plans; a failure stops there and is noted as ``repeat_error``."""
    plans: list[PlanReading] = []
    try:
        for _ in range(repeats - 1):
            plans.append(read_plan(solve_once()))
    except (CancelledError, KeyboardInterrupt):
        raise
    except Exception as error:  # noqa: BLE001 - the first solve stands
        ours["repeat_error"] = f"{type(error).__name__}: {error}"
    return plans


def _add_repeats(ours: dict[str, Any], first: PlanReading, again: list[PlanReading]) -> None:
    """Median times over every solve (each run's kept), and whether the plans agree."""
    readings = [first, *again]
    for key in _REPEATED:
        runs: list[Any] = [r.metrics.get(key) for r in readings]
        if all(isinstance(v, (int, float)) for v in runs):
            ours[f"{key}_runs"] = runs
            ours[key] = statistics.median(runs)
    ours["repeats_agree"] = all(_same_solution(first, r) for r in again)


def _add_outcome(ours: dict[str, Any], reading: PlanReading, heavy: set[str]) -> None:
    """Which obstacles moved (heavy and light), held-up steps, verification."""
    displaced = list(reading.moved_to)
    ours["displaced_ids"] = displaced
    ours["held_up_steps"] = held_up_steps(reading.states)
    ours["heavy_displaced"] = sum(1 for d in displaced if d in heavy)
    ours["light_displaced"] = len(displaced) - ours["heavy_displaced"]
    ours.setdefault("displaced_count", len(displaced))
    ours["verified"] = reading.verified
    ours["problems"] = list(reading.problems)


def _same_solution(a: PlanReading, b: PlanReading) -> bool:
    """Whether two plans displace the same obstacles to the same poses (1e-6)."""
    moved_a, moved_b = a.moved_to, b.moved_to
    return moved_a.keys() == moved_b.keys() and all(
        math.dist(moved_a[k], moved_b[k]) <= 1e-6 for k in moved_a
    )


def held_up_steps(states: Sequence[Sequence[float]]) -> int:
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
    chosen, repeats = choose_rows(quick, experiments, repeats)
    started = time.perf_counter()
    records: list[dict[str, Any]] = []
    for experiment in chosen:
        record, world, plan = run_one(
            experiment,
            worlds_dir=None if worlds_dir is None else Path(worlds_dir),
            solve=solve,
            repeats=repeats,
        )
        write_row(out, experiment, record, plan, world=world, figures=figures)
        records.append(record)
        if log is not None:
            log(_log_line(record))
    return write_outputs(
        out, records, quick=quick, repeats=repeats, elapsed_s=time.perf_counter() - started
    )


def choose_rows(
    quick: bool, experiments: Sequence[Experiment] | None, repeats: int | None
) -> tuple[tuple[Experiment, ...], int]:
    """The rows to run (``experiments``, else ``QUICK`` or ``FULL``) and the repeats to use.

    Raises:
        CdvizError: repeats below 1, or two rows with one key.
    """
    chosen = tuple(experiments) if experiments is not None else QUICK if quick else FULL
    repeats = (1 if quick else 3) if repeats is None else repeats
    if repeats < 1:
        raise CdvizError(f"repeats: found {repeats}; expected an integer >= 1")
    keys = [e.key for e in chosen]
    if len(set(keys)) != len(keys):
        raise CdvizError(f"experiment keys must be unique, got {keys}")
    return chosen, repeats


def write_row(
    out: Path,
    experiment: Experiment,
    record: dict[str, Any],
    plan: Any,
    *,
    world: World | None = None,
    worlds_dir: Path | None = None,
    figures: bool = True,
) -> None:
    """Write a solved row's plan and figure, and note their paths in its record.

    Args:
        world: the world as drawn (original weights); loaded from ``worlds_dir`` or the
            shipped worlds when not given (a row solved elsewhere, by ``cdviz.batch``).
    """
    if plan is None:
        return
    (out / "plans").mkdir(parents=True, exist_ok=True)
    data = read_plan(plan).data
    (out / "plans" / f"{experiment.key}.json").write_text(json.dumps(data, indent=1))
    record["plan"] = f"plans/{experiment.key}.json"
    if not figures:
        return
    if world is None:
        try:
            world = _load(experiment.world, worlds_dir)
        except CdvizError:
            return
    from cdviz.render import render

    drawn = dataclasses.replace(world, name=f"{world.name} [{experiment.label}]")
    path = render(drawn, plan, out / "figures" / f"{experiment.key}.png", size=_figure_size(world))
    record["figure"] = str(path.relative_to(out))


def write_outputs(
    out: Path, records: list[dict[str, Any]], *, quick: bool, repeats: int, elapsed_s: float
) -> dict[str, Any]:
    """Judge the trends and write ``results.json`` and ``report.md``; returns the results."""
    results = {
        "format": FORMAT,
        "version": VERSION,
        "quick": quick,
        "repeats": repeats,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "elapsed_s": elapsed_s,
        "machine": machine_info(),
        "code": code_version(),
        "paper_machine": PAPER_MACHINE,
        "experiments": records,
        "checks": trend_checks(records),
        "headline": headline(records),
    }
    out.mkdir(parents=True, exist_ok=True)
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
        f"{format_value(ours.get('total_displacement'))} m, overlap stage "
        f"{format_value(ours.get('overlap_stage_s'))} s, wall {format_value(record.get('wall_s'))} s"
    )
