"""The built wheel carries the shipped worlds and the schema, so names work outside a checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def subpackages() -> list[str]:
    """Every package of the source tree (a folder of cdviz/ with an __init__.py)."""
    return sorted(
        ".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "cdviz").rglob("__init__.py")
    )


def test_wheel_installs_worlds_and_schema(tmp_path: Path) -> None:
    """Build the wheel, install it into an empty target dir, and load `abcd` by name from there;
    every package of the source tree is in it and imports."""
    # Build from a copy: setuptools leaves build/ beside the sources, and a stale build/
    # would put files of an older layout into later wheels.
    source = tmp_path / "src"
    shutil.copytree(
        ROOT,
        source,
        ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", "benchmarks"),
    )
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(source), "-w", str(wheels)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = wheels.glob("cdviz-*.whl")
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    probe = (
        "import importlib, cdviz, cdviz.world as w; "
        # the editable install of the checkout would supply a package the wheel lacks,
        # so print where each one came from
        f"print(','.join(importlib.import_module(m).__file__ for m in {subpackages()!r})); "
        "print(cdviz.__file__); print(','.join(w.shipped_worlds())); "
        "print(len(w.load_world('abcd').obstacles)); print(w.world_schema()['$schema'])"
    )
    # Run outside the checkout so the repository's worlds/ cannot be found by accident.
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout.splitlines()
    assert all(path.startswith(str(target)) for path in out[0].split(",")), out[0]
    out = out[1:]
    assert out[0].startswith(str(target))
    assert {"abcd", "abcd-disk", "roomba", "world19", "two-rooms", "tutorial"} <= set(
        out[1].split(",")
    )
    assert out[2] == "53"
    assert "json-schema.org" in out[3]
