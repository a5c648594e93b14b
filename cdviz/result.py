"""A plan as data: the typed :class:`Plan` every reader uses, and Plan JSON v1.

A plan nests what each stage produced: an :class:`OverlapSummary` of stage 1,
the :class:`cdviz.displace.DisplacementResult` of stage 2, and typed
:class:`PlanMetrics`. On disk it is Plan JSON v1, unchanged since issue 4: the
metrics are one flat object, stage 1 sits under ``"overlap"``, stage 2's
moves under ``"displaced"`` and ``"unresolved"`` (a removed obstacle's entry says
``"removed": true``). Older plan files still load: every field they lack takes its
default. :func:`mcd_cost` and :func:`removed_weight` are the objectives' one
definition of what removals cost.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cdviz.displace import Displacement, DisplacementResult
from cdviz.dynamics import robot_model
from cdviz.errors import CdvizError
from cdviz.tolerances import GOAL_TOLERANCE, TOUCH_DEPTH
from cdviz.world import Model, Objective, Pose, World

FORMAT = "cdviz.plan"
VERSION = 1
SUBSTEPS = 4
"""Dense poses per MPC step used by stage 2 and by the check (plans record theirs)."""


@dataclass(frozen=True)
class OverlapSummary:
    """What stage 1 reports about its trajectory (JSON: the plan's ``"overlap"`` object)."""

    status: str = "reached_goal"
    """``reached_goal``, ``stalled``, ``step_limit``, ``solver_failure`` (or a reference's)."""
    message: str = ""
    """One human line, e.g. why it stalled."""
    obstacle_ids: tuple[str, ...] = ()
    """Movable obstacles, the column order of ``depths``."""
    depths: tuple[tuple[float, ...], ...] = ()
    """Summed circle depth per state and movable obstacle (T + 1, n) [m]."""
    touched: tuple[str, ...] = ()
    """Obstacles the trajectory's circle covers touched."""

    @property
    def reached_goal(self) -> bool:
        return self.status == "reached_goal"

    def touched_per_state(self) -> tuple[tuple[str, ...], ...]:
        """Per state, the obstacles the circles overlapped (for animation)."""
        return tuple(
            tuple(oid for oid, d in zip(self.obstacle_ids, row, strict=True) if d > TOUCH_DEPTH)
            for row in self.depths
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "message": self.message,
            "obstacle_ids": list(self.obstacle_ids),
            "depths": [list(r) for r in self.depths],
            "touched": list(self.touched),
            "touched_per_state": [list(t) for t in self.touched_per_state()],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> OverlapSummary:
        return cls(
            status=str(data.get("status", "reached_goal")),
            message=str(data.get("message", "")),
            obstacle_ids=tuple(str(i) for i in data.get("obstacle_ids", [])),
            depths=tuple(tuple(float(v) for v in row) for row in data.get("depths", [])),
            touched=tuple(str(i) for i in data.get("touched", [])),
        )


@dataclass(frozen=True)
class PlanMetrics:
    """The outcomes every reader of a plan needs, typed; the rest sit in ``extras``."""

    reached_goal: bool = False
    """The final position is within the plan's goal tolerance."""
    goal_error: float = 0.0
    """Distance from the final position to the goal [m]."""
    goal_heading_error: float = 0.0
    """|wrapped heading difference| at the end [rad] (reported, not required)."""
    displaced_count: int = 0
    """Obstacles that moved or were removed."""
    displaced_weight: float = 0.0
    """Summed weight of the obstacles that moved or were removed (the weighted MCR count)."""
    total_displacement: float = 0.0
    """Summed translation of the obstacles that moved [m] (a removal adds nothing)."""
    total_rotation: float = 0.0
    """Summed |rotation| of the obstacles that moved [rad]."""
    path_length: float = 0.0
    """Length of the robot's dense path [m]."""
    overlapped_count: int = 0
    """Obstacles the swept path overlapped at their original poses (fixed ones included)."""
    unresolved_count: int = 0
    """Overlapped obstacles stage 2 could not clear."""
    removed_count: int = 0
    """Obstacles lifted away (``motion="remove"``), counted in ``displaced_count`` too."""
    removed_weight: float = 0.0
    """Summed weight of the removed obstacles (:func:`removed_weight`); the MCD cost of
    the plan is ``total_displacement + removed_weight`` (:func:`mcd_cost`)."""
    overlap_stage_s: float = 0.0
    """Wall time of stage 1, seed search included [s]."""
    displacement_stage_s: float = 0.0
    """Wall time of stage 2 [s]."""
    verify_s: float = 0.0
    """Wall time of the exact check [s]."""
    extras: Mapping[str, Any] = field(default_factory=dict)
    """Stage details by their Plan JSON v1 names (``overlap_build_s``, ``seed_*``, a
    reference's ``cost`` ...): numbers, strings, lists; for reports, not for logic."""

    def to_dict(self) -> dict[str, Any]:
        """The flat Plan JSON v1 ``"metrics"`` object."""
        out = {f.name: getattr(self, f.name) for f in _FIELDS}
        out.update(self.extras)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlanMetrics:
        known = {f.name: data[f.name] for f in _FIELDS if f.name in data}
        for f in _FIELDS:  # coerce to the declared type: JSON has no int/float distinction
            if f.name in known:
                known[f.name] = _COERCE[f.type](known[f.name])
        extras = {k: v for k, v in data.items() if k not in _FIELD_NAMES}
        return cls(**known, extras=extras)

    def with_extras(self, **extras: Any) -> PlanMetrics:
        """A copy with more extras (later keys win)."""
        return dataclasses.replace(self, extras={**self.extras, **extras})


_FIELDS = tuple(f for f in dataclasses.fields(PlanMetrics) if f.name != "extras")
_FIELD_NAMES = frozenset(f.name for f in _FIELDS)
_COERCE: dict[Any, Any] = {"bool": bool, "int": int, "float": float}


@dataclass(frozen=True)
class Plan:
    """A plan: the robot's trajectory, the obstacles it displaces, and how it was checked.

    Arrays are tuples so the plan is immutable data; ``states_array`` and
    ``controls_array`` give numpy views.
    """

    world: str
    """Name of the world it was solved for."""
    objective: Objective | str
    """``mcd``, ``mcr``, ``shortest``, or a reference's name (``mcr-exact``, ...)."""
    settings: Mapping[str, float]
    """Planner settings used: horizon, dt, M_x, M_i, M_u, M_g."""
    dt: float
    """Step between states [s]."""
    states: tuple[tuple[float, float, float], ...]
    """Robot poses x_0 .. x_T (T + 1, 3)."""
    controls: tuple[tuple[float, ...], ...]
    """Controls u_0 .. u_{T-1} (T, nu)."""
    displacement: DisplacementResult = field(
        default_factory=lambda: DisplacementResult((), (), 0.0, ())
    )
    """What stage 2 did: the moves and what it could not clear."""
    overlap: OverlapSummary = field(default_factory=OverlapSummary)
    """What stage 1 reported."""
    metrics: PlanMetrics = field(default_factory=PlanMetrics)
    """Typed outcomes and timings."""
    verified: bool = False
    """True when :func:`cdviz.verify.verify_plan` found no problem and both stages succeeded."""
    problems: tuple[str, ...] = ()
    """What failed, one line each, naming the obstacle and step."""
    model: Model = "omni"
    """Robot model the controls are for."""
    limits: Mapping[str, float] = field(default_factory=dict)
    """Robot limit overrides the controls were planned with."""
    substeps: int = SUBSTEPS
    """Dense poses per step for the swept checks."""
    goal_tolerance: float = GOAL_TOLERANCE
    """Position tolerance of the goal check [m]."""
    format: str = FORMAT
    version: int = VERSION

    # ----------------------------------------------------------------- views

    @property
    def displaced(self) -> tuple[Displacement, ...]:
        """Obstacles that moved (JSON ``"displaced"``)."""
        return self.displacement.displacements

    @property
    def removed(self) -> tuple[str, ...]:
        """Ids of the obstacles lifted away (their ``displaced`` entries say ``removed``)."""
        return self.displacement.removed

    @property
    def unresolved(self) -> tuple[tuple[str, str], ...]:
        """(obstacle id, reason) stage 2 could not clear (JSON ``"unresolved"``)."""
        return self.displacement.unresolved

    @property
    def states_array(self) -> np.ndarray:
        return np.asarray(self.states, dtype=float).reshape(-1, 3)  # (T + 1, 3)

    @property
    def controls_array(self) -> np.ndarray:
        nu = 2 if self.model == "unicycle" else 3
        return np.asarray(self.controls, dtype=float).reshape(-1, nu)  # (T, nu)

    def touched_per_state(self) -> tuple[tuple[str, ...], ...]:
        """Per state, the obstacles stage 1's circles overlapped (for animation)."""
        return self.overlap.touched_per_state()

    def dense_poses(self) -> np.ndarray:
        """The poses the robot passes through, ``substeps`` per step (N, 3)."""
        model = robot_model(self.model, self.dt, self.limits)
        return model.densify(self.states_array, self.controls_array, self.substeps)

    def chord_slack(self) -> np.ndarray:
        """Per dense interval, how far the real path may stray from its chord [m] (N - 1,)."""
        model = robot_model(self.model, self.dt, self.limits)
        return model.chord_deviation(self.controls_array, self.substeps)

    def displaced_world(self, world: World) -> World:
        """The world with each displaced obstacle at its new pose.

        Removed obstacles stay at their pose (their move is to where they were), so
        a drawing can show them faded there; :attr:`removed` names them. The world
        the robot really drives through, without them, is :meth:`cleared_world`.

        Raises:
            CdvizError: when the plan names an obstacle the world does not have.
        """
        ids = {o.id for o in world.obstacles}
        for d in self.displaced:
            if d.id not in ids:
                raise CdvizError(
                    f"plan for world {self.world!r} displaces obstacle {d.id!r}, "
                    f"which world {world.name!r} does not have"
                )
            world = world.replace_obstacle(
                dataclasses.replace(world.obstacle(d.id), pose=d.to_pose)
            )
        return world

    def cleared_world(self, world: World) -> World:
        """The world after the plan: moved obstacles at their new poses, removed ones gone.

        Raises:
            CdvizError: when the plan names an obstacle the world does not have.
        """
        gone = set(self.removed)
        moved = self.displaced_world(world)
        return dataclasses.replace(
            moved, obstacles=tuple(o for o in moved.obstacles if o.id not in gone)
        )

    # ----------------------------------------------------------------- JSON

    def to_dict(self) -> dict[str, Any]:
        """Plan JSON v1 data."""
        return {
            "format": self.format,
            "version": self.version,
            "world": self.world,
            "objective": self.objective,
            "settings": dict(self.settings),
            "dt": self.dt,
            "states": [list(s) for s in self.states],
            "controls": [list(u) for u in self.controls],
            "displaced": [d.to_dict() for d in self.displaced],
            "metrics": self.metrics.to_dict(),
            "verified": self.verified,
            "problems": list(self.problems),
            "model": self.model,
            "limits": dict(self.limits),
            "substeps": self.substeps,
            "goal_tolerance": self.goal_tolerance,
            "overlap": self.overlap.to_dict(),
            "unresolved": [{"id": oid, "reason": why} for oid, why in self.unresolved],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<plan>") -> Plan:
        """Read Plan JSON v1 data (the inverse of :meth:`to_dict`).

        Raises:
            CdvizError: naming the source and field when the data is not a v1 plan.
        """

        def fail(where: str, what: str) -> CdvizError:
            return CdvizError(f"{source}: {where}: {what}")

        if not isinstance(data, Mapping):
            raise fail("<top level>", "expected a JSON object")
        if data.get("format") != FORMAT:
            raise fail("format", f"found {data.get('format')!r}; expected {FORMAT!r}")
        if data.get("version") != VERSION:
            raise fail("version", f"found {data.get('version')!r}; this cdviz reads {VERSION}")
        model = data.get("model", "omni")
        if model not in ("omni", "dct", "unicycle"):
            raise fail("model", f"found {model!r}; allowed values are omni, dct, unicycle")
        try:
            metrics = PlanMetrics.from_dict(data.get("metrics", {}))
            displacement = DisplacementResult(
                displacements=tuple(Displacement.from_dict(d) for d in data.get("displaced", [])),
                unresolved=tuple(
                    (str(u["id"]), str(u["reason"])) for u in data.get("unresolved", [])
                ),
                elapsed_s=metrics.displacement_stage_s,
                per_obstacle_ms=(),
            )
            return cls(
                world=str(data["world"]),
                objective=str(data["objective"]),
                settings=dict(data.get("settings", {})),
                dt=float(data["dt"]),
                states=tuple(_pose(s) for s in data["states"]),
                controls=tuple(tuple(float(v) for v in u) for u in data["controls"]),
                displacement=displacement,
                overlap=OverlapSummary.from_dict(data.get("overlap", {})),
                metrics=metrics,
                verified=bool(data.get("verified", False)),
                problems=tuple(str(p) for p in data.get("problems", [])),
                model=model,
                limits={str(k): float(v) for k, v in data.get("limits", {}).items()},
                substeps=int(data.get("substeps", SUBSTEPS)),
                goal_tolerance=float(data.get("goal_tolerance", GOAL_TOLERANCE)),
            )
        except KeyError as error:
            raise fail(str(error.args[0]), "this field is required") from error
        except (TypeError, ValueError, IndexError, AttributeError) as error:
            raise fail("<plan>", f"malformed value ({error})") from error


# --------------------------------------------------------------------------- objectives


def removed_weight(world: World, plan: Plan) -> float:
    """Summed weight of the obstacles the plan removes (an id the world lacks weighs 1)."""
    weights = {o.id: o.weight for o in world.obstacles}
    return float(sum(weights.get(oid, 1.0) for oid in plan.removed))


def mcd_cost(world: World, plan: Plan) -> float:
    """The MCD cost of a plan: total displacement [m] + summed weight of removed obstacles.

    The one definition the planner, the grid references and the comparisons share: a
    removal of an obstacle of weight w costs as much as pushing obstacles w metres.
    """
    pushed = float(sum(d.distance for d in plan.displaced if not d.removed))
    return pushed + removed_weight(world, plan)


def _pose(values: Sequence[float] | np.ndarray) -> Pose:
    if len(values) != 3:
        raise ValueError(f"expected [x, y, theta], got {list(values)!r}")
    return (float(values[0]), float(values[1]), float(values[2]))


def save_plan(plan: Plan, path: str | Path) -> None:
    """Write the plan as indented Plan JSON v1."""
    Path(path).write_text(json.dumps(plan.to_dict(), indent=2) + "\n", encoding="utf-8")


def load_plan(path: str | Path) -> Plan:
    """Read a Plan JSON v1 file.

    Raises:
        CdvizError: the file is missing, not JSON, or not a v1 plan.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise CdvizError(f"{path}: cannot read the plan ({error.strerror})") from error
    except UnicodeDecodeError as error:
        raise CdvizError(f"{path}: not UTF-8 text ({error.reason})") from error
    except json.JSONDecodeError as error:
        raise CdvizError(f"{path}: line {error.lineno}: not valid JSON ({error.msg})") from error
    return Plan.from_dict(data, str(path))


__all__ = [
    "FORMAT",
    "SUBSTEPS",
    "VERSION",
    "OverlapSummary",
    "Plan",
    "PlanMetrics",
    "load_plan",
    "mcd_cost",
    "removed_weight",
    "save_plan",
]
