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


def test_strategy_mcr_route_follows_the_exact_route(tmp_path: Path) -> None:
    """`--strategy mcr-route` runs one two-stage solve steered by the exact MCR route (the
    library's spelling, cdviz.planner.STRATEGIES); the plan records that steering."""
    out = tmp_path / "plan.json"
    result = run_cdviz(
        "solve",
        "tutorial",
        "--objective",
        "mcr",
        "--strategy",
        "mcr-route",
        "-o",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["metrics"]["seed"] == "mcr-exact"


def test_strategy_paper_is_plan_solve_with_seed_off(tmp_path: Path) -> None:
    """`cdviz solve --strategy paper` prints and writes the figures of
    `cdviz.plan.solve(world, seed="off")`, the paper's method, run in this process."""
    from cdviz.plan import solve

    out = tmp_path / "plan.json"
    result = run_cdviz("solve", "tutorial", "--strategy", "paper", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "improved:" not in result.stderr  # one run: nothing to improve on
    cli = load_plan(out)
    here = solve(load_world("tutorial"), seed="off")
    assert cli.metrics.extras["seed"] == "off"
    assert [d.id for d in cli.displaced] == [d.id for d in here.displaced]
    assert abs(cli.metrics.total_displacement - here.metrics.total_displacement) < 1e-6
    assert abs(cli.metrics.path_length - here.metrics.path_length) < 1e-6
    assert f"total displacement   {here.metrics.total_displacement:.3f} m" in result.stdout


def test_best_strategy_prints_each_improvement_then_the_rows(tmp_path: Path) -> None:
    """The default strategy prints "improved: ..." on stderr for each better verified plan,
    in improving order, and the last one is the plan it prints and writes."""
    out = tmp_path / "plan.json"
    result = run_cdviz("solve", "tutorial", "--time-budget", "1.5", "-o", str(out))
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("improved:")]
    assert lines, result.stderr
    figures = [float(line.split("->")[-1].split(",")[-1].split("m")[0]) for line in lines]
    assert figures == sorted(figures, reverse=True)
    plan = load_plan(out)
    assert plan.verified and verify_plan(load_world("tutorial"), plan) == ()
    assert abs(figures[-1] - plan.metrics.total_displacement) < 5e-4
    assert f"total displacement   {figures[-1]:.3f} m" in result.stdout


def test_cli_strategies_are_the_libraries() -> None:
    """The CLI offers exactly cdviz.planner.STRATEGIES (kept as a copy so that `cdviz
    validate` does not load CasADi)."""
    from cdviz import cli
    from cdviz.planner import STRATEGIES

    assert tuple(cli.STRATEGIES) == tuple(STRATEGIES)


def test_time_budget_outside_best_is_refused() -> None:
    """A --time-budget that is not > 0 s, or one given with a single-run strategy, exits 2
    and says what to do. Nothing is solved."""
    for args, says in (
        (("--time-budget", "0"), "a number of seconds > 0"),
        (("--time-budget", "nan"), "a number of seconds > 0"),
        (("--strategy", "paper", "--time-budget", "2"), "--time-budget bounds --strategy best"),
    ):
        result = run_cdviz("solve", "tutorial", *args, timeout=60)
        assert result.returncode == 2, (args, result.stderr)
        assert says in result.stderr, (args, result.stderr)
        assert "total displacement" not in result.stdout
