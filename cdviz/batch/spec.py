"""A study: worlds x objectives x strategies x settings x repeats, from flags or a TOML file.

A :class:`Study` says what to run; :func:`expand` turns it into :class:`Task`
values, one per cell of the cross product. Each task carries its world's JSON
text (so remote workers need no shared file system) and a key: a hash of the
world's bytes, the strategy, the objective, the planner settings, the repeat
number and the cdviz version. The results store is keyed by it, so a re-run
skips what is done and a changed world, setting or release runs anew.

The TOML file (every field optional; flags override it)::

    name = "doorways-vs-circles"
    worlds = ["gen/*.json", "tutorial"]   # files, globs, directories (their *.json), shipped names
    objectives = ["mcd", "mcr"]
    strategies = ["two-stage", "reference"]
    repeats = 1
    time_limit = 60.0                     # per task [s]
    retries = 1                           # extra attempts after a failure
    out = "results.sqlite"
    workers = 2                           # local cluster size (default: the machine's cores)
    scheduler = "tcp://host:8786"         # an existing Dask cluster instead
    resolution = 0.1                      # grid of the references [m]

    [settings]                            # planner settings; lists and ranges sweep
    horizon = [11, 21]
    M_i = { start = 0.3, stop = 0.9, step = 0.3 }
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import itertools
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from cdviz import __version__
from cdviz.errors import CdvizError
from cdviz.world import OBJECTIVES, Objective, PlannerSettings, shipped_worlds, world_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

STRATEGIES: dict[str, str] = {
    "best": "cdviz.planner.solve: candidate routes, refinement, repair (the default planner)",
    "paper": "the paper's two-stage method unchanged (plain MPC, then stage 2)",
    "two-stage": "one two-stage run, MCR stage 1 following a weighted grid path",
    "mcr-route": "one two-stage run following the exact grid MCR route",
    "reference": "the grid reference: exact MCR (mcr) or resolution-optimal MCD (mcd)",
}
"""Strategies by name; :mod:`cdviz.batch.task` runs them. The report pairs each row with
the ``reference`` row of the same world and objective to give the optimality gap."""
SETTING_NAMES: tuple[str, ...] = ("horizon", "dt", "M_x", "M_i", "M_u", "M_g")
MAX_TASKS = 1_000_000
"""Largest cross product accepted (a typo in a range should not fill the disk)."""


class StudyError(CdvizError):
    """A study file or flag is malformed; the message names where, the value and what is allowed."""

    def __init__(self, source: str, field: str, value: object, allowed: str) -> None:
        self.source, self.field, self.value, self.allowed = source, field, value, allowed
        shown = repr(value)
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        super().__init__(f"{source}: {field}: found {shown}; {allowed}")

    def __reduce__(self) -> tuple[type[StudyError], tuple[str, str, object, str]]:
        return (type(self), (self.source, self.field, self.value, self.allowed))


@dataclass(frozen=True)
class Study:
    """What to run and where; every field has a usable default."""

    worlds: tuple[str, ...] = ()
    """Files, globs, directories (their ``*.json``) or shipped world names."""
    objectives: tuple[str, ...] = ("mcd",)
    strategies: tuple[str, ...] = ("best",)
    settings: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    """Swept planner settings: name -> values; unnamed ones come from each world."""
    repeats: int = 1
    time_limit: float = 120.0
    """Per task [s]."""
    retries: int = 1
    """Extra attempts after a failed one (a world error is never retried)."""
    resolution: float = 0.1
    """Grid spacing of the references [m]."""
    out: str = "results.sqlite"
    workers: int | None = None
    """Local worker processes; None: one per core."""
    scheduler: str | None = None
    """Address of an existing Dask scheduler; None: start a local cluster."""
    name: str = "study"
    source: str = "command line"
    """Where the study came from (a file, or the command line), for error messages."""


@dataclass(frozen=True)
class Task:
    """One cell of the study: a world, a strategy, an objective, settings and a repeat."""

    key: str
    """Hash of world bytes, strategy, objective, settings, repeat and cdviz version."""
    source: str
    """Where the world came from (a path or a shipped name)."""
    world_text: str
    """The world file's text (parsed on the worker, so a malformed one fails there)."""
    strategy: str
    objective: str
    settings: Mapping[str, float]
    """Overrides of the world's planner block (objective excluded)."""
    repeat: int
    time_limit: float
    resolution: float
    world_hash: str

    @property
    def family(self) -> str:
        """A world's family: its file stem without a generated ``-s<seed>-<index>`` tail."""
        stem = Path(self.source).stem
        parts = stem.rsplit("-", 2)
        if len(parts) == 3 and parts[1].startswith("s") and parts[2].isdigit():
            return parts[0]
        return stem


# --------------------------------------------------------------------------- values


def parse_values(text: str, source: str, name: str) -> tuple[float, ...]:
    """A flag's values: ``11,21`` or a range ``0.3:0.9:0.3`` (stop included)."""
    values: list[float] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if ":" in part:
                start, stop, step = (float(p) for p in part.split(":"))
                values.extend(_range(start, stop, step, source, name))
            else:
                values.append(float(part))
        except ValueError:
            raise StudyError(
                source, name, text, "expected numbers separated by commas, or start:stop:step"
            ) from None
    return tuple(values)


def _range(start: float, stop: float, step: float, source: str, name: str) -> list[float]:
    if step <= 0 or stop < start or (stop - start) / step > 10_000:
        raise StudyError(
            source,
            name,
            (start, stop, step),
            "a range needs step > 0, stop >= start, <= 10000 values",
        )
    count = math.floor((stop - start) / step + 1e-9) + 1
    return [round(start + k * step, 12) for k in range(count)]


def _setting_values(value: object, source: str, name: str) -> tuple[float, ...]:
    if isinstance(value, Mapping):
        keys = set(value)
        if keys != {"start", "stop", "step"}:
            raise StudyError(source, name, value, "a range is {start, stop, step}")
        try:
            start, stop, step = (float(value[k]) for k in ("start", "stop", "step"))
        except (TypeError, ValueError):
            raise StudyError(source, name, value, "start, stop and step must be numbers") from None
        return tuple(_range(start, stop, step, source, name))
    items = value if isinstance(value, list) else [value]
    if not items or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        raise StudyError(source, name, value, "expected a number, a list of numbers or a range")
    return tuple(float(v) for v in items if isinstance(v, (int, float)))


def check_settings(settings: Mapping[str, tuple[float, ...]], source: str) -> None:
    """Every swept value is one the world format accepts."""
    for name, values in settings.items():
        path = f"settings.{name}"
        if name not in SETTING_NAMES:
            raise StudyError(source, path, name, f"allowed settings are {', '.join(SETTING_NAMES)}")
        for v in values:
            if not math.isfinite(v):
                raise StudyError(source, path, v, "expected finite numbers")
            if name == "horizon" and (v != int(v) or not 2 <= v <= 200):
                raise StudyError(source, path, v, "the horizon is an integer in [2, 200]")
            if name == "dt" and not 0 < v <= 10:
                raise StudyError(source, path, v, "dt is in (0, 10] s")
            if name.startswith("M_") and v < 0:
                raise StudyError(source, path, v, "weights are >= 0")


# --------------------------------------------------------------------------- TOML


def load_study(path: str | Path) -> Study:
    """Read a study TOML file (see the module docstring).

    Raises:
        StudyError: naming the file, the field, the value and what is allowed.
    """
    source = str(path)
    try:
        data = tomllib.loads(Path(path).read_text("utf-8"))
    except OSError as error:
        raise StudyError(
            source, "<file>", error.strerror or str(error), "expected a readable file"
        ) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise StudyError(source, "<file>", str(error), "expected valid TOML") from None
    known = {f.name for f in dataclasses.fields(Study)} - {"source"}
    for key in data:
        if key not in known:
            raise StudyError(
                source, key, key, f"unknown field; allowed: {', '.join(sorted(known))}"
            )

    def strings(key: str) -> tuple[str, ...] | None:
        if key not in data:
            return None
        value = data[key]
        value = [value] if isinstance(value, str) else value
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise StudyError(source, key, data[key], "expected a string or a list of strings")
        return tuple(value)

    fields: dict[str, Any] = {}
    for key in ("worlds", "objectives", "strategies"):
        if (value := strings(key)) is not None:
            fields[key] = value
    for key, kind in (("repeats", int), ("retries", int), ("workers", int)):
        if key in data:
            if not isinstance(data[key], int) or isinstance(data[key], bool) or data[key] < 0:
                raise StudyError(source, key, data[key], "expected an integer >= 0")
            fields[key] = kind(data[key])
    for key in ("time_limit", "resolution"):
        if key in data:
            value = data[key]
            if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
                raise StudyError(source, key, value, "expected a number > 0")
            fields[key] = float(value)
    for key in ("out", "scheduler", "name"):
        if key in data:
            if not isinstance(data[key], str):
                raise StudyError(source, key, data[key], "expected a string")
            fields[key] = data[key]
    if "settings" in data:
        if not isinstance(data["settings"], Mapping):
            raise StudyError(source, "settings", data["settings"], "expected a table")
        fields["settings"] = {
            k: _setting_values(v, source, f"settings.{k}") for k, v in data["settings"].items()
        }
    study = Study(**fields)
    # Relative world paths and the output are relative to the study file.
    base = Path(path).parent
    worlds = tuple(
        w if _is_shipped(w) or Path(w).is_absolute() else str(base / w) for w in study.worlds
    )
    out = study.out if Path(study.out).is_absolute() or "out" not in data else str(base / study.out)
    study = dataclasses.replace(study, worlds=worlds, out=out, source=source)
    check_study(study, source)
    return study


def _is_shipped(name: str) -> bool:
    return "/" not in name and not name.endswith(".json") and name in shipped_worlds()


def check_study(study: Study, source: str) -> None:
    """The fields that flags and files share, checked once."""
    for o in study.objectives:
        if o not in OBJECTIVES:
            raise StudyError(source, "objectives", o, f"allowed: {', '.join(OBJECTIVES)}")
    for s in study.strategies:
        if s not in STRATEGIES:
            raise StudyError(source, "strategies", s, f"allowed: {', '.join(STRATEGIES)}")
    if "reference" in study.strategies and "shortest" in study.objectives:
        raise StudyError(
            source, "objectives", "shortest", "the reference strategy has no 'shortest' objective"
        )
    if study.repeats < 1:
        raise StudyError(source, "repeats", study.repeats, "expected an integer >= 1")
    if study.time_limit <= 0:
        raise StudyError(source, "time_limit", study.time_limit, "expected a number > 0 [s]")
    if study.workers is not None and study.workers < 1:
        raise StudyError(source, "workers", study.workers, "expected an integer >= 1")
    check_settings(study.settings, source)


# --------------------------------------------------------------------------- expansion


def world_files(patterns: Iterable[str], source: str = "<study>") -> list[tuple[str, Path]]:
    """(label, path) of every world: files, globs, directories (their ``*.json``), shipped names.

    Raises:
        StudyError: a pattern matches nothing.
    """
    found: list[tuple[str, Path]] = []
    for pattern in patterns:
        path = Path(pattern)
        if path.is_dir():
            matches = sorted(path.glob("*.json"))
        elif glob.has_magic(pattern):
            matches = sorted(
                Path(p) for p in glob.glob(pattern, recursive=True) if Path(p).is_file()
            )
        elif path.is_file():
            matches = [path]
        elif _is_shipped(pattern):
            found.append((pattern, world_path(pattern)))
            continue
        else:
            matches = []
        if not matches:
            raise StudyError(
                source,
                "worlds",
                pattern,
                "no such file, directory, glob match or shipped world "
                f"(shipped: {', '.join(shipped_worlds())})",
            )
        found.extend((str(p), p) for p in matches)
    return found


def task_key(
    world_bytes: bytes, strategy: str, objective: str, settings: Mapping[str, float], repeat: int
) -> str:
    """The results key: what the result depends on, and the cdviz version."""
    text = json.dumps(
        {
            "world": hashlib.sha256(world_bytes).hexdigest(),
            "strategy": strategy,
            "objective": objective,
            "settings": {k: float(v) for k, v in sorted(settings.items())},
            "repeat": repeat,
            "cdviz": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def expand(study: Study) -> list[Task]:
    """Every task of the study, in a stable order (worlds, objectives, strategies, settings, repeats).

    The reference does not depend on the MPC settings, so a ``reference`` task is
    made once per world and objective (repeats included), not once per setting.
    """
    source = study.source
    check_study(study, source)
    names = list(study.settings)
    grid = [
        dict(zip(names, values, strict=True))
        for values in itertools.product(*study.settings.values())
    ]
    files = world_files(study.worlds, source)
    count = len(files) * len(study.objectives) * len(study.strategies) * len(grid) * study.repeats
    if count > MAX_TASKS:
        raise StudyError(source, "<study>", f"{count} tasks", f"at most {MAX_TASKS} tasks")
    tasks: list[Task] = []
    for label, path in files:
        try:
            data = path.read_bytes()
        except OSError as error:
            raise StudyError(source, "worlds", label, f"unreadable ({error.strerror})") from None
        text = data.decode("utf-8", errors="replace")
        world_hash = hashlib.sha256(data).hexdigest()[:16]
        for objective, strategy in itertools.product(study.objectives, study.strategies):
            cells = [{}] if strategy == "reference" else grid
            for settings, repeat in itertools.product(cells, range(study.repeats)):
                tasks.append(
                    Task(
                        key=task_key(data, strategy, objective, settings, repeat),
                        source=label,
                        world_text=text,
                        strategy=strategy,
                        objective=objective,
                        settings=settings,
                        repeat=repeat,
                        time_limit=study.time_limit,
                        resolution=study.resolution,
                        world_hash=world_hash,
                    )
                )
    return tasks


def apply_settings(
    base: PlannerSettings, objective: str, settings: Mapping[str, float]
) -> PlannerSettings:
    """A world's planner block with an objective and swept settings applied."""
    overrides: dict[str, Any] = {
        k: (int(v) if k == "horizon" else float(v)) for k, v in settings.items()
    }
    return dataclasses.replace(base, objective=cast(Objective, objective), **overrides)


def planner_settings(base: PlannerSettings, task: Task) -> PlannerSettings:
    """The world's planner block with the task's objective and swept settings."""
    return apply_settings(base, task.objective, task.settings)


def summarise(tasks: Sequence[Task]) -> str:
    """One line: how many tasks of what."""
    worlds = len({t.world_hash for t in tasks})
    return f"{len(tasks)} tasks over {worlds} worlds"


__all__ = [
    "SETTING_NAMES",
    "STRATEGIES",
    "Study",
    "StudyError",
    "Task",
    "check_study",
    "expand",
    "load_study",
    "parse_values",
    "apply_settings",
    "planner_settings",
    "task_key",
    "world_files",
]
