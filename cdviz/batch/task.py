"""What a worker does with one task: parse the world, run the strategy under a time limit, make a row.

:func:`run_task` never raises for a bad world or a slow solve: it returns a
row with ``status = "failed"`` and the reason, so the engine records it like
any other result. Only what the task cannot know about itself (its process
dying, the scheduler losing it) is handled by :mod:`cdviz.batch.engine`.

The time limit is enforced from inside: a :class:`threading.Timer` fires the
solve's :class:`cdviz.cancel.CancelToken` after ``task.time_limit`` seconds;
every stage polls the token and the solve raises
:class:`cdviz.errors.CancelledError`. The engine's own deadline (a grace period
later) catches a worker that stopped polling.

:func:`plan_fields` is the one place that reads a plan's results (the typed
:class:`cdviz.result.PlanMetrics`).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import threading
import time
import traceback
from collections.abc import Iterable, Mapping
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any

from cdviz import __version__
from cdviz.batch.spec import Task, apply_settings, planner_settings
from cdviz.cancel import CancelToken
from cdviz.errors import CancelledError, WorldError
from cdviz.world import World, loads_world

if TYPE_CHECKING:
    from cdviz.result import Plan

REFERENCE_OF: dict[str, str] = {"mcr": "mcr-exact", "mcd": "mcd-reference"}
"""The grid reference that answers each objective."""
REFERENCE_BUDGET = 0.75
"""Share of the task's time limit the reference search may use."""
REASON_TIMEOUT = "timeout"
REASON_WORLD = "world error"


def run_task(task: Task) -> dict[str, Any]:
    """Run one task on this process and return its result row (never raises for task errors)."""
    started, cpu = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {
        "key": task.key,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "cdviz_version": __version__,
    }
    try:
        world = loads_world(task.world_text, task.source)
    except WorldError as error:
        return {
            **row,
            "status": "failed",
            "reason": f"{REASON_WORLD}: {error}",
            "retry": False,
            "time_s": time.perf_counter() - started,
            "finished_at": _now(),
        }
    row.update(world_fields(world))
    from cdviz.overlap import DEFAULT_CACHE

    builds = DEFAULT_CACHE.builds
    token = CancelToken()
    timer = threading.Timer(task.time_limit, token.cancel)
    timer.daemon = True
    timer.start()
    try:
        plan = run_strategy(world, task, token)
    except CancelledError:
        status, reason, retry = (
            "failed",
            f"{REASON_TIMEOUT}: over the {task.time_limit:g} s limit",
            True,
        )
        plan = None
    except Exception as error:  # a crash in a solver is a failed row, not a lost batch
        status, retry = "failed", True
        reason = f"{type(error).__name__}: {error} | {_where(error)}"
        plan = None
    else:
        status, reason, retry = "done", "", False
    finally:
        timer.cancel()
    row.update(
        cpu_s=time.process_time() - cpu,
        # Solvers this task had to build or load: 0 when the warm-up covered it.
        solver_builds=DEFAULT_CACHE.builds - builds,
        status=status,
        reason=reason,
        retry=retry,
        time_s=time.perf_counter() - started,
        finished_at=_now(),
    )
    if plan is not None:
        row.update(plan_fields(plan))
    return row


def run_strategy(world: World, task: Task, cancel: CancelToken) -> Plan:
    """The plan a strategy makes for the task's world and settings."""
    from cdviz.planner import STRATEGIES, solve

    if task.strategy == "reference":
        from cdviz.compare import reference_plan

        return reference_plan(
            world,
            REFERENCE_OF[task.objective],
            task.resolution,
            # The search stops itself before the task's limit and returns its best
            # answer (marked not optimal) instead of being cancelled.
            time_limit=REFERENCE_BUDGET * task.time_limit,
            cancel=cancel,
        )
    settings = planner_settings(world.planner, task)
    strategy = next(s for s in STRATEGIES if s == task.strategy)  # checked by the study
    return solve(world, settings, strategy=strategy, cancel=cancel)


def world_fields(world: World) -> dict[str, Any]:
    """What a row says about its world (for grouping and the time-vs-size plot)."""
    return {
        "world": world.name,
        "obstacles": len(world.obstacles),
        "movable": len(world.movable),
        "robot": world.robot.shape.type,
        "model": world.robot.model,
    }


def plan_fields(plan: Plan) -> dict[str, Any]:
    """A plan's results as row fields; the one function that reads a plan."""
    m = plan.metrics
    reference_s = m.extras.get("reference_s")
    return {
        "verified": bool(plan.verified),
        "reached_goal": bool(m.reached_goal),
        "goal_error": float(m.goal_error),
        "displaced_count": int(m.displaced_count),
        "displaced_weight": float(m.displaced_weight),
        "total_displacement": float(m.total_displacement),
        "total_rotation": float(m.total_rotation),
        "path_length": float(m.path_length),
        # A reference's search time, else stage 1's (the seed search included).
        "search_s": float(reference_s if reference_s is not None else m.overlap_stage_s),
        "displacement_s": float(m.displacement_stage_s),
        "verify_s": float(m.verify_s),
        "problems": json.dumps(list(plan.problems)),
        "displaced": json.dumps([d.id for d in plan.displaced]),
        "plan_digest": result_digest(
            plan.states, plan.controls, ((d.id, d.to_pose) for d in plan.displaced)
        ),
        "plan": json.dumps(plan.to_dict(), sort_keys=True),
    }


def result_digest(
    states: Iterable[Iterable[float]],
    controls: Iterable[Iterable[float]],
    moved: Iterable[tuple[str, Iterable[float]]],
) -> str:
    """A hash of what a plan decided (trajectory, controls, where obstacles went), not its timings."""
    data = {
        "states": [[round(v, 9) for v in s] for s in states],
        "controls": [[round(v, 9) for v in u] for u in controls],
        "moved": [[i, [round(v, 9) for v in p]] for i, p in moved],
    }
    return hashlib.sha256(json.dumps(data).encode()).hexdigest()[:16]


def warm_up(examples: Iterable[tuple[str, Mapping[str, float], str]]) -> dict[str, Any]:
    """Build or load the overlap solvers a study needs, once per worker process.

    Args:
        examples: (world text, settings, objective) per distinct solver structure.

    Returns:
        ``{"solvers": n, "seconds": s, "worker": host:pid}``.
    """
    from cdviz.overlap import DEFAULT_CACHE

    t0 = time.perf_counter()
    count = 0
    for text, settings, objective in examples:
        try:
            world = loads_world(text, "<warm-up>")
        except WorldError:
            continue  # its tasks will report the error
        DEFAULT_CACHE.prepare(world, apply_settings(world.planner, objective, settings))
        count += 1
    return {
        "solvers": count,
        "seconds": time.perf_counter() - t0,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }


def _where(error: BaseException) -> str:
    frames = traceback.extract_tb(error.__traceback__)
    return f"{frames[-1].filename}:{frames[-1].lineno}" if frames else "?"


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


__all__ = [
    "REFERENCE_OF",
    "plan_fields",
    "result_digest",
    "run_strategy",
    "run_task",
    "warm_up",
    "world_fields",
]
