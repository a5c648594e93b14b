"""The cdviz command: help lists the commands, validate and info report worlds and bad files."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from cdviz import cli
from cdviz.world import shipped_worlds

REPO = Path(__file__).resolve().parent.parent
SHIPPED = sorted((REPO / "worlds").glob("*.json"))


def run(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    """Run the real command line in a fresh interpreter."""
    return subprocess.run(
        [sys.executable, "-m", "cdviz", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
        check=False,
    )


def test_help_lists_the_commands() -> None:
    """`cdviz --help` exits 0 and names every subcommand."""
    result = run("--help")
    assert result.returncode == 0
    for command in ("validate", "info"):
        assert command in result.stdout


def test_validate_help_documents_the_caps(capsys: pytest.CaptureFixture[str]) -> None:
    """`cdviz validate --help` states the file-size and obstacle-count caps."""
    from cdviz.world import MAX_FILE_BYTES, MAX_OBSTACLES

    with pytest.raises(SystemExit) as info:
        cli.main(["validate", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert str(MAX_FILE_BYTES) in out and f"{MAX_OBSTACLES} obstacles" in out


def test_console_script_module_runs() -> None:
    """`python -m cdviz.cli` is the same entry point (what the console script calls)."""
    result = subprocess.run(
        [sys.executable, "-m", "cdviz.cli", "validate", "tutorial"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("OK tutorial:")


def test_no_command_is_a_usage_error() -> None:
    """`cdviz` with no command prints usage to stderr and exits 2."""
    result = run()
    assert result.returncode == 2
    assert "usage: cdviz" in result.stderr


def test_validate_every_shipped_world() -> None:
    """`cdviz validate worlds/*.json` exits 0 with exactly one OK line per world and no stderr."""
    result = run("validate", *[str(p.relative_to(REPO)) for p in SHIPPED])
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == len(SHIPPED)
    for line, path in zip(lines, SHIPPED, strict=True):
        assert line.startswith(f"OK worlds/{path.name}: ")
    assert result.stderr == ""


def _corrupt(data: dict[str, Any]) -> tuple[str, str]:
    """Break the first obstacle's shape; returns (field path, value as the error shows it)."""
    k, shape = 0, data["obstacles"][0]["shape"]
    if shape["type"] == "circle":
        shape["radius"] = -1
        return f"obstacles[{k}].shape.radius", "-1"
    if shape["type"] == "box":
        shape["size"] = [-1, 1]
        return f"obstacles[{k}].shape.size[0]", "-1.0"
    shape["vertices"] = shape["vertices"][:2]
    return f"obstacles[{k}].shape.vertices", "'2 vertices'"


def test_corrupted_shipped_world_gets_one_error_line(tmp_path: Path) -> None:
    """A shipped world with a broken shape: exit 2, one stderr line naming file, field, value."""
    data = json.loads((REPO / "worlds" / "tutorial.json").read_text())
    field, shown = _corrupt(data)
    path = tmp_path / "tutorial-corrupt.json"
    path.write_text(json.dumps(data))
    result = run("validate", str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {path}: {field}: found {shown}; ")


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_world_corrupted_fails_validation(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """For each shipped world, a corrupted copy makes main(["validate", copy]) print one error line and return 2."""
    data = json.loads(path.read_text())
    field, shown = _corrupt(data)
    copy = tmp_path / path.name
    copy.write_text(json.dumps(data))
    assert cli.main(["validate", str(copy)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {copy}: {field}: found {shown}; ")


def test_validate_reports_each_file_and_fails_if_any_is_bad(tmp_path: Path) -> None:
    """Good and bad files together: an OK line per good one, an error line per bad one, exit 2."""
    not_json = tmp_path / "not-json.json"
    not_json.write_text("{ this is not json")
    nan = tmp_path / "nan.json"
    data = json.loads((REPO / "worlds" / "tutorial.json").read_text())
    data["robot"]["goal"][0] = "@@"
    nan.write_text(json.dumps(data).replace('"@@"', "NaN"))
    missing = tmp_path / "missing.json"
    result = run("validate", "tutorial", str(not_json), str(nan), str(missing), "tutorial")
    assert result.returncode == 2
    ok_lines = result.stdout.splitlines()
    assert len(ok_lines) == 2 and all(line.startswith("OK tutorial:") for line in ok_lines)
    errors = result.stderr.splitlines()
    assert len(errors) == 3
    assert errors[0].startswith(f"error: {not_json}: line 1 column 3: found ")
    assert errors[1].startswith(f"error: {nan}: robot.goal[0]: found NaN; ")
    assert errors[2].startswith(f"error: {missing}: <file>: found ")
    assert "no such file" in errors[2]


def test_info_prints_the_summary_table() -> None:
    """`cdviz info tutorial` prints one row per summary item, with counts that match the file."""
    result = run("info", "tutorial")
    assert result.returncode == 0, result.stderr
    rows = {}
    for line in result.stdout.splitlines():
        label, _, value = line.partition("  ")
        rows[label.strip()] = value.strip()
    for label in (
        "name",
        "bounds",
        "robot shape",
        "robot model",
        "start",
        "goal",
        "obstacles",
        "shape types",
        "planner",
    ):
        assert label in rows, label
    data = json.loads((REPO / "worlds" / "tutorial.json").read_text())
    obstacles = data["obstacles"]
    movable = [o for o in obstacles if o.get("movable", True)]
    assert rows["name"] == data["name"]
    assert rows["obstacles"].startswith(
        f"{len(obstacles)}: {len(movable)} movable, {len(obstacles) - len(movable)} fixed"
    )
    assert rows["robot model"].startswith(data["robot"].get("model", "omni"))


def test_info_on_a_bad_world_is_one_error_line(tmp_path: Path) -> None:
    """`cdviz info` on an invalid world exits 2 with the same one-line error as validate."""
    path = tmp_path / "bad.json"
    path.write_text('{"format": "cdviz.world", "version": 7}')
    result = run("info", str(path))
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        f"error: {path}: bounds: found '<missing>'; this field is required"
    ]


# --------------------------------------------------------------------------- in process


@pytest.mark.parametrize("name", shipped_worlds())
def test_info_rows_for_every_shipped_world(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """main(["info", name]) returns 0 and prints heavy-obstacle counts that match the world."""
    from cdviz.world import load_world

    assert cli.main(["info", name]) == 0
    out = capsys.readouterr().out
    world = load_world(name)
    heavy = sum(1 for o in world.movable if o.weight > 1)
    assert f"{heavy} heavy" in out
    assert all(len(line) <= 140 for line in out.splitlines())


def test_describe_shape() -> None:
    """Shapes read as a short phrase with units."""
    from cdviz.world import Box, Circle, Polygon

    assert cli.describe_shape(Circle(0.5)) == "circle r=0.5 m"
    assert cli.describe_shape(Box(size=(0.6, 0.4))) == "box 0.6 x 0.4 m"
    square = Polygon(vertices=((0, 0), (1, 0), (1, 1), (0, 1)))
    assert cli.describe_shape(square) == "polygon, 4 vertices, area 1 m^2"


def test_parser_has_one_function_per_command() -> None:
    """build_parser registers validate and info, each dispatching to its _cmd_ function."""
    parser = cli.build_parser()
    assert parser.parse_args(["validate", "a", "b"]).func is cli._cmd_validate
    assert parser.parse_args(["info", "a"]).func is cli._cmd_info


def test_info_lists_each_obstacle_with_its_motion(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`cdviz info` prints one line per obstacle under a header: its motion (remove
    included; 'fixed' for a fixed one, whose motion the planner ignores), its weight and
    its largest displacement ('-' where none applies: fixed, or lifted away)."""
    from cdviz.world import Box, Circle, Obstacle, World, load_world, save_world

    base = load_world("tutorial")
    world = World(
        name="motions",
        bounds=base.bounds,
        robot=base.robot,
        obstacles=(
            Obstacle("crate", Box((0.5, 1.0)), pose=(5.0, 0.5, 0.0), motion="remove", weight=2.0),
            Obstacle("wall", Box((0.4, 1.3)), pose=(5.0, 1.85, 0.0), movable=False),
            Obstacle("ball", Circle(0.4), pose=(3.0, -1.0, 0.0), max_displacement=0.5),
            Obstacle("bar", Box((1.0, 0.3)), pose=(7.0, -1.5, 0.25), motion="translate"),
        ),
    )
    path = tmp_path / "motions.json"
    save_world(world, path)
    assert cli.main(["info", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    summary = {line.partition("  ")[0]: line.partition("  ")[2].strip() for line in lines}
    assert summary["motions"] == "remove 1, rigid 1, translate 1"
    header = next(k for k, line in enumerate(lines) if line.startswith("obstacle  "))
    table = [re.split(r"\s{2,}", line) for line in lines[header:]]
    assert table[0] == ["obstacle", "shape", "pose", "motion", "weight", "max move"]
    assert table[1:] == [
        ["crate", "box 0.5 x 1 m", "(5, 0.5, 0 rad)", "remove", "2", "-"],
        ["wall", "box 0.4 x 1.3 m", "(5, 1.85, 0 rad)", "fixed", "-", "-"],
        ["ball", "circle r=0.4 m", "(3, -1, 0 rad)", "rigid", "1", "0.5 m"],
        ["bar", "box 1 x 0.3 m", "(7, -1.5, 0.25 rad)", "translate", "1", "no limit"],
    ]


def test_every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    """`cdviz COMMAND --help` exits 0 for every registered command and prints its usage
    line and its description ('experiments' forwards --help to its own parser, which
    is told the program name, and whose --out has a default there)."""
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert {"validate", "info", "solve", "serve", "render", "gap"} <= set(commands.choices)
    for name, subparser in commands.choices.items():
        with pytest.raises(SystemExit) as info:
            cli.main([name, "--help"])
        assert info.value.code == 0, name
        out = capsys.readouterr().out
        assert out.startswith(f"usage: cdviz {name} "), (name, out[:80])
        if name == "experiments":
            assert "[--out OUT]" in out and "(default: experiments)" in out
        first_words = " ".join((subparser.description or "").split()[:4])
        assert name == "experiments" or first_words in " ".join(out.split()), name
