"""The solve, render and serve commands, run as real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cdviz.result import load_plan
from cdviz.verify import verify_plan
from cdviz.world import load_world


def run_cdviz(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cdviz", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_solve_writes_a_verified_plan_and_prints_the_summary(tmp_path: Path) -> None:
    """`cdviz solve` exits 0 for a verified plan, prints the table and writes plan JSON v1."""
    out = tmp_path / "plan.json"
    result = run_cdviz("solve", "tutorial", "--objective", "mcd", "--horizon", "11", "-o", str(out))
    assert result.returncode == 0, result.stderr
    for label in (
        "objective",
        "reached goal",
        "displaced obstacles",
        "total displacement",
        "total rotation",
        "path length",
        "overlap stage",
        "displacement stage",
        "verified",
    ):
        assert label in result.stdout
    data = json.loads(out.read_text())
    assert data["format"] == "cdviz.plan" and data["version"] == 1
    assert data["objective"] == "mcd" and data["settings"]["horizon"] == 11
    assert data["verified"] is True and data["problems"] == []
    # The written plan verifies again, independently, against the world it came from.
    assert verify_plan(load_world("tutorial"), load_plan(out)) == ()


def test_solve_rejects_an_invalid_world_with_one_line_and_exit_2(tmp_path: Path) -> None:
    """A malformed world gets exit 2 and an error naming the file, field and value."""
    from cdviz.world import world_path

    data = json.loads(world_path("tutorial").read_text())
    data["obstacles"][0]["shape"] = {"type": "circle", "radius": -1}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    result = run_cdviz("solve", str(bad))
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "\n" not in line
    assert "bad.json" in line and "obstacles[0].shape.radius" in line and "-1" in line


def test_solve_rejects_bad_overrides(tmp_path: Path) -> None:
    """Command-line weights are checked like world fields: a negative M_i is refused."""
    result = run_cdviz("solve", "tutorial", "--mi", "-0.5")
    assert result.returncode == 2
    assert "--mi" in result.stderr


def test_overlap_stage_alone_prints_its_summary() -> None:
    """`--stage overlap` runs stage 1 only and reports status, steps and timing."""
    result = run_cdviz("solve", "tutorial", "--stage", "overlap", "--objective", "shortest")
    assert result.returncode == 0, result.stderr
    assert "reached_goal" in result.stdout
    assert "per step" in result.stdout


def test_render_writes_an_image_of_a_solved_plan(tmp_path: Path) -> None:
    """`cdviz render WORLD PLAN -o out.png` writes a PNG of the requested size."""
    plan = tmp_path / "plan.json"
    assert run_cdviz("solve", "tutorial", "--horizon", "11", "-o", str(plan)).returncode == 0
    image = tmp_path / "out.png"
    result = run_cdviz("render", "tutorial", str(plan), "-o", str(image), "--size", "640x320")
    assert result.returncode == 0, result.stderr
    from matplotlib.image import imread

    pixels = imread(image)
    assert pixels.shape[:2] == (320, 640)
    assert pixels.std() > 0.01  # not a blank canvas


def test_serve_reports_a_taken_port_clearly() -> None:
    """`cdviz serve` on a port that is already bound exits non-zero with a clear message."""
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run_cdviz("serve", "tutorial", "--port", str(port), timeout=60)
    assert result.returncode != 0
    assert str(port) in result.stderr and "in use" in result.stderr.lower()


def test_seed_option_reaches_the_planner(tmp_path: Path) -> None:
    """`--seed off` runs the paper's plain MPC; the plan records which seed steered stage 1."""
    out = tmp_path / "plan.json"
    result = run_cdviz("solve", "tutorial", "--objective", "mcr", "--seed", "off", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["metrics"]["seed"] == "off"
