"""Removal, the classic MCR (issue 10 item 5): ``"motion": "remove"`` end to end.

The world format accepts it (and refuses a ``max_displacement`` with it), stage 2
lifts such an obstacle away instead of pushing it, the exact check treats it as gone
but still catches everything else, Plan JSON carries ``"removed": true``, the real
two-stage solver clears a path through removable obstacles, and ``cdviz render``
draws them faded. "Clear" here is judged with exact shapely geometry built from
:func:`cdviz.geometry.swept_path`, not the stage's own claims.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from cdviz.displace import Displacement, DisplacementResult, run_displacement_stage
from cdviz.dynamics import robot_model
from cdviz.errors import CdvizError, WorldError
from cdviz.geometry import footprint, swept_path
from cdviz.plan import displace_and_check, solve
from cdviz.result import Plan, PlanMetrics, load_plan, mcd_cost, removed_weight, save_plan
from cdviz.verify import final_world, verify_plan
from cdviz.world import (
    MOTIONS,
    Box,
    Circle,
    Obstacle,
    PlannerSettings,
    Robot,
    World,
    dumps_world,
    loads_world,
    validate_world,
    world_schema,
)

ROBOT = Robot(shape=Box((0.6, 0.4)), start=(1.0, 0.0, 0.0), goal=(9.0, 0.0, 0.0))


def corridor(*obstacles: Obstacle, bounds=(0.0, -2.5, 10.0, 2.5)) -> World:
    return World(name="removal", bounds=bounds, robot=ROBOT, obstacles=tuple(obstacles))


def curtain(x: float = 4.0, rows: int = 5, weight: float = 1.0, **fields: Any) -> list[Obstacle]:
    """Removable boxes wall to wall across the corridor at ``x`` (3 cm apart: no way through)."""
    pitch = 5.0 / rows
    return [
        Obstacle(
            f"r{k}",
            Box((0.6, pitch - 0.03)),
            (x, -2.5 + (k + 0.5) * pitch, 0.0),
            motion="remove",
            weight=weight,
            **fields,
        )
        for k in range(rows)
    ]


def straight_probe(world: World, steps: int = 40) -> Plan:
    """A hand-made omni plan at constant speed from start to goal (no solver, nothing moved)."""
    dt = 0.1
    speed = (world.robot.goal[0] - world.robot.start[0]) / (steps * dt)
    controls = np.tile([speed, 0.0, 0.0], (steps, 1))
    states = robot_model("omni", dt).simulate(np.asarray(world.robot.start), controls)
    return Plan(
        world=world.name,
        objective="mcr",
        settings={"horizon": 21, "dt": dt},
        dt=dt,
        states=tuple(tuple(float(v) for v in s) for s in states),
        controls=tuple(tuple(float(v) for v in u) for u in controls),
        model="omni",
    )


def with_moves(plan: Plan, *moves: Displacement) -> Plan:
    return dataclasses.replace(plan, displacement=DisplacementResult(tuple(moves), (), 0.0, ()))


def removal(o: Obstacle) -> Displacement:
    return Displacement(o.id, o.pose, o.pose, 0.0, 0.0, removed=True)


def swept_overlaps(world: World, plan: Plan) -> dict[str, float]:
    """Obstacle id -> area the swept robot overlaps at the obstacle's pose in ``world``."""
    sweep = shapely.union_all(swept_path(world.robot.shape, plan.dense_poses()))
    areas = {o.id: sweep.intersection(footprint(o.shape, o.pose)).area for o in world.obstacles}
    return {oid: a for oid, a in areas.items() if a > 1e-9}


# --------------------------------------------------------------------------- world format


def test_remove_is_a_motion_that_loads_round_trips_and_satisfies_the_schema() -> None:
    """``"motion": "remove"`` is in MOTIONS, loads as a removable obstacle, survives
    dumps/loads unchanged, and the shipped schema accepts it."""
    import jsonschema

    assert "remove" in MOTIONS
    world = corridor(*curtain(weight=2.5))
    text = dumps_world(world)
    back = loads_world(text, "grid.json")
    assert back == world
    assert all(o.motion == "remove" and o.removable for o in back.obstacles)
    assert list(jsonschema.Draft202012Validator(world_schema()).iter_errors(json.loads(text))) == []
    fixed = dataclasses.replace(back.obstacles[0], movable=False)
    assert not fixed.removable  # a fixed obstacle is never lifted away, whatever its motion


def test_a_world_without_remove_reads_as_before(world_data: dict[str, Any]) -> None:
    """An older file (no obstacle says remove) loads with the same motions and nothing removable."""
    world = loads_world(json.dumps(world_data), "old.json")
    assert [o.motion for o in world.obstacles] == ["rigid"] * 4
    assert not any(o.removable for o in world.obstacles)


def test_max_displacement_with_remove_is_refused_naming_file_field_value_and_rule(
    world_data: dict[str, Any],
) -> None:
    """A file combining remove with max_displacement gets one WorldError naming the file, the
    field path, the value and what is allowed; so does an in-memory (editor) world."""
    world_data["obstacles"][1].update(motion="remove", max_displacement=0.75)
    with pytest.raises(WorldError) as info:
        loads_world(json.dumps(world_data), "crates.json")
    message = str(info.value)
    assert message.startswith("crates.json: obstacles[1].max_displacement: found 0.75;")
    assert 'null or absent: an obstacle with motion "remove" is lifted away' in message
    assert "rigid, translate or rotate" in message
    # max_displacement null is the same as absent, so that combination loads
    world_data["obstacles"][1]["max_displacement"] = None
    assert loads_world(json.dumps(world_data), "crates.json").obstacles[1].removable
    # the editor's path: an edit builds a dataclass and validates it
    world = corridor(*curtain())
    bad = world.replace_obstacle(dataclasses.replace(world.obstacles[2], max_displacement=0.1))
    with pytest.raises(WorldError) as info:
        validate_world(bad, "<editor>")
    assert str(info.value).startswith("<editor>: obstacles[2].max_displacement: found 0.1;")


def test_schema_refuses_max_displacement_with_remove() -> None:
    """The shipped JSON Schema states the same rule: remove with a bound is invalid."""
    import jsonschema

    data = json.loads(dumps_world(corridor(*curtain())))
    data["obstacles"][0]["max_displacement"] = 0.5
    errors = list(jsonschema.Draft202012Validator(world_schema()).iter_errors(data))
    assert errors and any("max_displacement" in list(e.absolute_path) for e in errors)


# --------------------------------------------------------------------------- stage 2


def test_stage_two_removes_an_overlapped_removable_obstacle_and_pushes_the_others() -> None:
    """On a straight path through a wall-to-wall curtain (no room to push anything), the one
    overlapped removable box is removed (pose kept, distance 0), the others are untouched,
    a plain circle on the path is pushed, and the path is clear of all that remain."""
    boxes = curtain()
    push = Obstacle("c", Circle(0.4), (6.5, 0.0, 0.0))
    world = corridor(*boxes, push)
    probe = straight_probe(world)
    result = run_displacement_stage(world, probe.dense_poses())
    assert result.unresolved == ()
    assert result.removed == ("r2",)
    (gone,) = [d for d in result.displacements if d.removed]
    assert (gone.to_pose, gone.distance, gone.rotation) == (boxes[2].pose, 0.0, 0.0)
    pushed = [d for d in result.displacements if not d.removed]
    assert [d.id for d in pushed] == ["c"] and pushed[0].distance > 0.1
    plan = with_moves(probe, *result.displacements)
    assert swept_overlaps(plan.cleared_world(world), plan) == {}


def test_removal_needs_no_room_where_a_push_finds_none() -> None:
    """In a corridor as tight as the box (bounds end at the robot's start and goal), a
    pushable box on the path has nowhere to go and stays unresolved; the same box with
    motion remove is removed, and the path is clear."""
    tight = (0.65, -0.5, 9.35, 0.5)
    crate = Obstacle("crate", Box((0.6, 0.97)), (5.0, 0.0, 0.0))
    for motion, removed, unresolved in (("rigid", (), ["crate"]), ("remove", ("crate",), [])):
        world = corridor(dataclasses.replace(crate, motion=motion), bounds=tight)
        result = run_displacement_stage(world, straight_probe(world).dense_poses())
        assert result.removed == removed, motion
        assert [oid for oid, _ in result.unresolved] == unresolved, motion


def test_a_removed_obstacle_is_in_nobody_s_way() -> None:
    """A circle whose only free place is where a removed box stood is pushed there: stage 2
    treats the removed box as gone, and the check accepts the result."""
    # Fixed walls leave a pocket above the path at 5.0 < x < 7.0; the removable box fills it
    # and reaches into the path; nowhere else is there room for the circle.
    walls = [
        Obstacle("below", Box((10.0, 0.7)), (5.0, -0.6, 0.0), movable=False),
        Obstacle("above-left", Box((5.0, 0.7)), (2.5, 0.6, 0.0), movable=False),
        Obstacle("above-right", Box((3.0, 0.7)), (8.5, 0.6, 0.0), movable=False),
    ]
    pocket = Obstacle("pocket", Box((1.9, 0.95)), (6.0, 0.45, 0.0), motion="remove")
    circle = Obstacle("c", Circle(0.3), (4.6, 0.0, 0.0))
    world = corridor(*walls, pocket, circle, bounds=(0.65, -1.0, 9.35, 1.0))
    checked = displace_and_check(world, straight_probe(world))
    assert checked.verified, checked.problems
    assert checked.removed == ("pocket",)
    (moved,) = [d for d in checked.displaced if d.id == "c"]
    there = footprint(circle.shape, moved.to_pose)
    assert there.intersection(footprint(pocket.shape, pocket.pose)).area > 0.1
    # the same world with the box pushable instead: nothing fits, the plan is not verified
    stuck = world.replace_obstacle(dataclasses.replace(pocket, motion="rigid"))
    assert not displace_and_check(stuck, straight_probe(stuck)).verified


# --------------------------------------------------------------------------- verification


def test_verification_ignores_removed_obstacles_and_catches_everything_else() -> None:
    """A straight path through the curtain verifies when the overlapped box is removed, and
    is caught when a box on the path is left there, or when a pushable obstacle is on it."""
    boxes = curtain()
    world = corridor(*boxes)
    probe = straight_probe(world)
    assert verify_plan(world, with_moves(probe, removal(boxes[2]))) == ()
    assert boxes[2].id not in {
        o.id for o in final_world(world, with_moves(probe, removal(boxes[2]))).obstacles
    }
    # nothing removed: the box on the path is named
    problems = verify_plan(world, probe)
    assert len(problems) == 1 and "obstacle 'r2'" in problems[0]
    # the wrong box removed: the one on the path is still named
    problems = verify_plan(world, with_moves(probe, removal(boxes[1])))
    assert any("obstacle 'r2'" in p for p in problems)
    # a non-removable obstacle on the path behind the removed box is still a collision
    rock = Obstacle("rock", Circle(0.4), (7.0, 0.0, 0.0))
    world2 = corridor(*boxes, rock)
    problems = verify_plan(world2, with_moves(probe, removal(boxes[2])))
    assert len(problems) == 1 and "obstacle 'rock'" in problems[0]


def test_a_forged_removal_of_a_non_removable_obstacle_is_a_problem() -> None:
    """``removed: true`` on an obstacle whose motion is not remove is reported, and the
    obstacle stays in the world for the sweep; a removal that also moves is reported; a
    remove obstacle that was pushed instead is reported."""
    rock = Obstacle("rock", Circle(0.4), (5.0, 0.0, 0.0))
    world = corridor(rock)
    probe = straight_probe(world)
    problems = verify_plan(world, with_moves(probe, removal(rock)))
    assert any("listed as removed, but its motion is 'rigid'" in p for p in problems)
    assert any("robot overlaps obstacle 'rock'" in p for p in problems)  # it is still there
    wall = dataclasses.replace(rock, id="wall", movable=False)
    problems = verify_plan(corridor(wall), with_moves(probe, removal(wall)))
    assert any("'wall' is fixed but was displaced" in p for p in problems)
    crate = dataclasses.replace(rock, motion="remove")
    cw = corridor(crate)
    sliding = Displacement("rock", crate.pose, (5.0, 1.0, 0.0), 1.0, 0.0, removed=True)
    problems = verify_plan(cw, with_moves(probe, sliding))
    assert problems == (
        "obstacle 'rock' is listed as removed but also moves (1 m, 0 rad); "
        "a removal stays at its pose",
    )
    pushed = Displacement("rock", crate.pose, (5.0, 1.0, 0.0), 1.0, 0.0)
    problems = verify_plan(cw, with_moves(probe, pushed))
    assert problems == ("obstacle 'rock' may only be removed (motion 'remove') but was moved",)


# --------------------------------------------------------------------------- Plan JSON


def test_plan_json_round_trips_removed_entries_and_old_plans_load(tmp_path: Path) -> None:
    """A removed entry is written with ``"removed": true`` and a push without the key; the
    plan loads back equal; a plan file without the key loads with nothing removed; a
    non-boolean ``removed`` is refused naming the file."""
    boxes = curtain()
    world = corridor(*boxes, Obstacle("c", Circle(0.4), (6.5, 0.0, 0.0)))
    plan = displace_and_check(world, straight_probe(world))
    assert plan.verified and plan.removed == ("r2",)
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    data = json.loads(path.read_text())
    entries = {d["id"]: d for d in data["displaced"]}
    assert entries["r2"]["removed"] is True and "removed" not in entries["c"]
    assert data["metrics"]["removed_count"] == 1 and data["metrics"]["removed_weight"] == 1.0
    back = load_plan(path)
    assert back == plan and back.removed == ("r2",)
    assert verify_plan(world, back) == ()
    # an older plan: no removed keys, no removed metrics
    for entry in data["displaced"]:
        entry.pop("removed", None)
    for key in ("removed_count", "removed_weight"):
        del data["metrics"][key]
    old = Plan.from_dict(data)
    assert old.removed == () and all(not d.removed for d in old.displaced)
    assert (old.metrics.removed_count, old.metrics.removed_weight) == (0, 0.0)
    data["displaced"][0]["removed"] = "yes"
    path.write_text(json.dumps(data))
    with pytest.raises(CdvizError, match=r"plan\.json: <plan>: malformed value \(removed"):
        load_plan(path)


def test_mcd_cost_is_total_displacement_plus_removed_weight() -> None:
    """mcd_cost adds each removed obstacle's weight to the pushes' distances, and
    removed_weight sums only the removed ones."""
    boxes = curtain(weight=2.5)
    rock = Obstacle("rock", Circle(0.4), (6.5, 0.0, 0.0), weight=4.0)
    world = corridor(*boxes, rock)
    plan = with_moves(
        straight_probe(world),
        removal(boxes[2]),
        Displacement("rock", rock.pose, (6.5, 0.75, 0.0), 0.75, 0.0),
    )
    assert removed_weight(world, plan) == 2.5
    assert mcd_cost(world, plan) == pytest.approx(0.75 + 2.5)
    assert mcd_cost(world, with_moves(plan)) == 0.0
    assert PlanMetrics().removed_weight == 0.0


# --------------------------------------------------------------------------- the real solver


@pytest.mark.parametrize("objective", ["mcr", "mcd"])
def test_two_stage_solve_removes_the_overlapped_removable_obstacles(objective: str) -> None:
    """cdviz.plan.solve (stage 1 MPC, stage 2, the exact check) on a corridor closed by a
    curtain of removable boxes gives a verified plan at the goal; every removable box its
    swept path overlaps is removed (and only those), no removable box is pushed, and the
    metrics count the removals."""
    boxes = curtain(weight=1.5)
    world = corridor(*boxes, Obstacle("c", Circle(0.4), (6.5, 0.0, 0.0)))
    plan = solve(world, PlannerSettings(objective=objective))
    assert plan.verified, plan.problems
    assert plan.metrics.reached_goal
    hit = swept_overlaps(world, plan)
    removable = {o.id for o in boxes}
    assert set(plan.removed) == hit.keys() & removable
    assert 1 <= len(plan.removed) <= 2
    assert all(d.removed for d in plan.displaced if d.id in removable)
    assert plan.metrics.removed_count == len(plan.removed)
    assert plan.metrics.removed_weight == pytest.approx(1.5 * len(plan.removed))
    assert swept_overlaps(plan.cleared_world(world), plan) == {}


def test_two_stage_solve_on_a_generated_grid_mcr_world() -> None:
    """On a world of the ``remove`` family (a blocked grid of removable boxes and fixed
    pillars), the two-stage MCR solve reaches the goal with a verified plan that only
    removes (pushes nothing, names no pillar), and what it removes is exactly what its
    swept path overlaps."""
    from cdviz.generate import generate_world

    world = generate_world("remove", 0, 1)
    plan = solve(world, PlannerSettings(objective="mcr"))
    assert plan.verified, plan.problems
    assert plan.removed and len(plan.removed) == len(plan.displaced)
    assert set(plan.removed) == set(swept_overlaps(world, plan))
    assert all(world.obstacle(oid).removable for oid in plan.removed)


# --------------------------------------------------------------------------- render


def test_render_draws_removed_obstacles_faded_and_dashed(tmp_path: Path) -> None:
    """The displaced panel draws a removed obstacle where it stood with a faint fill and a
    dashed outline, lists it in a legend, and still draws the others opaque; the PNG writes."""
    pytest.importorskip("matplotlib")
    from cdviz.render import REMOVED_ALPHA, figure, render

    boxes = curtain()
    world = corridor(*boxes, Obstacle("c", Circle(0.4), (6.5, 0.0, 0.0)))
    plan = displace_and_check(world, straight_probe(world))
    assert plan.removed == ("r2",)
    fig = figure(world, plan, stage="displaced")
    (ax,) = fig.axes
    ghosts = [p for p in ax.patches if p.get_gid() == "removed:r2"]
    assert len(ghosts) == 1
    ghost = ghosts[0]
    assert ghost.get_facecolor()[3] == pytest.approx(REMOVED_ALPHA) and REMOVED_ALPHA <= 0.2
    assert ghost.get_linestyle() == "--"
    assert np.allclose(ghost.get_xy()[:-1].mean(axis=0), boxes[2].pose[:2], atol=1e-6)
    kept = [
        p
        for p in ax.patches
        if getattr(p, "get_xy", None)
        and p.get_gid() is None
        and np.allclose(np.asarray(p.get_xy())[:-1].mean(axis=0), boxes[1].pose[:2])
    ]
    assert kept and all(p.get_facecolor()[3] > 0.5 for p in kept)
    legend = ax.get_legend()
    assert legend is not None and "removed" in [t.get_text() for t in legend.get_texts()]
    assert "1 removed" in fig._suptitle.get_text()
    out = render(world, plan, tmp_path / "removed.png", size=(400, 200))
    assert out.stat().st_size > 0
    # the overlap panel shows the world before: no ghost there
    (ax1,) = figure(world, plan, stage="overlap").axes
    assert not any(str(p.get_gid()).startswith("removed:") for p in ax1.patches)


def test_removed_flag_reaches_render_from_plan_json_dicts() -> None:
    """PlanDrawing reads ``removed`` from Plan JSON dicts; entries without it are moves."""
    from cdviz.render import PlanDrawing

    boxes = curtain()
    world = corridor(*boxes)
    data = with_moves(straight_probe(world), removal(boxes[2])).to_dict()
    assert PlanDrawing.of(data).removed == ("r2",)
    del data["displaced"][0]["removed"]
    assert PlanDrawing.of(data).removed == ()
    assert math.isclose(PlanDrawing.of(data).states[-1][0], 9.0)
