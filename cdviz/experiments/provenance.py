"""Where and from which code the experiments ran (recorded in results.json)."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any


def machine_info() -> dict[str, Any]:
    """Where the experiments ran: platform, CPU model, cores, Python and library versions."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count() or 0

    def version(module: str) -> str:
        try:
            return str(__import__(module).__version__)
        except (ImportError, AttributeError):
            return "not installed"

    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        load = []
    return {
        "load_average": load,
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count() or 0,
        "usable_cores": usable,
        "python": platform.python_version(),
        "casadi": version("casadi"),
        "numpy": version("numpy"),
        "shapely": version("shapely"),
        "matplotlib": version("matplotlib"),
        "cdviz": version("cdviz"),
    }


def code_version() -> dict[str, Any]:
    """The git commit of the cdviz checkout that ran, and its uncommitted solver/world files.

    Empty fields when cdviz is not run from a git checkout (an installed wheel).
    """
    import subprocess

    root = Path(__file__).resolve().parents[2]  # cdviz/experiments/ -> checkout
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--", "cdviz", "worlds"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": "", "uncommitted": []}
    changed = sorted(
        path
        for path in (line[3:].strip() for line in status.splitlines() if line[:2].strip())
        if not path.startswith("cdviz/app/")  # the editor does not touch the solve
    )
    return {"commit": commit, "uncommitted": changed}
