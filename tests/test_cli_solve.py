"""The solve, render and serve commands, run as real subprocesses (and solve's summary rows
of a real plan, in this process)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cdviz.result import load_plan, mcd_cost, removed_weight
from cdviz.verify import verify_plan
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Robot, World, load_world, save_world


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


# --------------------------------------------------------------------------- removal


def crates(x: float) -> list[Obstacle]:
    """A wall-to-wall curtain of removable 0.5 x 1 m crates across x (bounds y -3 .. 3): the
    robot fits between none and none can be pushed, so every plan lifts one away; the
    third from below weighs 3."""
    return [
        Obstacle(
            f"crate-{k}",
            Box((0.5, 1.0)),
            pose=(x, -2.5 + k, 0.0),
            motion="remove",
            weight=3.0 if k == 2 else 1.0,
        )
        for k in range(6)
    ]


def corridor(name: str, obstacles: list[Obstacle], path: Path) -> World:
    """A 10 x 6 m MCD world for a disk robot driving from x 1 to x 9, saved to path."""
    world = World(
        name=name,
        bounds=(0.0, -3.0, 10.0, 3.0),
        robot=Robot(shape=Circle(0.3), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0)),
        obstacles=tuple(obstacles),
        planner=PlannerSettings(objective="mcd"),
    )
    save_world(world, path)
    return world


def summary(stdout: str) -> dict[str, str]:
    """The solve summary table as label -> value."""
    rows = {}
    for line in stdout.splitlines():
        label, _, value = line.partition("  ")
        rows[label] = value.strip()
    return rows


def test_solve_lists_removed_obstacles_apart_from_moved_ones(tmp_path: Path) -> None:
    """A fixed wall whose only gap a rigid ball plugs, then a curtain of removable crates:
    every plan pushes the ball and lifts a crate away. `cdviz solve` lists only the pushed
    ball under "moved", the removed crates in their own row with their summed weight, and
    the plan's MCD cost (cdviz.result.mcd_cost: displacement + removed weight); the plan
    it writes verifies."""
    world = corridor(
        "gate-and-curtain",
        [
            Obstacle("wall-n", Box((0.4, 2.4)), pose=(3.0, 1.8, 0.0), movable=False),
            Obstacle("wall-s", Box((0.4, 2.4)), pose=(3.0, -1.8, 0.0), movable=False),
            Obstacle("ball", Circle(0.5), pose=(3.0, 0.0, 0.0)),
            *crates(6.5),
        ],
        tmp_path / "gate.json",
    )
    out = tmp_path / "plan.json"
    result = run_cdviz("solve", str(tmp_path / "gate.json"), "--strategy", "paper", "-o", str(out))
    assert result.returncode == 0, result.stderr
    plan = load_plan(out)
    assert verify_plan(world, plan) == ()
    assert [d.id for d in plan.displaced if not d.removed] == ["ball"]
    assert plan.removed and all(oid.startswith("crate-") for oid in plan.removed)
    rows = summary(result.stdout)
    assert rows["moved"] == "ball"
    weight = sum(world.obstacle(oid).weight for oid in plan.removed)
    assert removed_weight(world, plan) == weight
    assert rows["removed"] == f"{', '.join(plan.removed)}, weight {weight:g}"
    assert rows["displaced obstacles"] == f"{len(plan.displaced)} ({len(plan.removed)} removed)"
    cost = mcd_cost(world, plan)
    assert abs(cost - (plan.metrics.total_displacement + weight)) < 1e-9
    assert rows["MCD cost"] == (
        f"{cost:.3f} ({plan.metrics.total_displacement:.3f} m displacement "
        f"+ removed weight {weight:g})"
    )


def test_best_strategy_reports_improvements_by_mcd_cost(tmp_path: Path) -> None:
    """In a world with removable obstacles the default strategy's "improved:" lines give
    the MCD cost (displacement + removed weight), never rising, and the last is the cost of
    the plan it writes; a plan that only removes has a "removed" row and no "moved" row."""
    world = corridor("curtain", crates(5.0), tmp_path / "curtain.json")
    out = tmp_path / "plan.json"
    result = run_cdviz(
        "solve", str(tmp_path / "curtain.json"), "--time-budget", "1", "-o", str(out)
    )
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("improved:")]
    assert lines, result.stderr
    costs = [float(line.split("->")[-1].split("cost ")[1].split(" =")[0]) for line in lines]
    assert costs == sorted(costs, reverse=True)
    plan = load_plan(out)
    assert plan.verified and verify_plan(world, plan) == ()
    assert abs(costs[-1] - mcd_cost(world, plan)) < 5e-4
    rows = summary(result.stdout)
    assert "moved" not in rows and rows["removed"].startswith(plan.removed[0])
    assert rows["MCD cost"].startswith(f"{mcd_cost(world, plan):.3f} (")


def test_plan_without_removals_has_no_removal_rows() -> None:
    """A plan that removes nothing (the tutorial, no removable obstacle) prints no
    "removed" or "MCD cost" row, its "moved" row names exactly its displaced obstacles
    and the "displaced obstacles" row is their count alone."""
    from cdviz.commands.solve_output import plan_rows
    from cdviz.plan import solve

    world = load_world("tutorial")
    plan = solve(world, seed="off")
    assert plan.displaced and not plan.removed
    rows = dict(plan_rows(plan, world))
    assert "removed" not in rows and "MCD cost" not in rows
    assert rows["moved"] == ", ".join(d.id for d in plan.displaced)
    assert rows["displaced obstacles"] == str(len(plan.displaced))
