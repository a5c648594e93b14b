"""Fuzzing the command line with mutated shipped worlds: no traceback, ever.

Hypothesis mutates the shipped worlds (delete, duplicate, retype and perturb
fields; extreme numbers written as raw JSON literals; hostile Unicode; broken
encodings and truncated text) and runs ``cdviz validate`` and ``cdviz info`` in
this process through :func:`cdviz.cli.main`, with stdout a strict UTF-8 stream
as on a real terminal. Each run must end with exit 0, or exit 2 and one clean
error line naming the file. Solving is too slow for every example, so a fixed
sample of five mutated but valid worlds runs ``cdviz solve`` with a short horizon.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cdviz.cli import main
from cdviz.world import MIN_LIMIT, MIN_SHAPE_SIZE, load_world, world_path

SHIPPED = ("abcd", "abcd-disk", "roomba", "tutorial", "two-rooms", "world19")
DATA = {name: json.loads(world_path(name).read_text("utf-8")) for name in SHIPPED}

EXTREME_LITERALS = (
    "NaN",
    "Infinity",
    "-Infinity",
    "1e999",
    "-0",
    "-0.0",
    "4.9e-324",
    "1e-300",
    "1.7976931348623157e308",
    "-9223372036854775808",
    "18446744073709551616",
    "9" * 5000,
    "1" + "0" * 400,
    "0.1e-1000",
)
"""Numbers written into the JSON text as they are (json.dumps cannot write all of them)."""
OPERATIONS = ("perturb",) * 6 + ("delete", "duplicate", "retype", "extreme", "unicode", "key")
HOSTILE_TEXT = ("\ud800", "\udfff", "\x00", "\u202e", "\ufeff", "\x1b[2J", "\U0001f600", "\n")

json_leaves = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=6),
)
json_values = st.recursive(
    json_leaves,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=6,
)
hostile_strings = st.lists(
    st.one_of(st.sampled_from(HOSTILE_TEXT), st.characters()), max_size=6
).map("".join)


def _nodes(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path into the JSON tree (dict keys and list indices), the root first."""
    found = [path]
    if isinstance(data, dict):
        for key, value in data.items():
            found += _nodes(value, (*path, key))
    elif isinstance(data, list):
        for index, value in enumerate(data):
            found += _nodes(value, (*path, index))
    return found


def _at(data: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        data = data[key]
    return data


def _perturbed(draw: st.DrawFn, value: Any) -> Any:
    """A nearby or edge value of the same JSON type."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        factor = draw(st.sampled_from((-1.0, 0.0, 1e-9, 1e-4, 0.5, 1.0001, 2.0, 1e3, 1e9)))
        return value * factor + draw(st.sampled_from((0.0, 1e-3, -1.0, 100.0)))
    if isinstance(value, str):
        return value[: draw(st.integers(0, len(value)))] + draw(hostile_strings)
    if isinstance(value, list):
        return value[: draw(st.integers(0, len(value)))] + draw(st.lists(json_leaves, max_size=2))
    return value


def _mutate(draw: st.DrawFn, data: Any, literals: list[str]) -> Any:
    """Apply one mutation at a random node; returns the (possibly new) root."""
    nodes = _nodes(data)
    numbers = [p for p in nodes if isinstance(_at(data, p), (int, float))]
    path = draw(st.sampled_from(numbers if numbers and draw(st.booleans()) else nodes))
    # Perturbing numbers keeps most worlds valid enough to reach the geometric checks and info.
    op = draw(st.sampled_from(OPERATIONS))
    if not path:
        return draw(json_values) if op == "retype" else data
    parent, key = _at(data, path[:-1]), path[-1]
    if op == "delete":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, copy.deepcopy(parent[key]))
    elif op == "duplicate":  # another field's value under this name
        parent[key] = copy.deepcopy(parent[draw(st.sampled_from(sorted(parent)))])
    elif op == "retype":
        parent[key] = draw(json_values)
    elif op == "perturb":
        parent[key] = _perturbed(draw, parent[key])
    elif op == "extreme":
        literals.append(draw(st.sampled_from(EXTREME_LITERALS)))
        parent[key] = f"@@{len(literals) - 1}@@"
    elif op == "unicode":
        parent[key] = draw(hostile_strings)
    elif isinstance(parent, dict):  # "key": an unknown or hostile field name
        parent[draw(hostile_strings)] = parent[key]
    return data


@st.composite
def mutated_files(draw: st.DrawFn) -> bytes:
    """The bytes of a shipped world after one to four mutations, maybe badly encoded."""
    data: Any = copy.deepcopy(DATA[draw(st.sampled_from(SHIPPED))])
    literals: list[str] = []
    for _ in range(draw(st.integers(1, 4))):
        data = _mutate(draw, data, literals)
    text = json.dumps(data)  # ensure_ascii: surrogates become "\ud800" escapes
    for index, literal in enumerate(literals):
        text = text.replace(f'"@@{index}@@"', literal)
    form = draw(st.sampled_from(("utf-8",) * 16 + ("utf-16", "utf-8-sig", "cut", "deep")))
    if form == "cut":
        return text[: draw(st.integers(0, len(text)))].encode("utf-8")
    if form == "deep":
        depth = draw(st.integers(20, 3000))
        text = text.replace('"bounds": ', '"bounds": ' + "[" * depth, 1) + "]" * depth
    return text.encode("utf-8" if form in ("deep", "cut") else form)


def _run(argv: list[str]) -> tuple[int, str, str]:
    """Run the CLI in this process; stdout is strict UTF-8 as on a terminal."""
    out = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="strict")
    err = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="backslashreplace")
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)  # any exception escaping here is the failure this file looks for
    texts = []
    for stream in (out, err):
        stream.flush()
        texts.append(stream.buffer.getvalue().decode("utf-8"))  # type: ignore[attr-defined]
    return code, texts[0], texts[1]


def _assert_clean(code: int, out: str, err: str, path: Path) -> None:
    """Exit 0 with no error, or exit 2 with one error line naming the file (no traceback)."""
    assert "Traceback" not in out + err
    assert all(line.isprintable() for line in (out + err).splitlines())  # no escape sequences
    if code == 0:
        assert err == ""
        return
    assert code == 2, (code, err)
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: ") and ": found " in lines[0], lines[0]


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(content=mutated_files())
def test_validate_and_info_never_show_a_traceback(fuzz_dir: Path, content: bytes) -> None:
    """On any mutated world, validate and info exit 0 or 2 with one clean line, and agree."""
    path = fuzz_dir / "mutated.json"
    path.write_bytes(content)
    validated = _run(["validate", str(path)])
    _assert_clean(*validated, path)
    if validated[0] == 0:
        assert validated[1].startswith(f"OK {path}: ")
    informed = _run(["info", str(path)])
    _assert_clean(*informed, path)
    assert informed[0] == validated[0]
    assert informed[2] == validated[2]  # the same error line, or none


def test_hostile_file_and_world_names_print_escaped(tmp_path: Path) -> None:
    """A file name with undecodable bytes and a world name with an escape sequence print escaped."""
    data = copy.deepcopy(DATA["tutorial"])
    data["name"] = "room\x1b[2J\u202e"
    path = tmp_path / os.fsdecode(b"world-\xff.json")  # a lone surrogate in the str path
    path.write_text(json.dumps(data))
    code, out, err = _run(["validate", str(path)])
    assert (code, err) == (0, "")
    assert (
        out
        == f"OK {tmp_path}/world-\\udcff.json: 'room\\x1b[2J\\u202e', 4 obstacles (3 movable, 1 fixed)\n"
    )
    code, out, err = _run(["info", str(path)])
    assert (code, err) == (0, "")
    assert out.splitlines()[0].split() == ["name", "room\\x1b[2J\\u202e"]
    path.write_text("{")
    code, out, err = _run(["validate", str(path)])
    assert code == 2 and err.startswith(f"error: {tmp_path}/world-\\udcff.json: line 1 column 2")


def _edited(name: str, edit: Any) -> dict[str, Any]:
    data = copy.deepcopy(DATA[name])
    edit(data)
    return data


def _tiny_shapes(data: dict[str, Any]) -> None:
    floor = MIN_SHAPE_SIZE
    data["robot"]["shape"] = {"type": "circle", "radius": floor}
    data["obstacles"].append(
        {"id": "speck", "shape": {"type": "box", "size": [floor, floor]}, "pose": [3, 0.1, 0.3]}
    )
    data["obstacles"].append(
        {
            "id": "chip",
            "shape": {"type": "polygon", "vertices": [[0, 0], [2 * floor, 0], [0, 2 * floor]]},
            "pose": [3, -0.1, 0],
        }
    )


def _slowest_robot(data: dict[str, Any]) -> None:
    data["robot"]["limits"] = {"u": MIN_LIMIT, "v": MIN_LIMIT, "w": MIN_LIMIT}


def _hostile_names(data: dict[str, Any]) -> None:
    data["name"] = "\u202eroom \U0001f600 \x1b[2J"
    data["description"] = "tab\there\nnewline \ufeff"
    data["obstacles"][1]["id"] = "ball \u00e9\u0301 \U0001f4a5"


def _extreme_weights(data: dict[str, Any]) -> None:
    data["planner"].update({"M_i": 1e4, "M_x": 0.0, "M_u": 0.0, "M_g": 1e4})
    for obstacle in data["obstacles"]:
        obstacle["weight"] = 1e4


def _long_step(data: dict[str, Any]) -> None:
    data["planner"]["dt"] = 10.0


SOLVE_SAMPLE = {
    "tiny shapes at the floor": _edited("tutorial", _tiny_shapes),
    "slowest robot": _edited("tutorial", _slowest_robot),
    "hostile names": _edited("tutorial", _hostile_names),
    "extreme weights": _edited("abcd-disk", _extreme_weights),
    "ten-second step": _edited("roomba", _long_step),
}


@pytest.mark.parametrize("data", SOLVE_SAMPLE.values(), ids=SOLVE_SAMPLE.keys())
def test_solve_on_mutated_valid_worlds_never_shows_a_traceback(
    tmp_path: Path, data: dict[str, Any]
) -> None:
    """solve on a valid edge-case world ends with exit 0 or 1 and plain error lines, no traceback."""
    path = tmp_path / "edge.json"
    path.write_text(json.dumps(data))
    load_world(path)  # the sample is valid, so solve really runs
    code, out, err = _run(["solve", str(path), "--horizon", "5", "-o", str(tmp_path / "p.json")])
    assert code in (0, 1), err
    assert "Traceback" not in out + err
    # stderr holds one-line errors, and the planner's improvements as they arrive
    assert all(line.startswith(("error: ", "improved: ")) for line in err.splitlines()), err
    # A plan (verified or not) prints its summary; no plan at all (every candidate refused
    # or cut, e.g. a robot at its floor limits with a cold solver cache) says why instead.
    assert "verified" in out or (code == 1 and err.startswith("error: no verified plan")), (
        out,
        err,
    )
