"""The results store: one SQLite file, one row per task, written as each task finishes.

Why SQLite and not Parquet: a study's rows arrive one at a time, over hours,
and the run may be killed at any moment. SQLite commits each row in its own
transaction (write-ahead log), so a crash or Ctrl-C loses at most the task in
flight; ``key`` is the primary key, so a re-run asks "is this key done?" with an
index lookup and skips it. Parquet files are immutable: appending a row means a
new file (thousands of tiny files) or rewriting the table, and a half-written
file is unreadable. SQLite ships with Python, needs no server, and the report
reads it with plain SQL; pandas or DuckDB read it too.

Only the client process writes (workers return rows over Dask), so the file
lives where the command runs and workers need no shared file system.

Tables:

- ``results``: the latest state of each task (``status`` ``done`` or ``failed``),
  its study cell, world facts, plan results, timings, the plan JSON itself.
- ``failures``: every failed attempt (key, attempt, reason, worker, time), also
  those that a retry later made good.
- ``meta``: the store's schema version.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from cdviz.batch.spec import Task
from cdviz.errors import CdvizError

SCHEMA_VERSION = 1
COLUMNS: tuple[tuple[str, str], ...] = (
    ("key", "TEXT PRIMARY KEY"),
    ("study", "TEXT"),
    ("source", "TEXT"),
    ("family", "TEXT"),
    ("world", "TEXT"),
    ("world_hash", "TEXT"),
    ("obstacles", "INTEGER"),
    ("movable", "INTEGER"),
    ("robot", "TEXT"),
    ("model", "TEXT"),
    ("strategy", "TEXT"),
    ("objective", "TEXT"),
    ("horizon", "REAL"),
    ("M_i", "REAL"),
    ("settings", "TEXT"),
    ("repeat", "INTEGER"),
    ("status", "TEXT"),
    ("reason", "TEXT"),
    ("attempts", "INTEGER"),
    ("verified", "INTEGER"),
    ("reached_goal", "INTEGER"),
    ("goal_error", "REAL"),
    ("displaced_count", "INTEGER"),
    ("displaced_weight", "REAL"),
    ("total_displacement", "REAL"),
    ("total_rotation", "REAL"),
    ("path_length", "REAL"),
    ("time_s", "REAL"),
    ("cpu_s", "REAL"),
    ("solver_builds", "INTEGER"),
    ("search_s", "REAL"),
    ("displacement_s", "REAL"),
    ("verify_s", "REAL"),
    ("problems", "TEXT"),
    ("displaced", "TEXT"),
    ("plan_digest", "TEXT"),
    ("plan", "TEXT"),
    ("worker", "TEXT"),
    ("finished_at", "TEXT"),
    ("cdviz_version", "TEXT"),
)
NAMES = tuple(name for name, _ in COLUMNS)


class Store:
    """An open results file. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            columns = ", ".join(f'"{n}" {t}' for n, t in COLUMNS)
            self.db.execute(f"CREATE TABLE IF NOT EXISTS results ({columns})")
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS failures (key TEXT, attempt INTEGER, reason TEXT, "
                "worker TEXT, at TEXT)"
            )
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT)")
            self.db.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),)
            )
            found = self.db.execute("SELECT value FROM meta WHERE name='schema'").fetchone()[0]
        except sqlite3.DatabaseError as error:
            raise CdvizError(f"{path}: not a cdviz results file ({error})") from None
        if found != str(SCHEMA_VERSION):
            raise CdvizError(f"{path}: results schema {found}, this cdviz writes {SCHEMA_VERSION}")

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    def finished(self, include_failed: bool = True) -> set[str]:
        """Keys with a final row (``done``; also ``failed`` unless told otherwise)."""
        query = "SELECT key FROM results" + ("" if include_failed else " WHERE status='done'")
        return {k for (k,) in self.db.execute(query)}

    def write(self, task: Task, row: Mapping[str, Any], attempts: int, study: str) -> None:
        """Save a task's final row (replacing an older one of the same key), committed at once."""
        cell = {
            "key": task.key,
            "study": study,
            "source": task.source,
            "family": task.family,
            "world_hash": task.world_hash,
            "strategy": task.strategy,
            "objective": task.objective,
            "horizon": task.settings.get("horizon"),
            "M_i": task.settings.get("M_i"),
            "settings": _json(task.settings),
            "repeat": task.repeat,
            "attempts": attempts,
        }
        values = {**{k: v for k, v in row.items() if k in NAMES}, **cell}
        names = ", ".join(f'"{n}"' for n in values)
        marks = ", ".join("?" for _ in values)
        self.db.execute(
            f"INSERT OR REPLACE INTO results ({names}) VALUES ({marks})", tuple(values.values())
        )

    def log_failure(self, key: str, attempt: int, reason: str, worker: str | None) -> None:
        """Record one failed attempt (committed at once)."""
        now = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
        self.db.execute(
            "INSERT INTO failures VALUES (?, ?, ?, ?, ?)", (key, attempt, reason, worker, now)
        )

    def rows(self, columns: Iterable[str] = NAMES) -> list[dict[str, Any]]:
        """Every result row as a dict (``plan`` left out unless asked for)."""
        names = [c for c in columns if c in NAMES]
        cursor = self.db.execute(
            f"SELECT {', '.join(chr(34) + n + chr(34) for n in names)} FROM results"
        )
        return [dict(zip(names, r, strict=True)) for r in cursor]

    def failures(self) -> list[dict[str, Any]]:
        cursor = self.db.execute("SELECT key, attempt, reason, worker, at FROM failures")
        return [
            dict(zip(("key", "attempt", "reason", "worker", "at"), r, strict=True)) for r in cursor
        ]


def _json(value: Mapping[str, Any]) -> str:
    import json

    return json.dumps(dict(value), sort_keys=True)


__all__ = ["COLUMNS", "NAMES", "SCHEMA_VERSION", "Store"]
