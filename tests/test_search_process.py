"""The planner's search process can start before the planner is imported."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = r"""
import sys
import cdviz.search_process as sp

# Starting the process loads nothing of the planner (nor SciPy, which the grid needs):
# that is what lets a command start it first and import the planner meanwhile.
assert sp.start()
heavy = [m for m in ("cdviz.planner", "cdviz.grid", "scipy", "casadi") if m in sys.modules]
assert not heavy, heavy
early = sp._Shared.process
assert early is not None and early.alive and early.proc.poll() is None

import cdviz
from cdviz.planner import solve

plan = solve(cdviz.load_world("tutorial"), time_budget=1.0)
# The solve's grid searches ran in that same process: its routes arrived, driven.
assert sp._Shared.process is early and early.proc.poll() is None
names = [c["name"] for c in plan.metrics.extras["candidates"]]
assert any(name.endswith("/drive") for name in names), names
print("ok")
"""

LAZY = r"""
import cdviz
import cdviz.search_process as sp

assert sp._Shared.process is None
cdviz.solve  # asking for the planner's solve starts the search process first
assert sp._Shared.process is not None and sp._Shared.process.alive
print("ok")
"""


def _run(script: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_the_search_process_starts_before_the_planner_and_serves_its_searches() -> None:
    """``start()`` spawns the worker without importing the planner, grid code, SciPy or
    CasADi; the planner's later solve sends its searches to that same process."""
    assert _run(SCRIPT).strip().endswith("ok")


def test_asking_for_cdviz_solve_starts_the_search_process() -> None:
    """``cdviz.solve`` (loaded on first use) starts the search process before it imports
    the planner, so a script's first solve does not wait a second for it."""
    assert _run(LAZY).strip().endswith("ok")


def test_the_workers_job_marks_are_kept_only_for_jobs_not_yet_done():
    """The worker keeps cancel and settle marks per job id; jobs run in id order, so once
    job k is done its marks and earlier ones go, and a late mark for a done job (a round
    cancels all its jobs at its end) is not kept: an editor's many solves leave nothing."""
    from cdviz.planner.pool import _Marks

    marks = _Marks()
    for job in range(5):
        marks.add(job)
    assert 3 in marks and 4 in marks
    marks.finish(3)
    assert all(job not in marks for job in range(4)) and 4 in marks
    marks.add(2)  # late, for a job already done
    assert 2 not in marks and marks.ids == {4}
    marks.finish(4)
    marks.add(5)  # a job still to come is marked
    assert marks.ids == {5}
