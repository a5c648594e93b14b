"""Studies at scale: a study spec, a Dask engine, a SQLite results store, a report.

``cdviz batch`` (:mod:`cdviz.batch.cli`) expands a study (:mod:`cdviz.batch.spec`)
into tasks, runs them on a Dask cluster (:mod:`cdviz.batch.engine`; each task is
:func:`cdviz.batch.task.run_task`), stores a row per task as it finishes
(:mod:`cdviz.batch.store`) and summarises the rows (:mod:`cdviz.batch.report`).
Importing this package does not import Dask.
"""

from __future__ import annotations

from cdviz.batch.spec import STRATEGIES as STRATEGIES
from cdviz.batch.spec import Study as Study
from cdviz.batch.spec import StudyError as StudyError
from cdviz.batch.spec import Task as Task
from cdviz.batch.spec import expand as expand
from cdviz.batch.spec import load_study as load_study

__all__ = ["STRATEGIES", "Study", "StudyError", "Task", "expand", "load_study"]
