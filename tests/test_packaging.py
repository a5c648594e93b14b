"""The built wheel carries the shipped worlds and the schema, so names work outside a checkout."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_installs_worlds_and_schema(tmp_path: Path) -> None:
    """Build the wheel, install it into an empty target dir, and load `abcd` by name from there."""
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(wheels)],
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
        "import cdviz, cdviz.world as w; "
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
    assert out[0].startswith(str(target))
    assert {"abcd", "abcd-disk", "roomba", "world19", "two-rooms", "tutorial"} <= set(
        out[1].split(",")
    )
    assert out[2] == "53"
    assert "json-schema.org" in out[3]
