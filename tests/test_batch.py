"""`cdviz batch` on a real 2-worker Dask LocalCluster, real solves on small generated worlds.

Each cluster test runs one small study (horizon 11, a few sparse circles) and
checks a fault-handling property of the engine and the SQLite store.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from cdviz.batch.engine import Engine, run_study
from cdviz.batch.report import report, with_gaps
from cdviz.batch.spec import Study, StudyError, expand, load_study
from cdviz.batch.store import Store
from cdviz.cli import main
from cdviz.generate import generate
from cdviz.result import Plan
from cdviz.verify import verify_plan
from cdviz.world import load_world


def small_worlds(directory: Path, count: int = 2, seed: int = 0) -> list[Path]:
    return generate("circles-sparse", count, seed, directory, obstacles=4)


def study(tmp_path: Path, worlds: list[str], **fields: Any) -> Study:
    base = Study(
        worlds=tuple(worlds),
        objectives=("mcd", "mcr"),
        settings={"horizon": (11.0,)},
        time_limit=60.0,
        retries=1,
        out=str(tmp_path / "results.sqlite"),
        workers=2,
        name="test",
    )
    return dataclasses.replace(base, **fields)


def rows(path: str) -> list[dict[str, Any]]:
    with Store(path) as store:
        return store.rows()


# --------------------------------------------------------------------------- one study, many checks


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Study, list[Path]]:
    tmp = tmp_path_factory.mktemp("study")
    worlds = small_worlds(tmp / "worlds")
    (tmp / "worlds" / "broken.json").write_text(
        json.dumps({"format": "cdviz.world", "version": 1, "bounds": [0, 0, 1, 1]})
    )
    s = study(tmp, [str(tmp / "worlds")])
    outcome = run_study(s, expand(s), show_progress=False, echo=lambda _: None)
    assert outcome.workers == 2 and not outcome.interrupted
    return s, worlds


def test_small_study_completes_with_verified_plans(
    finished_study: tuple[Study, list[Path]],
) -> None:
    """Every task of the generated worlds has a done row whose stored plan re-verifies
    against its world with exact geometry, and the row's numbers match the plan."""
    s, worlds = finished_study
    by_world = {load_world(p).name: load_world(p) for p in worlds}
    good = [r for r in rows(s.out) if r["world"] in by_world]
    assert len(good) == 2 * len(worlds)
    for r in good:
        assert r["status"] == "done" and r["attempts"] == 1
        plan = Plan.from_dict(json.loads(r["plan"]))
        assert bool(r["verified"]) == plan.verified
        if plan.verified:
            assert verify_plan(by_world[r["world"]], plan) == ()
        assert r["displaced_count"] == len(plan.displaced)
        assert r["horizon"] == 11 and plan.settings["horizon"] == 11
    assert any(r["verified"] for r in good)


def test_malformed_world_becomes_a_failed_row(finished_study: tuple[Study, list[Path]]) -> None:
    """A broken world in the study gives one failed row per cell naming the file and field,
    without a retry, while the other worlds still finish."""
    s, _ = finished_study
    broken = [r for r in rows(s.out) if r["source"].endswith("broken.json")]
    assert len(broken) == 2
    for r in broken:
        assert r["status"] == "failed" and r["attempts"] == 1
        assert r["reason"].startswith("world error:")
        assert "broken.json" in r["reason"] and "robot" in r["reason"]


def test_second_run_does_no_work(finished_study: tuple[Study, list[Path]]) -> None:
    """Running the same study again finds every key in the store, starts no cluster and
    leaves the rows untouched."""
    s, _ = finished_study
    before = rows(s.out)
    engine = Engine(s, expand(s), show_progress=False, echo=lambda _: None)
    assert engine.todo == []
    outcome = engine.run()
    assert (outcome.done, outcome.failed, outcome.skipped, outcome.workers) == (0, 0, 6, 0)
    assert rows(s.out) == before


def test_report_summarises_and_plots(
    finished_study: tuple[Study, list[Path]], tmp_path: Path
) -> None:
    """The report names every group with its task count and writes the time plot."""
    s, _ = finished_study
    text = report(s.out, plots=tmp_path)
    assert "circles-sparse" in text and "broken" in text
    assert (tmp_path / "time_vs_obstacles.png").stat().st_size > 1000


# --------------------------------------------------------------------------- faults


def test_killed_worker_loses_no_finished_row(tmp_path: Path) -> None:
    """Killing a busy worker's process (SIGKILL by pid) mid-study keeps every row finished
    before the kill, and the task it was running is retried (logged as a failed attempt)."""
    worlds = small_worlds(tmp_path / "worlds", count=4, seed=3)
    s = study(tmp_path, [str(p) for p in worlds])
    seen: dict[str, Any] = {}

    def kill_busy_worker(row: dict[str, Any], engine: Engine) -> None:
        if seen:
            return
        client = engine.client
        assert client is not None
        busy = [w for w, keys in client.processing().items() if keys]
        if not busy:
            return
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        seen["before"] = {r["key"]: r["finished_at"] for r in rows(s.out)}
        seen["pid"] = pid
        os.kill(pid, signal.SIGKILL)

    outcome = run_study(
        s, expand(s), show_progress=False, echo=lambda _: None, on_row=kill_busy_worker
    )
    assert "pid" in seen, "no worker was busy when a row arrived"
    after = {r["key"]: r for r in rows(s.out)}
    assert len(after) == len(expand(s)) == outcome.done + outcome.failed
    for key, finished_at in seen["before"].items():
        assert after[key]["finished_at"] == finished_at
    with Store(s.out) as store:
        deaths = [f for f in store.failures() if "worker died" in f["reason"]]
    assert deaths, "the killed worker's task left no failed attempt"
    for death in deaths:
        assert after[death["key"]]["attempts"] >= 2 or after[death["key"]]["status"] == "failed"


def test_task_over_its_time_limit_becomes_a_failed_row(tmp_path: Path) -> None:
    """A solve longer than the per-task limit is cancelled on the worker and recorded as a
    failed row with a timeout reason, after the bounded retries."""
    worlds = small_worlds(tmp_path / "worlds", count=1, seed=5)
    s = study(tmp_path, [str(worlds[0])], objectives=("mcd",), time_limit=0.05, retries=1)
    outcome = run_study(s, expand(s), show_progress=False, echo=lambda _: None)
    assert (outcome.done, outcome.failed, outcome.retried) == (0, 1, 1)
    (row,) = rows(s.out)
    assert row["status"] == "failed" and row["attempts"] == 2
    assert row["reason"].startswith("timeout") and "0.05 s" in row["reason"]
    with Store(s.out) as store:
        assert [f["attempt"] for f in store.failures()] == [1, 2]


def test_workers_run_the_planner_searches_inline(tmp_path: Path) -> None:
    """A study's workers have a core each, so the default planner (strategy best) runs its
    grid searches in the worker process: after a best task no worker has a search process
    (`cdviz.planner.worker`) as a child, and the task's plan is verified."""
    worlds = small_worlds(tmp_path / "worlds", count=1, seed=2)
    s = study(tmp_path, [str(worlds[0])], objectives=("mcr",), strategies=("best",))
    children: dict[str, list[str]] = {}

    def search_processes() -> list[str]:
        import psutil

        found = []
        for child in psutil.Process().children(recursive=True):
            command = " ".join(child.cmdline())
            if "cdviz.planner.worker" in command:
                found.append(command)
        return found

    def look(row: dict[str, Any], engine: Engine) -> None:
        assert engine.client is not None
        children.update(engine.client.run(search_processes))

    outcome = run_study(s, expand(s), show_progress=False, echo=lambda _: None, on_row=look)
    assert outcome.done == 1 and len(children) == 2
    assert all(found == [] for found in children.values()), children
    (row,) = rows(s.out)
    assert row["verified"] == 1


# --------------------------------------------------------------------------- study spec (no cluster)


def test_study_file_expands_to_the_cross_product(tmp_path: Path) -> None:
    """A TOML study with lists and a range expands to worlds x objectives x strategies x
    settings x repeats, references once per world and objective, with stable keys."""
    worlds = small_worlds(tmp_path / "gen", count=2)
    (tmp_path / "s.toml").write_text(
        'worlds = ["gen/*.json", "tutorial"]\nobjectives = ["mcd", "mcr"]\n'
        'strategies = ["two-stage", "reference"]\nrepeats = 2\n'
        "[settings]\nhorizon = [11, 21]\nM_i = { start = 0.3, stop = 0.9, step = 0.3 }\n"
    )
    s = load_study(tmp_path / "s.toml")
    tasks = expand(s)
    solves = 3 * 2 * (2 * 3) * 2
    references = 3 * 2 * 2
    assert len(tasks) == solves + references == len({t.key for t in tasks})
    assert sorted({t.settings.get("M_i") for t in tasks if t.settings}) == [0.3, 0.6, 0.9]
    assert [t.key for t in expand(s)] == [t.key for t in tasks]
    assert {t.family for t in tasks} == {"circles-sparse", "tutorial"}
    assert worlds[0].name in {Path(t.source).name for t in tasks}


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('objectives = ["fastest"]', "objectives"),
        ('worlds = ["no/such/*.json"]', "worlds"),
        ("[settings]\nhorizon = [1.5]", "settings.horizon"),
        ("[settings]\nspeed = [1]", "settings.speed"),
        ("repeat = 3", "repeat"),
    ],
)
def test_bad_study_names_file_field_and_value(tmp_path: Path, text: str, field: str) -> None:
    """A malformed study file raises StudyError naming the file, the field and the value."""
    path = tmp_path / "bad.toml"
    path.write_text(("" if "worlds" in text else "worlds = ['tutorial']\n") + text)
    with pytest.raises(StudyError) as raised:
        expand(load_study(path))
    assert str(path) in str(raised.value) and field in str(raised.value)


def test_gap_pairs_each_row_with_its_reference() -> None:
    """The gap is (ours - ref) / ref on summed weight for mcr and displacement for mcd,
    only for verified pairs of the same world bytes; 0/0 is 0 and x/0 is inf."""
    base = {
        "status": "done",
        "verified": 1,
        "world_hash": "w",
        "displaced_weight": 2.0,
        "total_displacement": 3.0,
    }
    table = with_gaps(
        [
            {**base, "key": "a", "strategy": "two-stage", "objective": "mcr"},
            {
                **base,
                "key": "b",
                "strategy": "reference",
                "objective": "mcr",
                "displaced_weight": 1.0,
            },
            {**base, "key": "c", "strategy": "two-stage", "objective": "mcd"},
            {
                **base,
                "key": "d",
                "strategy": "reference",
                "objective": "mcd",
                "total_displacement": 0.0,
            },
            {**base, "key": "e", "strategy": "two-stage", "objective": "mcr", "world_hash": "x"},
            {**base, "key": "f", "strategy": "two-stage", "objective": "mcr", "verified": 0},
        ]
    )
    gaps = {r["key"]: r["gap"] for r in table}
    assert gaps == {"a": 1.0, "b": None, "c": float("inf"), "d": None, "e": None, "f": None}


def test_store_survives_reopening(tmp_path: Path) -> None:
    """Rows committed by one connection are read by the next (no explicit close needed)."""
    s = study(tmp_path, ["tutorial"], objectives=("mcd",))
    (task,) = expand(s)
    store = Store(s.out)
    store.write(task, {"status": "done", "verified": True, "time_s": 1.0}, 1, "t")
    again = sqlite3.connect(s.out).execute("SELECT key, status FROM results").fetchall()
    assert again == [(task.key, "done")]
    store.close()


def test_cli_report_and_bad_flags(
    finished_study: tuple[Study, list[Path]], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """`cdviz batch report RESULTS` prints the group table; a bad objective exits 2 naming it."""
    s, _ = finished_study
    assert main(["batch", "report", s.out, "--plots", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "verified" in out and "circles-sparse" in out
    assert main(["batch", "tutorial", "--objectives", "fastest", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "objectives" in err and "fastest" in err and "mcd" in err


# --------------------------------------------------------------------------- experiments


def _without_timings(value: Any) -> Any:
    """A record with every time and time ratio left out (they differ run to run) and numbers
    to 9 significant digits (worker processes run BLAS single-threaded: the last bits of a
    sum may differ from the serial run's)."""
    if isinstance(value, float):
        return float(f"{value:.9g}")
    if isinstance(value, dict):
        return {
            k: _without_timings(v)
            for k, v in value.items()
            if not (k.endswith("_s") or k.endswith("_runs") or k in ("ratio", "wall_s"))
        }
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def test_experiments_on_the_cluster_match_the_serial_run(tmp_path: Path) -> None:
    """The quick experiments solved on a 2-worker cluster give the serial run's records
    (all but timings) and a report naming every row; a second run solves nothing."""
    from cdviz.batch.experiments import run_experiments_on_cluster
    from cdviz.experiments import run_experiments

    serial = run_experiments(tmp_path / "serial", quick=True, figures=False)
    cluster = Study(workers=2, retries=0)
    parallel = run_experiments_on_cluster(
        tmp_path / "parallel", cluster, quick=True, figures=False, show_progress=False
    )
    assert parallel is not None
    assert _without_timings(parallel["experiments"]) == _without_timings(serial["experiments"])
    report_text = (tmp_path / "parallel" / "report.md").read_text()
    for record in parallel["experiments"]:
        assert record["label"] in report_text
        assert (tmp_path / "parallel" / record["plan"]).is_file()
    db = tmp_path / "parallel" / "experiments.sqlite"
    before = sqlite3.connect(db).execute("SELECT key, finished_at FROM rows").fetchall()
    assert len(before) == len(parallel["experiments"])
    again = run_experiments_on_cluster(
        tmp_path / "parallel", cluster, quick=True, figures=False, show_progress=False
    )
    assert again is not None
    assert sqlite3.connect(db).execute("SELECT key, finished_at FROM rows").fetchall() == before
    assert _without_timings(again["experiments"]) == _without_timings(parallel["experiments"])


def start_batch(worlds: Path, out: Path, *options: str) -> subprocess.Popen[str]:
    """`cdviz batch worlds --out out --no-progress *options` in a child process, its
    output piped, with SIGINT at its default disposition as at a terminal.

    A shell without job control starts background jobs with SIGINT ignored, and a child
    inherits that (Python then installs no KeyboardInterrupt handler): run from such a
    job, the study ignored the signal and ended with 0. A handled signal (not an ignored
    one) is reset to the default in a child, so the handler is set just around the start.
    """
    command = [sys.executable, "-m", "cdviz", "batch", str(worlds), *options]
    command += ["--out", str(out), "--no-progress"]
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
    finally:
        signal.signal(signal.SIGINT, before)


def test_ctrl_c_while_the_cluster_starts_exits_130_with_no_traceback(tmp_path: Path) -> None:
    """SIGINT while the local cluster is still starting (its worker processes are being
    spawned): `cdviz batch` exits 130 with no traceback, and leaves no process behind.
    Interrupted inside ``LocalCluster(...)``, the half-started cluster was closed by
    distributed's exit hook, which failed with ``AssertionError: Status.init`` and a
    traceback after the clean summary (failed so 4 of 4 times before the fix)."""
    import time

    import psutil

    small_worlds(tmp_path / "worlds", count=2, seed=9)
    process = start_batch(
        tmp_path / "worlds", tmp_path / "r.sqlite", "--objectives", "mcd", "--workers", "2"
    )
    spawned: list[psutil.Process] = []
    try:
        parent = psutil.Process(process.pid)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not spawned and process.poll() is None:
            # The cluster's worker processes are multiprocessing children.
            spawned = [
                child
                for child in parent.children(recursive=True)
                if "multiprocessing" in " ".join(child.cmdline())
            ]
            time.sleep(0.02)
        assert spawned, "no worker process was started before the deadline"
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, output
    assert "tasks to run" not in output, output  # the signal came before the cluster was up
    assert "Traceback" not in output and "Exception ignored" not in output, output
    time.sleep(1.0)
    assert not [p for p in spawned if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


def test_ctrl_c_stops_cleanly_and_keeps_finished_rows(tmp_path: Path) -> None:
    """SIGINT to a running `cdviz batch` exits 130 soon, says so, and every row stored
    before the signal is still in the file; the rest run on the next invocation."""
    import time

    worlds = small_worlds(tmp_path / "worlds", count=6, seed=9)
    out = tmp_path / "r.sqlite"
    process = start_batch(
        tmp_path / "worlds",
        out,
        "--objectives",
        "mcd,mcr",
        "--horizon",
        "11,15",
        "--workers",
        "2",
    )
    try:
        deadline = time.monotonic() + 240
        stored: list[tuple[str, str]] = []
        while time.monotonic() < deadline and not stored and process.poll() is None:
            time.sleep(0.3)
            if out.exists():
                try:
                    stored = (
                        sqlite3.connect(out)
                        .execute("SELECT key, finished_at FROM results")
                        .fetchall()
                    )
                except sqlite3.OperationalError:  # the table is being created
                    stored = []
        assert stored, "no row was stored before the deadline"
        assert process.poll() is None, "the study ended before the signal could be sent"
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, output
    assert "interrupted" in output
    after = dict(sqlite3.connect(out).execute("SELECT key, finished_at FROM results").fetchall())
    assert all(after.get(key) == at for key, at in stored)
    assert len(after) < 2 * 2 * len(worlds)
