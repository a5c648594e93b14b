"""Figures: the right files, of the right size, from worlds and plans."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from matplotlib import image  # noqa: E402  (the test extra installs matplotlib)

from cdviz.errors import CdvizError
from cdviz.render import PlanDrawing, figure, render
from cdviz.world import load_world, parse_world


@pytest.fixture(scope="module")
def world():
    """A small world of every kind of obstacle (made here, so shipped worlds may change)."""
    return parse_world(
        {
            "format": "cdviz.world",
            "version": 1,
            "name": "render-test",
            "bounds": [0, -3, 10, 3],
            "robot": {
                "shape": {"type": "box", "size": [0.6, 0.4]},
                "start": [1, 0, 0],
                "goal": [9, 0, 0],
            },
            "obstacles": [
                {"id": "c1", "shape": {"type": "circle", "radius": 0.7}, "pose": [4, 0.2, 0]},
                {"id": "b1", "shape": {"type": "box", "size": [0.8, 1.6]}, "pose": [6, -1.2, 0.3]},
                {
                    "id": "p1",
                    "shape": {
                        "type": "polygon",
                        "vertices": [[-0.5, -0.5], [0.6, -0.4], [0.1, 0.7]],
                    },
                    "pose": [6.2, 1.0, 0],
                    "weight": 10,
                },
                {
                    "id": "wall",
                    "shape": {"type": "box", "size": [0.4, 2.0]},
                    "pose": [4, 2.0, 0],
                    "movable": False,
                },
            ],
        },
        "render-test",
    )


@pytest.fixture(scope="module")
def plan_dict(world):
    """A hand-made Plan JSON v1 dict: a wavy path and one displaced obstacle."""
    xs = np.linspace(world.robot.start[0], world.robot.goal[0], 41)
    states = [[float(x), 0.3 * float(np.sin(x)), 0.0] for x in xs]
    return {
        "format": "cdviz.plan",
        "version": 1,
        "world": world.name,
        "objective": "mcd",
        "states": states,
        "controls": [[0.0, 0.0, 0.0]] * (len(states) - 1),
        "displaced": [
            {"id": "c1", "from": [4.0, 0.2, 0.0], "to": [4.0, 1.4, 0.0], "distance": 1.2}
        ],
        "metrics": {"displaced_count": 1, "total_displacement": 1.2, "path_length": 8.1},
        "verified": True,
    }


def _png_shape(path):
    return image.imread(path).shape


@pytest.mark.parametrize("size", [(640, 480), (1001, 333)])
def test_png_of_a_world_alone_has_the_requested_pixel_size(tmp_path, world, size):
    out = render(world, None, tmp_path / "world.png", size=size)
    assert out.stat().st_size > 1000
    height, width = _png_shape(out)[:2]
    assert (width, height) == size


@pytest.mark.parametrize("stage", ["both", "overlap", "displaced"])
def test_png_of_a_plan_has_the_requested_size_for_every_stage(tmp_path, world, plan_dict, stage):
    out = render(world, plan_dict, tmp_path / f"{stage}.png", size=(1200, 500), stage=stage)
    height, width = _png_shape(out)[:2]
    assert (width, height) == (1200, 500)
    # Not a blank canvas: a drawing has many distinct colours.
    pixels = image.imread(out)[..., :3].reshape(-1, 3)
    assert len(np.unique(np.round(pixels, 2), axis=0)) > 10


def test_svg_is_valid_xml_with_the_size_in_points(tmp_path, world, plan_dict):
    out = render(world, plan_dict, tmp_path / "plan.svg", size=(1000, 400), dpi=100)
    root = ET.parse(out).getroot()
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert root.attrib["width"] == "720pt"  # 1000 px * 72 / 100
    assert root.attrib["height"] == "288pt"


def test_both_stages_draw_two_panels_and_one_stage_draws_one(world, plan_dict):
    assert len(figure(world, plan_dict, stage="both").axes) == 2
    assert len(figure(world, plan_dict, stage="overlap").axes) == 1
    assert len(figure(world, None, stage="both").axes) == 1


def test_displaced_panel_draws_the_obstacle_at_its_new_pose(world, plan_dict):
    """The cyan patch sits at the plan's `to` pose, a faint one at the `from` pose."""
    from matplotlib.colors import to_rgba

    from cdviz.render import DISPLACED

    ax = figure(world, plan_dict, stage="displaced").axes[0]
    cyan = [p for p in ax.patches if p.get_facecolor()[:3] == to_rgba(DISPLACED)[:3]]
    assert len(cyan) == 1
    assert cyan[0].center == pytest.approx((4.0, 1.4))
    faint = [p for p in ax.patches if getattr(p, "center", None) == pytest.approx((4.0, 0.2))]
    assert faint and faint[0].get_alpha() < 0.5


def test_overlap_panel_highlights_the_overlapped_obstacle_only(world, plan_dict):
    from matplotlib.colors import to_rgba

    from cdviz.render import OVERLAPPED

    ax = figure(world, plan_dict, stage="overlap").axes[0]
    red = [p for p in ax.patches if p.get_facecolor()[:3] == to_rgba(OVERLAPPED)[:3]]
    assert len(red) == 1
    assert red[0].center == pytest.approx((4.0, 0.2))


def test_title_carries_objective_and_metrics(world, plan_dict):
    title = figure(world, plan_dict).get_suptitle()
    assert "mcd" in title
    assert "1 displaced" in title
    assert "1.20 m" in title
    assert "verified" in title


def test_plan_objects_with_to_dict_are_read_like_dicts(world, plan_dict):
    class FakePlan:
        def to_dict(self):
            return plan_dict

    view = PlanDrawing.of(FakePlan())
    assert view.states.shape == (41, 3)
    assert view.displaced[0][0] == "c1"
    assert view.displaced[0][2] == (4.0, 1.4, 0.0)


def test_bad_inputs_raise_cdviz_errors_that_name_the_problem(tmp_path, world, plan_dict):
    with pytest.raises(CdvizError, match=r"\.jpg"):
        render(world, None, tmp_path / "x.jpg")
    with pytest.raises(CdvizError, match="stage"):
        render(world, plan_dict, tmp_path / "x.png", stage="middle")
    with pytest.raises(CdvizError, match="states"):
        render(world, {"states": []}, tmp_path / "x.png")
    with pytest.raises(CdvizError, match="another world"):
        render(
            world,
            {**plan_dict, "displaced": [{**plan_dict["displaced"][0], "id": "zz"}]},
            tmp_path / "x.png",
        )
    with pytest.raises(CdvizError, match=r"displaced\[0\]"):
        render(world, {**plan_dict, "displaced": [{"id": "c1"}]}, tmp_path / "x.png")


def test_missing_matplotlib_gives_the_install_hint(monkeypatch, world, tmp_path):
    for name in list(sys.modules):
        if name == "matplotlib" or name.startswith("matplotlib."):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` fail
    with pytest.raises(CdvizError, match=r"pip install 'cdviz\[plot\]'"):
        render(world, None, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_unresolved_obstacle_is_hatched_in_the_displaced_panel(world, plan_dict):
    """An obstacle the plan could not clear stays put and is marked, and the title says so."""
    plan = {**plan_dict, "unresolved": [{"id": "b1", "reason": "boxed in"}]}
    fig = figure(world, plan, stage="displaced")
    b1 = world.obstacle("b1")
    hatched = [p for p in fig.axes[0].patches if p.get_hatch()]
    assert len(hatched) == 1
    assert hatched[0].get_xy()[:-1].mean(axis=0) == pytest.approx(b1.pose[:2], abs=1e-6)
    assert "1 unresolved" in fig.get_suptitle()


def test_a_real_plan_renders_and_loads_back_from_json(tmp_path):
    """plan.solve on tutorial, drawn as a Plan and as the Plan JSON it saves: same picture."""
    import dataclasses

    import cdviz.plan as plan_module

    world = load_world("tutorial")

    settings = dataclasses.replace(world.planner, objective="shortest")
    plan = plan_module.solve(world, settings)
    plan_module.save_plan(plan, tmp_path / "plan.json")
    loaded = plan_module.load_plan(tmp_path / "plan.json")
    a = render(world, plan, tmp_path / "a.png", size=(900, 400))
    b = render(world, loaded, tmp_path / "b.png", size=(900, 400))
    assert image.imread(a).shape[:2] == (400, 900)
    assert np.array_equal(image.imread(a), image.imread(b))
    title = figure(world, plan).get_suptitle()
    assert f"{plan.metrics.displaced_count} displaced" in title


def test_wide_worlds_stack_their_panels_and_others_sit_side_by_side(world, plan_dict):
    import dataclasses

    from cdviz.render import STACK_ASPECT, world_aspect

    wide = dataclasses.replace(world, bounds=(0.0, -3.0, 30.0, 3.0))
    assert world_aspect(wide) > STACK_ASPECT >= world_aspect(world)
    top, bottom = figure(wide, plan_dict, size=(1600, 800)).axes
    left, right = figure(world, plan_dict).axes
    assert top.get_position().y0 > bottom.get_position().y1
    assert left.get_position().x1 < right.get_position().x0


def test_removals_are_ghosts_with_a_legend_and_plain_plans_have_neither(world, plan_dict):
    """A displaced entry marked ``removed`` is drawn faded and dashed at its pose (not moved,
    no arrow) with a legend, and the title counts it apart from the pushes; a plan without
    removals draws no ghost and no legend, as before; a removable obstacle has a dotted edge."""
    import copy
    import dataclasses

    from cdviz.geometry import footprint
    from cdviz.render import REMOVED_ALPHA

    fig = figure(world, plan_dict, stage="displaced")
    ax = fig.axes[0]
    assert ax.get_legend() is None
    assert not any(str(p.get_gid()).startswith("removed:") for p in ax.patches)
    data = copy.deepcopy(plan_dict)
    b1 = world.obstacle("b1")
    data["displaced"].append(
        {
            "id": "b1",
            "from": list(b1.pose),
            "to": list(b1.pose),
            "distance": 0.0,
            "rotation": 0.0,
            "removed": True,
        }
    )
    data["metrics"]["displaced_count"] = 2
    fig = figure(world, data, stage="displaced")
    ax = fig.axes[0]
    (ghost,) = [p for p in ax.patches if p.get_gid() == "removed:b1"]
    assert ghost.get_facecolor()[3] == pytest.approx(REMOVED_ALPHA)
    assert REMOVED_ALPHA < 0.3
    assert ghost.get_linestyle() == "--"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["displaced", "removed"]
    assert "1 displaced, 1 removed" in fig._suptitle.get_text()
    p1 = world.obstacle("p1")
    removable = world.replace_obstacle(dataclasses.replace(p1, motion="remove"))
    dotted = [p for p in figure(removable).axes[0].patches if p.get_linestyle() == ":"]
    outline = np.asarray(footprint(p1.shape, p1.pose).exterior.coords)
    assert len(dotted) == 1 and np.allclose(dotted[0].get_xy(), outline)
