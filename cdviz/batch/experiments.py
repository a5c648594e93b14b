"""``cdviz experiments --workers N`` (or ``--scheduler ADDR``): the paper's rows on the batch engine.

Each experiment row is one job on Dask (:func:`run_job` calls
:func:`cdviz.experiments.run_one` on a worker, with the world's text shipped
along and the row's repeats inside the job, so its timings are one worker's).
Finished rows go to ``DIR/experiments.sqlite`` as they finish, keyed by a hash
of the row's definition, the world's bytes, the repeats and the cdviz version:
a re-run solves only what is missing. When every row is in, the client draws
the figures and writes ``plans/``, ``results.json`` and ``report.md`` exactly as
the serial run does (:func:`cdviz.experiments.runner.write_outputs`), so the
report's content does not depend on where the rows were solved.

A row that raises, passes its time limit or loses its worker is retried
``retries`` times; then it enters the report as ``solve failed`` with the reason.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import socket
import sqlite3
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from cdviz import __version__
from cdviz.batch.spec import Study
from cdviz.cancel import CancelToken
from cdviz.errors import CancelledError, CdvizError
from cdviz.experiments.rows import Experiment
from cdviz.world import world_path

TIME_LIMIT_S = 1800.0
"""Default limit per row [s]: a row solves up to 3 times, on the largest worlds."""


@dataclass(frozen=True)
class ExperimentJob:
    """One experiment row to solve on a worker."""

    key: str
    experiment: Experiment
    world_text: str
    repeats: int
    time_limit: float


def job_key(experiment: Experiment, world_bytes: bytes, repeats: int) -> str:
    """What a row's result depends on: its definition, the world, the repeats, the release."""
    text = json.dumps(
        {
            "experiment": dataclasses.asdict(experiment),
            "world": hashlib.sha256(world_bytes).hexdigest(),
            "repeats": repeats,
            "cdviz": __version__,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def make_jobs(
    experiments: Sequence[Experiment],
    repeats: int,
    worlds_dir: Path | None = None,
    time_limit: float = TIME_LIMIT_S,
) -> list[ExperimentJob]:
    """A job per row, each carrying its world's text (a missing world fails on the worker)."""
    jobs = []
    for e in experiments:
        try:
            path = world_path(e.world) if worlds_dir is None else worlds_dir / f"{e.world}.json"
            data = path.read_bytes()
        except (OSError, CdvizError):
            data = b""
        text = data.decode("utf-8", errors="replace")
        jobs.append(ExperimentJob(job_key(e, data, repeats), e, text, repeats, time_limit))
    return jobs


def run_job(job: ExperimentJob) -> dict[str, Any]:
    """Solve one row on this worker; the row's record and plan, or a failed row with its reason."""
    from cdviz.experiments.runner import run_one
    from cdviz.plan import solve

    started = time.perf_counter()
    token = CancelToken()
    timer = threading.Timer(job.time_limit, token.cancel)
    timer.daemon = True
    row: dict[str, Any] = {"worker": f"{socket.gethostname()}:{os.getpid()}"}

    def limited_solve(world: Any, settings: Any, **options: Any) -> Any:
        return solve(world, settings, cancel=token, **options)

    timer.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if job.world_text:
                (Path(tmp) / f"{job.experiment.world}.json").write_text(job.world_text, "utf-8")
            record, _, plan = run_one(
                job.experiment, worlds_dir=Path(tmp), solve=limited_solve, repeats=job.repeats
            )
    except CancelledError:
        row.update(status="failed", reason=f"timeout: over the {job.time_limit:g} s limit")
    except Exception as error:  # a crash is a failed row, not a lost run
        row.update(status="failed", reason=f"{type(error).__name__}: {error}")
    else:
        row.update(
            status="done",
            reason="",
            record=json.dumps(record, default=str),
            plan=None if plan is None else json.dumps(plan.to_dict()),
        )
    finally:
        timer.cancel()
    row["time_s"] = time.perf_counter() - started
    return row


class ExperimentStore:
    """``DIR/experiments.sqlite``: one row per experiment key, committed as it finishes."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(path, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS rows (key TEXT PRIMARY KEY, experiment TEXT, status TEXT, "
            "reason TEXT, attempts INTEGER, record TEXT, plan TEXT, worker TEXT, time_s REAL, "
            "finished_at TEXT)"
        )
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS failures (key TEXT, attempt INTEGER, reason TEXT, "
            "worker TEXT, at TEXT)"
        )

    def finished(self, include_failed: bool = True) -> set[str]:
        query = "SELECT key FROM rows" + ("" if include_failed else " WHERE status='done'")
        return {k for (k,) in self.db.execute(query)}

    def write(self, job: ExperimentJob, row: Mapping[str, Any], attempts: int, _: str) -> None:
        self.db.execute(
            "INSERT OR REPLACE INTO rows VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                job.key,
                job.experiment.key,
                row.get("status"),
                row.get("reason", ""),
                attempts,
                row.get("record"),
                row.get("plan"),
                row.get("worker"),
                row.get("time_s"),
                datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
            ),
        )

    def log_failure(self, key: str, attempt: int, reason: str, worker: str | None) -> None:
        now = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
        self.db.execute(
            "INSERT INTO failures VALUES (?, ?, ?, ?, ?)", (key, attempt, reason, worker, now)
        )

    def get(self, key: str) -> tuple[str, str, str | None, str | None] | None:
        """(status, reason, record JSON, plan JSON) of a key, or None."""
        found = self.db.execute(
            "SELECT status, reason, record, plan FROM rows WHERE key=?", (key,)
        ).fetchone()
        return None if found is None else (found[0], found[1], found[2], found[3])

    def close(self) -> None:
        self.db.close()


def warm_up_examples(jobs: Sequence[ExperimentJob]) -> list[tuple[str, dict[str, float], str]]:
    """One (world text, settings, objective) per distinct row set-up, for the worker warm-up."""
    from cdviz.world import loads_world

    seen: set[tuple[str, str]] = set()
    examples = []
    for job in jobs:
        try:
            world = loads_world(job.world_text, job.experiment.world)
        except CdvizError:
            continue
        objective = str(job.experiment.settings.get("objective", world.planner.objective))
        settings = {
            k: float(v) for k, v in job.experiment.settings.items() if k in ("horizon", "dt")
        }
        signature = (job.world_text, json.dumps([objective, settings], sort_keys=True))
        if signature not in seen:
            seen.add(signature)
            examples.append((job.world_text, settings, objective))
    return examples


def _failed_record(experiment: Experiment, reason: str) -> dict[str, Any]:
    """The record of a row that gave no result, in :func:`run_one`'s shape."""
    return {
        "key": experiment.key,
        "group": experiment.group,
        "world": experiment.world,
        "label": experiment.label,
        "weights": experiment.weights,
        "paper": dict(experiment.paper),
        "status": "solve failed",
        "error": reason,
    }


def run_on_cluster(
    out_dir: Path,
    experiments: Sequence[Experiment],
    repeats: int,
    study: Study,
    *,
    worlds_dir: Path | None = None,
    time_limit: float = TIME_LIMIT_S,
    show_progress: bool = True,
) -> list[tuple[dict[str, Any], Any]] | None:
    """Solve every row on Dask (skipping stored ones); (record, plan) per row in order.

    Returns:
        None when interrupted (the finished rows are stored for the next run).
    """
    from cdviz.batch.engine import Engine
    from cdviz.result import Plan

    jobs = make_jobs(experiments, repeats, worlds_dir, time_limit)
    store = ExperimentStore(out_dir / "experiments.sqlite")
    warm = warm_up_examples(jobs)
    outcome = Engine(
        study, jobs, runner=run_job, store=store, warm=warm, show_progress=show_progress
    ).run()
    if outcome.interrupted:
        return None
    store = ExperimentStore(out_dir / "experiments.sqlite")
    pairs: list[tuple[dict[str, Any], Any]] = []
    try:
        for job in jobs:
            found = store.get(job.key)
            if found is None or found[0] != "done" or found[2] is None:
                reason = "not run" if found is None else found[1]
                pairs.append((_failed_record(job.experiment, reason), None))
                continue
            record = json.loads(found[2])
            plan = None if found[3] is None else Plan.from_dict(json.loads(found[3]))
            pairs.append((record, plan))
    finally:
        store.close()
    return pairs


def run_experiments_on_cluster(
    out_dir: str | Path,
    study: Study,
    *,
    quick: bool = False,
    worlds_dir: str | Path | None = None,
    experiments: Sequence[Experiment] | None = None,
    repeats: int | None = None,
    figures: bool = True,
    time_limit: float = TIME_LIMIT_S,
    show_progress: bool = True,
) -> dict[str, Any] | None:
    """:func:`cdviz.experiments.run_experiments` with the rows solved on Dask, resumably.

    Args:
        out_dir: directory to write into; ``experiments.sqlite`` there keeps finished rows.
        study: the cluster (``workers`` or ``scheduler``) and ``retries``.
        quick, worlds_dir, experiments, repeats, figures: as for ``run_experiments``.
        time_limit: per row [s].
        show_progress: draw the progress bar.

    Returns:
        The results (what ``results.json`` holds), or None when interrupted.
    """
    from cdviz.experiments.runner import choose_rows, write_outputs, write_row

    out = Path(out_dir)
    chosen, repeats = choose_rows(quick, experiments, repeats)
    worlds = None if worlds_dir is None else Path(worlds_dir)
    started = time.perf_counter()
    pairs = run_on_cluster(
        out,
        chosen,
        repeats,
        study,
        worlds_dir=worlds,
        time_limit=time_limit,
        show_progress=show_progress,
    )
    if pairs is None:
        return None
    records = []
    for experiment, (record, plan) in zip(chosen, pairs, strict=True):
        write_row(out, experiment, record, plan, worlds_dir=worlds, figures=figures)
        records.append(record)
    return write_outputs(
        out, records, quick=quick, repeats=repeats, elapsed_s=time.perf_counter() - started
    )


__all__ = [
    "ExperimentJob",
    "ExperimentStore",
    "job_key",
    "make_jobs",
    "run_experiments_on_cluster",
    "run_job",
    "run_on_cluster",
]
