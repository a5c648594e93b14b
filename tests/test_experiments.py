"""Experiments: the report says what the JSON says, and trends are judged honestly."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from cdviz import experiments as ex
from cdviz.errors import CdvizError
from cdviz.experiments.runner import held_up_steps, prepare
from cdviz.world import load_world

# Report headers -> metric names, written out here independently of the module's table
# definitions, so a column that prints the wrong number is caught.
METRIC_OF_HEADER = {
    "overlap stage [s]": "overlap_stage_s",
    "total displacement [m]": "total_displacement",
    "displaced": "displaced_count",
    "heavy displaced": "heavy_displaced",
    "light displaced": "light_displaced",
    "path length [m]": "path_length",
    "displacement stage [s]": "displacement_stage_s",
    "verified": "verified",
    "of which build [s]": "overlap_build_s",
    "MPC loop [s]": "overlap_solve_s",
    "MPC steps": "overlap_steps",
    "iterations": "overlap_iterations",
}


def parse_tables(markdown: str) -> dict[str, dict[str, str]]:
    """Every table row of the report, by the experiment key in its first cell: header -> cell."""
    rows: dict[str, dict[str, str]] = {}
    lines = markdown.splitlines()
    for k, line in enumerate(lines[:-1]):
        if not (line.startswith("| experiment |") and lines[k + 1].startswith("|---")):
            continue
        header = [c.strip() for c in line.strip("|").split("|")]
        for body in lines[k + 2 :]:
            if not body.startswith("|"):
                break
            cells = [c.strip() for c in body.strip("|").split("|")]
            key = re.search(r"\(`([^`]+)`\)", cells[0]).group(1)
            assert key not in rows, f"{key} appears in two tables"
            rows[key] = dict(zip(header, cells, strict=True))
    return rows


def expected(record: dict, header: str):
    """The JSON number a report column should show, or None when the column is not a number."""
    if header == "ratio ours/paper":
        return record.get("ratio", {}).get("overlap_stage_s")
    if header == "ratio MPC loop/paper":
        return record.get("ratio", {}).get("overlap_solve_s")
    if header == "wall [s]":
        return record.get("wall_s")
    if header.startswith("paper "):
        return record["paper"].get(METRIC_OF_HEADER[header.removeprefix("paper ")])
    return record.get("ours", {}).get(METRIC_OF_HEADER[header])


def assert_cell_matches(cell: str, value, where: str) -> None:
    """A printed number equals the JSON value to the digits it shows."""
    if value is None:
        assert cell == "—", where
    elif isinstance(value, bool):
        assert cell == ("yes" if value else "no"), where
    else:
        decimals = len(cell.split(".")[1]) if "." in cell else 0
        assert abs(float(cell) - value) <= 0.5 * 10**-decimals + 1e-12, (where, cell, value)


def assert_report_matches_json(report: str, results: dict) -> int:
    rows = parse_tables(report)
    assert set(rows) == {r["key"] for r in results["experiments"]}
    checked = 0
    for record in results["experiments"]:
        for header, cell in rows[record["key"]].items():
            if header in ("experiment", "settings"):
                continue
            assert_cell_matches(cell, expected(record, header), f"{record['key']} / {header}")
            checked += 1
    return checked


def _record(key, group, paper, ours, wall=1.0, verified=True):
    exp = {e.key: e for e in ex.FULL}[key]
    ratio = {k: ours[k] / v for k, v in paper.items() if k.endswith("_s") and k in ours and v > 0}
    if "overlap_solve_s" in ours and paper.get("overlap_stage_s"):
        ratio["overlap_solve_s"] = ours["overlap_solve_s"] / paper["overlap_stage_s"]
    return {
        "key": key,
        "group": group,
        "world": exp.world,
        "label": exp.label,
        "weights": exp.weights,
        "paper": dict(paper),
        "status": "ok" if verified else "unverified",
        "error": "",
        "settings": {"objective": "mcr", "horizon": 10, "M_x": 0.5, "M_i": 0.5},
        "ours": {"verified": verified, "problems": [], "displaced_ids": [], **ours},
        "ratio": ratio,
        "wall_s": wall,
    }


def _results(records):
    return {
        "quick": False,
        "created": "2026-01-01T00:00:00+00:00",
        "elapsed_s": 1.0,
        "machine": ex.machine_info(),
        "experiments": records,
        "checks": ex.trend_checks(records),
    }


def test_report_numbers_and_ratios_match_the_records():
    """Without a solver: hand-made Table 2 records print as themselves, ratios ours/paper."""
    records = [
        _record(
            "t2_shortest",
            "table2",
            {"overlap_stage_s": 3.69, "displaced_count": 13},
            {"overlap_stage_s": 0.4567, "displaced_count": 11, "total_displacement": 12.345},
        ),
        _record(
            "t2_L10_Mi0.5",
            "table2",
            {"overlap_stage_s": 6.87, "displaced_count": 12},
            {
                "overlap_stage_s": 1.234,
                "overlap_build_s": 0.8,
                "overlap_solve_s": 0.4,
                "displaced_count": 9,
                "total_displacement": 15.5,
            },
        ),
    ]
    report = ex.report_markdown(_results(records))
    assert assert_report_matches_json(report, _results(records)) >= 2 * 12
    row = parse_tables(report)["t2_shortest"]
    assert float(row["ratio ours/paper"]) == pytest.approx(0.4567 / 3.69, abs=1e-3)
    assert row["paper overlap stage [s]"] == "3.69"
    row = parse_tables(report)["t2_L10_Mi0.5"]
    assert float(row["ratio MPC loop/paper"]) == pytest.approx(0.4 / 6.87, abs=1e-3)
    # The headline's count ratio: 9 / 11 against the paper's 12 / 13.
    assert "displaced count / shortest path's: 0.818 (paper: 0.923)" in report


def test_a_trend_against_the_paper_is_reported_as_such():
    """MCR touching more obstacles than the shortest path must be called out, with a reason."""
    records = [
        _record("t2_shortest", "table2", {}, {"displaced_count": 10}),
        _record("t2_L10_Mi0.5", "table2", {}, {"displaced_count": 12}),
        _record("t2_L10_Mi0.9", "table2", {}, {"displaced_count": 8}),
    ]
    checks = {c["statement"]: c for c in ex.trend_checks(records)}
    fewer = next(c for s, c in checks.items() if s.startswith("every MCR row"))
    monotone = next(c for s, c in checks.items() if s.startswith("a larger M_i in MCR"))
    assert fewer["holds"] is False and fewer["why_not"]
    assert monotone["holds"] is True
    report = ex.report_markdown(_results(records))
    assert "goes the other way here" in report
    assert "**agrees** with the paper" in report


def test_an_unverified_row_is_not_judged_and_the_headline_says_so():
    """A stalled run's small count is no solution: no verdict, and the headline warns."""
    records = [
        _record("t2_shortest", "table2", {}, {"displaced_count": 10}),
        _record("t2_L10_Mi0.5", "table2", {}, {"displaced_count": 2}, verified=False),
        _record("t2_L10_Mi0.9", "table2", {}, {"displaced_count": 8}),
    ]
    checks = ex.trend_checks(records)
    assert checks and all(not c["judged"] for c in checks)
    assert all(c["unverified"] == ["t2_L10_Mi0.5"] for c in checks)
    report = ex.report_markdown(_results(records))
    assert "**not judged**" in report
    assert "goes the other way here" not in report
    assert "Not a solution: `t2_L10_Mi0.5` unverified" in report
    assert "Verified plans: 2 of 3 rows" in report


def test_rewrite_report_recomputes_verdicts_from_results_json(tmp_path):
    """--report-only re-judges the trends from results.json without solving anything."""
    records = [
        _record("disk_mcd", "disk", {}, {"displaced_count": 5, "total_displacement": 9.0}),
        _record("disk_mcr", "disk", {}, {"displaced_count": 3, "total_displacement": 4.0}),
    ]
    results = {**_results(records), "format": ex.FORMAT, "checks": []}
    (tmp_path / "results.json").write_text(json.dumps(results))
    assert ex.main(["--out", str(tmp_path), "--report-only"]) == 0
    rewritten = json.loads((tmp_path / "results.json").read_text())
    holds = [c["holds"] for c in rewritten["checks"]]
    assert holds == [False, True]  # MCD displaced more than MCR; MCR moved fewer
    assert "goes the other way here" in (tmp_path / "report.md").read_text()
    with pytest.raises(CdvizError, match="results.json"):
        ex.rewrite_report(tmp_path / "nothing-here")


def test_a_failed_row_is_shown_not_hidden(tmp_path):
    """A world that is not there gives a row marked 'missing world', and no trend verdict."""
    results = ex.run_experiments(
        tmp_path,
        worlds_dir=tmp_path / "no-worlds",
        experiments=[e for e in ex.FULL if e.group == "disk"],
    )
    rows = len([e for e in ex.FULL if e.group == "disk"])
    assert [r["status"] for r in results["experiments"]] == ["missing world"] * rows
    report = (tmp_path / "report.md").read_text()
    assert report.count("**missing world**") == rows
    assert all(c["holds"] is None for c in results["checks"])
    assert "not checked" in report


def test_prepare_replaces_settings_and_can_equalise_weights():
    world = load_world("tutorial")
    heavy = dataclasses.replace(
        world, obstacles=tuple(dataclasses.replace(o, weight=10.0) for o in world.obstacles)
    )
    exp = ex.Experiment("k", "quick", "tutorial", "x", {"horizon": 7, "M_i": 0.9}, "equal")
    prepared, settings = prepare(heavy, exp)
    assert (settings.horizon, settings.M_i, settings.M_x) == (7, 0.9, world.planner.M_x)
    assert {o.weight for o in prepared.obstacles} == {1.0}
    with pytest.raises(CdvizError, match="M_q"):
        prepare(world, ex.Experiment("k", "quick", "tutorial", "x", {"M_q": 1}))


def test_every_paper_row_has_a_table_and_paper_numbers():
    assert len({e.key for e in ex.FULL}) == len(ex.FULL)
    for e in ex.FULL:
        assert e.group in ex.COLUMNS
        assert e.paper, e.key
    # The paper's Table 1 and 2 numbers, copied.
    t1 = {e.label: e.paper for e in ex.FULL if e.group == "table1"}
    assert t1["L=21, M_i=0.7"] == {"overlap_stage_s": 13.38, "total_displacement": 17.72}
    t2 = {e.label: e.paper for e in ex.FULL if e.group == "table2"}
    assert t2["L=10, M_i=0.9"] == {"overlap_stage_s": 6.91, "displaced_count": 9}


def test_machine_info_names_the_machine():
    info = ex.machine_info()
    assert info["cores"] >= 1
    assert info["cpu"]
    assert info["python"].count(".") == 2
    assert info["casadi"] != "not installed"


def test_quick_run_end_to_end_writes_a_consistent_report(tmp_path):
    """The real solver on tutorial: report.md, results.json and figures, all in agreement."""
    from matplotlib.image import imread

    assert ex.main(["--out", str(tmp_path), "--quick"]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["quick"] is True
    assert [r["key"] for r in results["experiments"]] == ["quick_shortest", "quick_mcd"]
    report = (tmp_path / "report.md").read_text()
    assert assert_report_matches_json(report, results) >= 2 * 7
    assert "reconstructions" in report
    assert results["machine"]["cpu"] in report
    for record in results["experiments"]:
        assert record["status"] == "ok", record
        figure = tmp_path / record["figure"]
        assert f"]({record['figure']})" in report
        assert imread(figure).shape[1] == ex.FIGURE_WIDTH
        plan = json.loads((tmp_path / record["plan"]).read_text())
        assert plan["metrics"]["total_displacement"] == record["ours"]["total_displacement"]
    assert Path(tmp_path / "plans").is_dir()


def test_a_solver_crash_fails_its_row_and_the_run_goes_on(tmp_path):
    def crash(world, settings):
        raise RuntimeError(f"boom on {world.name} with {settings.objective}")

    results = ex.run_experiments(tmp_path, quick=True, solve=crash)
    assert [r["status"] for r in results["experiments"]] == ["solve failed"] * 2
    assert results["experiments"][1]["error"] == "RuntimeError: boom on tutorial with mcd"
    report = (tmp_path / "report.md").read_text()
    assert report.count("**solve failed**") == 2
    assert "boom on tutorial with shortest" in report


def test_held_up_steps_counts_the_steps_where_the_robot_barely_moved():
    states = [[0.1 * k, 0.0, 0.0] for k in range(10)]
    paused = states[:5] + [[0.4 + 0.001 * k, 0.0, 0.0] for k in range(1, 4)] + states[5:]
    assert held_up_steps(states) == 0
    assert held_up_steps(paused) == 3
    assert held_up_steps([[0.0, 0.0, 0.0]]) == 0


def test_reasons_built_from_numbers_quote_them():
    """The abcd-disk reason names both path lengths and counts from the rows."""
    records = [
        _record(
            "disk_mcd",
            "disk",
            {},
            {"displaced_count": 19, "total_displacement": 14.7, "path_length": 28.18},
        ),
        _record(
            "disk_mcr",
            "disk",
            {},
            {"displaced_count": 7, "total_displacement": 11.8, "path_length": 29.7},
        ),
    ]
    reason = ex.trend_checks(records)[0]["why_not"]
    assert "28.18 m and touches 19 obstacles" in reason
    assert "29.70 m and 7" in reason


def _stub_solver(times, targets):
    """A stand-in planner for the bookkeeping tests: fixed plans, given times and targets."""
    calls = iter(zip(times, targets, strict=True))

    def solve(world, settings):
        loop_s, to = next(calls)
        return {
            "states": [list(world.robot.start), list(world.robot.goal)],
            "displaced": [{"id": "ball", "from": [5.0, 0.6, 0.0], "to": to, "distance": 1.0}],
            "metrics": {"overlap_stage_s": 5.0, "overlap_solve_s": loop_s, "displaced_count": 1},
            "verified": True,
        }

    return solve


def test_repeats_take_the_median_loop_time_and_check_the_plans_agree(tmp_path):
    same = [[5.0, 1.6, 0.0]] * 3
    results = ex.run_experiments(
        tmp_path,
        experiments=ex.QUICK[:1],
        solve=_stub_solver([3.0, 1.0, 2.0], same),
        repeats=3,
        figures=False,
    )
    ours = results["experiments"][0]["ours"]
    assert ours["overlap_solve_s_runs"] == [3.0, 1.0, 2.0]
    assert ours["overlap_solve_s"] == 2.0
    assert ours["overlap_stage_s"] == 5.0  # the first solve's, build included
    assert ours["repeats_agree"] is True
    assert (
        "solved 3 time(s); the plans agree between repeats: yes"
        in (tmp_path / "report.md").read_text()
    )

    moved = [[5.0, 1.6, 0.0], [5.0, 1.6, 0.0], [5.0, -1.6, 0.0]]
    results = ex.run_experiments(
        tmp_path,
        experiments=ex.QUICK[:1],
        solve=_stub_solver([1.0, 1.0, 1.0], moved),
        repeats=3,
        figures=False,
    )
    assert results["experiments"][0]["ours"]["repeats_agree"] is False
    assert "they differ for `quick_shortest`" in (tmp_path / "report.md").read_text()


def test_plain_mpc_rows_ask_the_solver_for_the_papers_plain_mpc(tmp_path):
    """Every MCR row has a twin run with seed="off"; only the twins pass a seed."""
    plain = [e for e in ex.FULL if e.key.endswith("_plain")]
    assert plain and all(e.seed == "off" and e.settings["objective"] == "mcr" for e in plain)
    assert {e.key.removesuffix("_plain") for e in plain} <= {e.key for e in ex.FULL}
    seen = []

    def solve(world, settings, **kwargs):
        seen.append(kwargs)
        raise RuntimeError("stop here")

    twins = [e for e in ex.FULL if e.key in ("disk_mcr", "disk_mcr_plain")]
    ex.run_experiments(tmp_path, experiments=twins, solve=solve, figures=False, repeats=1)
    assert seen == [{}, {"seed": "off"}]
    assert "seed=off" in (tmp_path / "report.md").read_text()


def test_trends_are_judged_again_on_the_plain_mpc_twins():
    """The default rows may agree while the paper's plain MPC goes the other way: both said."""
    records = [
        _record("rooms_weighted", "weights", {}, {"heavy_displaced": 0, "held_up_steps": 0}),
        _record("rooms_weighted_plain", "weights", {}, {"heavy_displaced": 1, "held_up_steps": 4}),
    ]
    checks = {c["statement"].split(":")[0]: c for c in ex.trend_checks(records)}
    assert checks["two-rooms, heavy ones weighted 10"]["holds"] is True
    plain = checks["plain MPC"]
    assert plain["holds"] is False and plain["keys"] == ["rooms_weighted_plain"]
    assert "held up for 4 MPC steps" in plain["why_not"]
