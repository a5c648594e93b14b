"""The paper's experiments on the shipped reconstructions: tables, figures and a report.

- :mod:`~cdviz.experiments.rows`: the rows, the paper's numbers (``FULL``, ``QUICK``);
- :mod:`~cdviz.experiments.runner`: solving each row, writing ``results.json``,
  ``plans/`` and ``figures/`` (:func:`run_experiments`);
- :mod:`~cdviz.experiments.reading`: the one place a plan's numbers are read;
- :mod:`~cdviz.experiments.trends`: whether the paper's trends hold, the headline;
- :mod:`~cdviz.experiments.report`: ``report.md``, each table beside the paper's;
- :mod:`~cdviz.experiments.command`: the command line.

Run it as ``python -m cdviz.experiments --out DIR [--quick]`` (or
``cdviz experiments --out DIR``).
"""

from __future__ import annotations

from cdviz.experiments.command import main as main
from cdviz.experiments.provenance import code_version as code_version
from cdviz.experiments.provenance import machine_info as machine_info
from cdviz.experiments.report import COLUMNS as COLUMNS
from cdviz.experiments.report import report_markdown as report_markdown
from cdviz.experiments.rows import FULL as FULL
from cdviz.experiments.rows import GROUPS as GROUPS
from cdviz.experiments.rows import QUICK as QUICK
from cdviz.experiments.rows import Experiment as Experiment
from cdviz.experiments.runner import FIGURE_WIDTH as FIGURE_WIDTH
from cdviz.experiments.runner import FORMAT as FORMAT
from cdviz.experiments.runner import rewrite_report as rewrite_report
from cdviz.experiments.runner import run_experiments as run_experiments
from cdviz.experiments.runner import run_one as run_one
from cdviz.experiments.trends import headline as headline
from cdviz.experiments.trends import trend_checks as trend_checks

__all__ = [
    "COLUMNS",
    "FIGURE_WIDTH",
    "FORMAT",
    "FULL",
    "GROUPS",
    "QUICK",
    "Experiment",
    "code_version",
    "headline",
    "machine_info",
    "main",
    "report_markdown",
    "rewrite_report",
    "run_experiments",
    "run_one",
    "trend_checks",
]
