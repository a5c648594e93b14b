"""World format v1: validation errors name file, field and value; load/save round-trips."""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cdviz import world as W
from cdviz.dynamics import LIMIT_NAMES
from cdviz.errors import CdvizError, WorldError
from cdviz.world import Box, Circle, Obstacle, PlannerSettings, Polygon, Robot, World

SOURCE = "bad-world.json"
WORLDS_DIR = Path(__file__).resolve().parent.parent / "worlds"
SHIPPED = sorted(WORLDS_DIR.glob("*.json"))

Mutation = Callable[[dict[str, Any]], object]


def _set(path: list[Any], value: object) -> Mutation:
    """A mutation that sets data[path[0]][path[1]]... = value."""

    def mutate(data: dict[str, Any]) -> None:
        target: Any = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def _delete(path: list[Any]) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        target: Any = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return mutate


def _rejection(text: str) -> WorldError:
    with pytest.raises(WorldError) as info:
        W.loads_world(text, SOURCE)
    return info.value


def _assert_names(error: WorldError, field: str, shown_value: str, allowed: str) -> None:
    """The one-line message names the file, the field path, the value found and what is allowed."""
    message = str(error)
    assert "\n" not in message
    assert error.source == SOURCE
    assert error.field == field
    assert message.startswith(f"{SOURCE}: {field}: found ")
    assert f"found {shown_value}" in message
    assert allowed in message


# Each case: (error class, mutation of SAMPLE_WORLD, field path, value as shown, allowed text).
CASES: list[tuple[str, Mutation, str, str, str]] = [
    ("wrong format", _set(["format"], "cdviz.map"), "format", "'cdviz.map'", "'cdviz.world'"),
    ("wrong version", _set(["version"], 2), "version", "2", "version 1"),
    ("version is a bool", _set(["version"], True), "version", "True", "version 1"),
    ("missing field", _delete(["robot", "start"]), "robot.start", "'<missing>'", "required"),
    ("missing top field", _delete(["bounds"]), "bounds", "'<missing>'", "required"),
    (
        "unknown field",
        _set(["obstacles", 1, "colour"], "red"),
        "obstacles[1].colour",
        "'colour'",
        "unknown field",
    ),
    (
        "unknown shape field",
        _set(["obstacles", 0, "shape", "size"], [1, 1]),
        "obstacles[0].shape.size",
        "[1, 1]",
        "only 'radius'",
    ),
    (
        "wrong type: string for number",
        _set(["obstacles", 0, "shape", "radius"], "big"),
        "obstacles[0].shape.radius",
        "'big'",
        "expected a number",
    ),
    (
        "wrong type: string for bool",
        _set(["obstacles", 3, "movable"], "no"),
        "obstacles[3].movable",
        "'no'",
        "expected true or false",
    ),
    (
        "wrong type: object for list",
        _set(["obstacles"], {"o1": 1}),
        "obstacles",
        "{'o1': 1}",
        "expected a list",
    ),
    (
        "wrong type: pose length",
        _set(["obstacles", 2, "pose"], [1, 2]),
        "obstacles[2].pose",
        "[1, 2]",
        "list of 3 numbers",
    ),
    (
        "radius zero",
        _set(["obstacles", 0, "shape", "radius"], 0),
        "obstacles[0].shape.radius",
        "0",
        "> 0",
    ),
    (
        "radius negative",
        _set(["obstacles", 0, "shape", "radius"], -0.5),
        "obstacles[0].shape.radius",
        "-0.5",
        "> 0",
    ),
    (
        "box size zero",
        _set(["obstacles", 1, "shape", "size"], [0.8, 0]),
        "obstacles[1].shape.size[1]",
        "0.0",
        "> 0",
    ),
    (
        "polygon with 2 vertices",
        _set(["obstacles", 2, "shape", "vertices"], [[0, 0], [1, 0]]),
        "obstacles[2].shape.vertices",
        "'2 vertices'",
        "3 to 256 vertices",
    ),
    (
        "polygon with zero area",
        _set(["obstacles", 2, "shape", "vertices"], [[0, 0], [1, 1], [2, 2]]),
        "obstacles[2].shape.vertices",
        "[[0, 0], [1, 1], [2, 2]]",
        "non-zero area",
    ),
    (
        "self-intersecting polygon (bow tie)",
        _set(["obstacles", 2, "shape", "vertices"], [[0, 0], [1, 1], [1, 0], [0, 1]]),
        "obstacles[2].shape.vertices",
        "[[0, 0], [1, 1], [1, 0], [0, 1]]",
        "must be simple (Self-intersection",
    ),
    (
        "duplicate ids",
        _set(["obstacles", 2, "id"], "c1"),
        "obstacles[2].id",
        "'c1'",
        "unique (obstacles[0] has it too)",
    ),
    (
        "unknown shape type",
        _set(["obstacles", 1, "shape", "type"], "ellipse"),
        "obstacles[1].shape.type",
        "'ellipse'",
        "allowed values are circle, box, polygon",
    ),
    (
        "unknown model",
        _set(["robot", "model"], "car"),
        "robot.model",
        "'car'",
        "allowed values are omni, dct, unicycle",
    ),
    (
        "unknown motion",
        _set(["obstacles", 0, "motion"], "fly"),
        "obstacles[0].motion",
        "'fly'",
        "allowed values are rigid, translate, rotate, remove",
    ),
    (
        "remove with a max_displacement",
        lambda data: data["obstacles"][0].update(motion="remove", max_displacement=0.5),
        "obstacles[0].max_displacement",
        "0.5",
        'null or absent: an obstacle with motion "remove" is lifted away',
    ),
    (
        "unknown limit for the model",
        _set(["robot", "limits"], {"turn": 1.0}),
        "robot.limits.turn",
        "'turn'",
        "has limits u, v, w",
    ),
    (
        "unknown objective",
        _set(["planner", "objective"], "fastest"),
        "planner.objective",
        "'fastest'",
        "allowed values are mcd, mcr, shortest",
    ),
    ("weight zero", _set(["obstacles", 1, "weight"], 0), "obstacles[1].weight", "0", "> 0"),
    (
        "weight negative",
        _set(["obstacles", 1, "weight"], -2),
        "obstacles[1].weight",
        "-2",
        "> 0",
    ),
    (
        "start outside bounds",
        _set(["robot", "start"], [-1, 0, 0]),
        "robot.start",
        "[-1.0, 0.0, 0.0]",
        "inside bounds",
    ),
    (
        "goal outside bounds",
        _set(["robot", "goal"], [9, 3.5, 0]),
        "robot.goal",
        "[9.0, 3.5, 0.0]",
        "inside bounds",
    ),
    (
        "footprint pokes out of bounds",
        _set(["robot", "goal"], [9.9, 0, 0]),
        "robot.goal",
        "[9.9, 0.0, 0.0]",
        "footprint must lie inside bounds",
    ),
    (
        "start inside a fixed obstacle",
        _set(["robot", "start"], [4, 2, 0]),
        "robot.start",
        "[4.0, 2.0, 0.0]",
        "overlaps fixed obstacle 'wall' (obstacles[3])",
    ),
    (
        "goal inside a fixed obstacle",
        _set(["robot", "goal"], [4.2, 1.2, 0.5]),
        "robot.goal",
        "[4.2, 1.2, 0.5]",
        "overlaps fixed obstacle 'wall'",
    ),
    (
        "empty bounds",
        _set(["bounds"], [0, 0, 0, 5]),
        "bounds",
        "[0, 0, 0, 5]",
        "xmin < xmax",
    ),
    (
        "coordinate past the cap",
        _set(["obstacles", 0, "pose"], [4, 1e5, 0]),
        "obstacles[0].pose[1]",
        "100000.0",
        "|value| <= 10000",
    ),
    (
        "integer too large for a float",
        _set(["obstacles", 0, "shape", "radius"], 10**400),
        "obstacles[0].shape.radius",
        "1000",
        "|value| <= 10000",
    ),
    (
        "horizon not an integer",
        _set(["planner", "horizon"], 2.5),
        "planner.horizon",
        "2.5",
        "integer in [2, 200]",
    ),
    (
        "empty object",
        lambda data: data.clear(),
        "format",
        "'<missing>'",
        "required",
    ),
]


@pytest.mark.parametrize(
    ("mutate", "field", "shown", "allowed"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_corrupted_world_is_rejected_naming_file_field_and_value(
    world_data: dict[str, Any], mutate: Mutation, field: str, shown: str, allowed: str
) -> None:
    """Each kind of corruption of a valid world gets one WorldError naming file, field path, value and rule."""
    mutate(world_data)
    _assert_names(_rejection(json.dumps(world_data)), field, shown, allowed)


def test_not_json_names_line_and_column() -> None:
    """Text that is not JSON is reported with the line and column of the syntax error."""
    error = _rejection('{\n  "format": "cdviz.world",\n  "version" 1\n}')
    _assert_names(error, "line 3 column 13", "\"Expecting ':' delimiter\"", "expected valid JSON")


def test_top_level_array_is_rejected() -> None:
    """A JSON document that is not an object is named as the top level."""
    _assert_names(_rejection("[1, 2]"), "<top level>", "[1, 2]", "expected a JSON object")


def test_undecodable_bytes_are_rejected() -> None:
    """Bytes that are not UTF-8 JSON raise WorldError, not UnicodeDecodeError."""
    with pytest.raises(WorldError) as info:
        W.loads_world(b'{"name": "\xff\xfe\xfa"}', SOURCE)
    assert info.value.source == SOURCE


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_literal_is_rejected_with_its_field(
    world_data: dict[str, Any], literal: str
) -> None:
    """Python's json accepts NaN/Infinity; loads_world rejects them at their field path."""
    world_data["obstacles"][3]["pose"][1] = "@@"
    text = json.dumps(world_data).replace('"@@"', literal)
    assert literal in text and json.loads(text)  # the stdlib really does accept it
    error = _rejection(text)
    _assert_names(error, "obstacles[3].pose[1]", literal, "finite number")


def test_overflowing_number_is_rejected_as_not_finite(world_data: dict[str, Any]) -> None:
    """1e999 decodes to inf in Python; it is rejected at its field path."""
    world_data["planner"]["dt"] = "@@"
    text = json.dumps(world_data).replace('"@@"', "1e999")
    _assert_names(_rejection(text), "planner.dt", "inf", "finite number")


def test_nan_in_python_data_is_rejected(world_data: dict[str, Any]) -> None:
    """parse_world on already-decoded data rejects float('nan') too."""
    world_data["robot"]["start"][2] = math.nan
    with pytest.raises(WorldError) as info:
        W.parse_world(world_data, SOURCE)
    assert info.value.field == "robot.start[2]"
    assert "nan" in str(info.value)


def test_file_past_size_cap_is_rejected(tmp_path: Path, world_data: dict[str, Any]) -> None:
    """A file larger than MAX_FILE_BYTES is refused before it is parsed, naming the file."""
    world_data["description"] = "x" * W.MAX_FILE_BYTES
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(world_data))
    with pytest.raises(WorldError) as info:
        W.load_world(path)
    assert info.value.source == str(path)
    assert f"capped at {W.MAX_FILE_BYTES} bytes" in str(info.value)
    assert str(path.stat().st_size) in str(info.value)
    with pytest.raises(WorldError, match="capped at"):
        W.loads_world(path.read_text(), SOURCE)


def test_obstacle_count_past_cap_is_rejected(world_data: dict[str, Any]) -> None:
    """More than MAX_OBSTACLES obstacles is refused, naming the count and the cap."""
    world_data["obstacles"] = [
        {"id": f"o{k}", "shape": {"type": "circle", "radius": 0.1}, "pose": [5, 0, 0]}
        for k in range(W.MAX_OBSTACLES + 1)
    ]
    error = _rejection(json.dumps(world_data))
    _assert_names(
        error, "obstacles", f"'{W.MAX_OBSTACLES + 1} obstacles'", f"at most {W.MAX_OBSTACLES}"
    )


def test_obstacle_count_at_cap_is_accepted(world_data: dict[str, Any]) -> None:
    """Exactly MAX_OBSTACLES obstacles is still a valid world (the cap is inclusive)."""
    world_data["obstacles"] = [
        {"id": f"o{k}", "shape": {"type": "circle", "radius": 0.01}, "pose": [5, 0, 0]}
        for k in range(W.MAX_OBSTACLES)
    ]
    assert len(W.loads_world(json.dumps(world_data), SOURCE).obstacles) == W.MAX_OBSTACLES


def test_missing_file_and_unknown_name_are_world_errors(tmp_path: Path) -> None:
    """A path that does not exist and an unknown world name raise WorldError listing the shipped worlds."""
    for argument in (str(tmp_path / "nope.json"), "no-such-world"):
        with pytest.raises(WorldError) as info:
            W.load_world(argument)
        assert info.value.source == argument
        assert "tutorial" in str(info.value)


def test_world_error_is_a_cdviz_error_and_pickles(world_data: dict[str, Any]) -> None:
    """WorldError derives from CdvizError and survives pickling (worker processes) intact."""
    assert issubclass(WorldError, CdvizError)
    world_data["version"] = "@@"
    error = _rejection(json.dumps(world_data).replace('"@@"', "NaN"))
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is WorldError and str(copy) == str(error)
    assert (copy.source, copy.field, copy.allowed) == (error.source, error.field, error.allowed)


# --------------------------------------------------------------------------- valid input


def test_defaults_fill_optional_fields(world_data: dict[str, Any]) -> None:
    """Omitted movable, motion, weight, max_displacement, model and planner take the documented defaults."""
    del world_data["planner"]
    del world_data["robot"]["model"]
    del world_data["name"]
    world = W.loads_world(json.dumps(world_data), "some/dir/my-room.json")
    c1 = world.obstacle("c1")
    assert (c1.movable, c1.motion, c1.weight, c1.max_displacement) == (True, "rigid", 1.0, None)
    assert world.robot.model == "omni"
    assert world.planner == PlannerSettings()
    assert world.name == "my-room"
    assert world.obstacle("wall").movable is False


def test_validate_world_checks_in_memory_worlds(world_data: dict[str, Any]) -> None:
    """validate_world applies the file rules to a dataclass world: valid ones pass unchanged."""
    world = W.parse_world(world_data)
    assert W.validate_world(world) == world
    bad = world.replace_obstacle(dataclasses.replace(world.obstacles[1], shape=Circle(radius=-0.5)))
    with pytest.raises(WorldError) as info:
        W.validate_world(bad, "editor")
    assert info.value.source == "editor"
    assert info.value.field == "obstacles[1].shape.radius"
    twin = dataclasses.replace(world.obstacles[1], id=world.obstacles[0].id)
    with pytest.raises(WorldError, match=r"obstacles\[1\]\.id: .*unique"):
        W.validate_world(dataclasses.replace(world, obstacles=(world.obstacles[0], twin)))


def test_disk_robot_may_touch_the_bounds(world_data: dict[str, Any]) -> None:
    """A circular robot tangent to the boundary is inside (the true disk is checked, not its polygon)."""
    world_data["robot"]["shape"] = {"type": "circle", "radius": 0.5}
    world_data["robot"]["start"] = [0.5, -2.5, 1.0]  # touches xmin and ymin
    assert W.loads_world(json.dumps(world_data), SOURCE).robot.start == (0.5, -2.5, 1.0)
    world_data["robot"]["start"] = [0.49, 0.0, 0.0]
    _assert_names(
        _rejection(json.dumps(world_data)), "robot.start", "[0.49, 0.0, 0.0]", "footprint must lie"
    )


def test_clockwise_polygon_is_accepted(world_data: dict[str, Any]) -> None:
    """Vertex order is free: a clockwise polygon is valid and keeps its area."""
    world_data["obstacles"][2]["shape"]["vertices"] = [[0, 0], [0, 1], [1, 1], [1, 0]]
    shape = W.loads_world(json.dumps(world_data), SOURCE).obstacle("p1").shape
    assert isinstance(shape, Polygon)
    assert shape.area == pytest.approx(1.0)


def test_shipped_world_loads_by_name() -> None:
    """'tutorial' resolves to the shipped file and loads the same world as its path."""
    path = W.world_path("tutorial")
    assert path.name == "tutorial.json" and path.is_file()
    assert "tutorial" in W.shipped_worlds()
    by_name = W.load_world("tutorial")
    assert by_name == W.load_world(path)
    assert by_name.name == "tutorial"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_world_validates(path: Path) -> None:
    """Every file in worlds/ is a valid world whose dict form round-trips unchanged."""
    world = W.load_world(path)
    assert W.parse_world(json.loads(W.dumps_world(world)), str(path)) == world


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    """save_world then load_world gives an equal world."""
    world = W.load_world("tutorial")
    W.save_world(world, tmp_path / "copy.json")
    assert W.load_world(tmp_path / "copy.json") == world


def test_worlds_are_hashable() -> None:
    """Equal worlds hash equal (robots with limits too), so they can key caches."""
    a = W.load_world("tutorial")
    b = W.loads_world(W.dumps_world(a), "copy")
    assert hash(a) == hash(b)
    robot = Robot(shape=Circle(0.3), limits={"u": 1.0})
    assert hash(robot) == hash(Robot(shape=Circle(0.3), limits={"u": 1.0}))


# --------------------------------------------------------------------------- round trip

# no subnormals: the reader takes them as 0 (test_subnormal_coordinates_read_as_zero)
finite = st.floats(
    min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False, allow_subnormal=False
)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False, allow_subnormal=False)
size = st.floats(min_value=0.05, max_value=1.0)


def _normal(x: float) -> float:
    """x, or 0 where it is subnormal (as the reader takes it)."""
    return 0.0 if abs(x) < sys.float_info.min else x


@st.composite
def convex_polygons(draw: st.DrawFn) -> Polygon:
    """Convex polygons: sorted angles on a circle of random radii (always simple)."""
    n = draw(st.integers(3, 8))
    angles = sorted(
        draw(st.lists(st.floats(0, 2 * math.pi - 1e-3), min_size=n, max_size=n, unique=True))
    )
    radius = draw(size)
    vertices = tuple((_normal(radius * math.cos(a)), _normal(radius * math.sin(a))) for a in angles)
    shapely_polygon = Polygon(vertices=vertices).body_polygon()
    assume(shapely_polygon.is_valid and shapely_polygon.convex_hull.area > 1e-3)
    return Polygon(vertices=vertices)


shapes = st.one_of(
    st.builds(Circle, radius=size),
    st.builds(Box, size=st.tuples(size, size)),
    convex_polygons(),
)


@st.composite
def worlds(draw: st.DrawFn) -> World:
    """Valid worlds: start and goal at the ends, obstacles (some fixed) in the middle."""
    model = draw(st.sampled_from(W.MODELS))
    limit_keys = draw(st.lists(st.sampled_from(LIMIT_NAMES[model]), unique=True, max_size=3))
    robot_shape = draw(
        st.one_of(
            st.builds(Circle, radius=st.floats(0.05, 0.4)),
            st.builds(Box, size=st.tuples(st.floats(0.05, 0.5), st.floats(0.05, 0.5))),
        )
    )
    robot = Robot(
        shape=robot_shape,
        model=model,
        limits={k: draw(st.floats(0.01, 10.0)) for k in limit_keys},
        start=(draw(st.floats(1.0, 2.0)), draw(st.floats(1.0, 9.0)), draw(angle)),
        goal=(draw(st.floats(18.0, 19.0)), draw(st.floats(1.0, 9.0)), draw(angle)),
    )
    n = draw(st.integers(0, 6))
    obstacles = tuple(
        Obstacle(
            id=f"o{k}-{draw(st.text('abc', max_size=3))}",
            shape=draw(shapes),
            pose=(
                draw(st.floats(5.0, 15.0)),
                draw(st.floats(0.0, 10.0, allow_subnormal=False)),
                draw(angle),
            ),
            movable=draw(st.booleans()),
            motion=motion,
            weight=draw(st.floats(0.01, 100.0)),
            # a removal is not a distance: a bound with motion "remove" is refused
            max_displacement=None
            if motion == "remove"
            else draw(st.none() | st.floats(0.0, 50.0, allow_subnormal=False)),
        )
        for k, motion in enumerate(
            draw(st.lists(st.sampled_from(W.MOTIONS), min_size=n, max_size=n))
        )
    )
    planner = PlannerSettings(
        objective=draw(st.sampled_from(W.OBJECTIVES)),
        horizon=draw(st.integers(2, 200)),
        dt=draw(st.floats(1e-3, 10.0)),
        M_x=draw(st.floats(0.0, 100.0, allow_subnormal=False)),
        M_i=draw(st.floats(0.0, 100.0, allow_subnormal=False)),
        M_u=draw(st.floats(0.0, 100.0, allow_subnormal=False)),
        M_g=draw(st.floats(0.0, 100.0, allow_subnormal=False)),
    )
    return World(
        name=draw(st.text(max_size=10)),
        description=draw(st.text(max_size=20)),
        bounds=(0.0, 0.0, 20.0, 10.0),
        robot=robot,
        obstacles=obstacles,
        planner=planner,
    )


@settings(max_examples=60, deadline=None)
@given(worlds())
def test_world_round_trips_through_json(world: World) -> None:
    """world_to_dict -> JSON text -> parse_world gives back an equal world."""
    text = json.dumps(W.world_to_dict(world))
    assert W.parse_world(json.loads(text), "generated") == world
    assert W.loads_world(W.dumps_world(world), "generated") == world


# --------------------------------------------------------------------------- schema


def test_schema_is_draft_2020_12_and_matches_the_constants() -> None:
    """The shipped schema is JSON whose enums, consts and caps agree with cdviz.world."""
    schema = W.world_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["properties"]["format"]["const"] == W.FORMAT
    assert schema["properties"]["version"]["const"] == W.VERSION
    assert schema["required"] == ["format", "version", "bounds", "robot", "obstacles"]
    defs = schema["$defs"]
    assert tuple(defs["robot"]["properties"]["model"]["enum"]) == W.MODELS
    assert tuple(defs["obstacle"]["properties"]["motion"]["enum"]) == W.MOTIONS
    assert tuple(defs["shape"]["properties"]["type"]["enum"]) == W.SHAPE_TYPES
    assert tuple(defs["planner"]["properties"]["objective"]["enum"]) == W.OBJECTIVES
    assert schema["properties"]["obstacles"]["maxItems"] == W.MAX_OBSTACLES
    assert defs["polygon"]["properties"]["vertices"]["maxItems"] == W.MAX_POLYGON_VERTICES
    assert defs["coordinate"]["maximum"] == W.MAX_COORDINATE
    # The floors and ranges of issue 14 (shapes, limits, settings) agree too.
    assert defs["size"]["minimum"] == W.MIN_SHAPE_SIZE
    assert (defs["limit"]["minimum"], defs["limit"]["maximum"]) == (W.MIN_LIMIT, W.MAX_LIMIT)
    planner = defs["planner"]["properties"]
    assert (planner["dt"]["minimum"], planner["dt"]["maximum"]) == W.DT_RANGE
    assert (planner["horizon"]["minimum"], planner["horizon"]["maximum"]) == W.HORIZON_RANGE
    assert (defs["nonNegative"]["minimum"], defs["nonNegative"]["maximum"]) == (0, W.MAX_WEIGHT)
    # Field lists agree with the dataclasses (every field is in the schema).
    assert set(defs["planner"]["properties"]) == set(PlannerSettings.__dataclass_fields__)
    obstacle_fields = set(Obstacle.__dataclass_fields__)
    assert set(defs["obstacle"]["properties"]) == obstacle_fields
    assert set(defs["robot"]["properties"]) == set(Robot.__dataclass_fields__)


def test_schema_limit_names_match_dynamics() -> None:
    """The schema's per-model limit names are those of cdviz.dynamics.LIMIT_NAMES."""
    found: dict[str, tuple[str, ...]] = {}
    for rule in W.world_schema()["$defs"]["robot"]["allOf"]:
        names = tuple(rule["then"]["properties"]["limits"]["propertyNames"]["enum"])
        condition = json.dumps(rule["if"])
        for model in W.MODELS:
            if f'"const": "{model}"' in condition:
                found[model] = names
    assert found == LIMIT_NAMES


# Cases whose rule the schema can state (the rest are geometric: parse_world only).
SCHEMA_CASES = {
    "wrong format",
    "wrong version",
    "missing field",
    "missing top field",
    "unknown field",
    "unknown shape field",
    "wrong type: string for number",
    "wrong type: string for bool",
    "wrong type: object for list",
    "wrong type: pose length",
    "radius zero",
    "radius negative",
    "box size zero",
    "polygon with 2 vertices",
    "unknown shape type",
    "unknown model",
    "unknown motion",
    "remove with a max_displacement",
    "unknown limit for the model",
    "unknown objective",
    "weight zero",
    "weight negative",
    "coordinate past the cap",
    "integer too large for a float",
    "horizon not an integer",
    "empty object",
}


def _validator() -> Any:
    import jsonschema as jsonschema_module  # the test extra installs it

    schema = W.world_schema()
    jsonschema_module.Draft202012Validator.check_schema(schema)
    return jsonschema_module.Draft202012Validator(schema)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_world_satisfies_schema(path: Path) -> None:
    """Every file in worlds/ validates against the shipped JSON Schema."""
    errors = list(_validator().iter_errors(json.loads(path.read_text())))
    assert errors == []


@pytest.mark.parametrize(
    "mutate",
    [case[1] for case in CASES if case[0] in SCHEMA_CASES],
    ids=[case[0] for case in CASES if case[0] in SCHEMA_CASES],
)
def test_schema_rejects_structural_corruptions(
    world_data: dict[str, Any], mutate: Mutation
) -> None:
    """Corruptions that parse_world rejects for structure are also schema violations."""
    mutate(world_data)
    assert list(_validator().iter_errors(world_data)) != []


@settings(max_examples=30, deadline=None)
@given(worlds())
def test_generated_worlds_satisfy_schema(world: World) -> None:
    """What world_to_dict writes is valid under the schema."""
    assert list(_validator().iter_errors(W.world_to_dict(world))) == []


# --------------------------------------------------------------------------- hardening (issue 14)


def _text_with(world_data: dict[str, Any], literal: str, *path: Any) -> str:
    """The world's JSON text with the value at ``path`` written as the raw ``literal``."""
    _set(list(path), "@@")(world_data)
    return json.dumps(world_data).replace('"@@"', literal)


@pytest.mark.parametrize(
    "path",
    [["name"], ["description"], ["obstacles", 1, "id"]],
    ids=lambda p: ".".join(map(str, p)),
)
def test_lone_surrogate_in_text_is_refused(world_data: dict[str, Any], path: list[Any]) -> None:
    """JSON's "\\ud800" decodes to a lone surrogate that no output can encode: refused at its field."""
    text = _text_with(world_data, '"room \\ud800"', *path)
    field = ".".join(str(p) for p in path).replace(".1.", "[1].")
    error = _rejection(text)
    _assert_names(error, field, "'room \\ud800'", "expected valid Unicode text")
    str(error).encode("utf-8")  # the message itself prints on a UTF-8 terminal


@pytest.mark.parametrize(
    ("path", "shape", "field", "shown"),
    [
        (["obstacles", 1], {"type": "box", "size": [1e-300, 1e-300]}, "size[0]", "1e-300"),
        (["robot"], {"type": "box", "size": [0.4, 1e-200]}, "size[1]", "1e-200"),
        (["obstacles", 0], {"type": "circle", "radius": 5e-4}, "radius", "0.0005"),
        (["robot"], {"type": "circle", "radius": 1e-9}, "radius", "1e-09"),
    ],
    ids=["box 1e-300", "robot box 1e-200", "circle 0.5 mm", "robot disk 1 nm"],
)
def test_shapes_below_the_minimum_size_are_refused(
    world_data: dict[str, Any], path: list[Any], shape: dict[str, Any], field: str, shown: str
) -> None:
    """Radii and box sides under MIN_SHAPE_SIZE (1 mm) are refused, naming the field and the floor."""
    _set([*path, "shape"], shape)(world_data)
    where = f"{path[0]}[{path[1]}]" if len(path) == 2 else path[0]
    error = _rejection(json.dumps(world_data))
    _assert_names(error, f"{where}.shape.{field}", shown, f">= {W.MIN_SHAPE_SIZE:g} m")
    assert W.MIN_SHAPE_SIZE == 1e-3


def test_polygon_thinner_than_the_minimum_size_is_refused(world_data: dict[str, Any]) -> None:
    """A sliver polygon (0.2 mm across, though 1 m long) is refused; one 1 mm across is accepted."""
    _set(["obstacles", 2, "shape", "vertices"], [[0, 0], [1, 0], [0.5, 2e-4]])(world_data)
    error = _rejection(json.dumps(world_data))
    _assert_names(error, "obstacles[2].shape.vertices", "[[0, 0], [1, 0], [0.5, 0.0002]]", "wide")
    assert "0.001 m wide in every direction (it is 0.0002 m" in str(error)
    _set(["obstacles", 2, "shape", "vertices"], [[0, 0], [1, 0], [1, 1.01e-3], [0, 1.01e-3]])(
        world_data
    )
    assert W.loads_world(json.dumps(world_data), SOURCE).obstacle("p1").shape.area > 1e-3


def test_shapes_at_the_minimum_size_are_accepted(world_data: dict[str, Any]) -> None:
    """The floor is inclusive: a 1 mm circle and a 1 mm box are valid."""
    _set(["obstacles", 0, "shape"], {"type": "circle", "radius": 1e-3})(world_data)
    _set(["obstacles", 1, "shape"], {"type": "box", "size": [1e-3, 1e-3]})(world_data)
    world = W.loads_world(json.dumps(world_data), SOURCE)
    assert world.obstacle("c1").shape == Circle(radius=1e-3)
    assert world.obstacle("b1").shape == Box(size=(1e-3, 1e-3))


@pytest.mark.parametrize("depth", [33, 990, 100_000])
def test_deep_nesting_is_refused_before_parsing(world_data: dict[str, Any], depth: int) -> None:
    """Arrays nested past MAX_JSON_DEPTH are refused with their line and column, not RecursionError."""
    text = _text_with(world_data, "[" * depth + "]" * depth, "obstacles", 0, "pose")
    error = _rejection(text)
    # The pose sits 3 deep (top object, obstacles list, obstacle object), so the
    # bracket that goes one level too deep is the pose's (MAX_JSON_DEPTH - 2)-th.
    column = text.index("[" * depth) + W.MAX_JSON_DEPTH - 2
    _assert_names(
        error, f"line 1 column {column}", f"'nesting deeper than {W.MAX_JSON_DEPTH} levels'", "deep"
    )


def test_brackets_inside_strings_do_not_count_as_nesting(world_data: dict[str, Any]) -> None:
    """A description full of brackets (and escaped quotes) is text, not nesting: it loads."""
    world_data["description"] = '\\"[' * 500 + "{" * 500
    assert W.loads_world(json.dumps(world_data), SOURCE).description == world_data["description"]


@pytest.mark.parametrize(
    ("encode", "field", "hint"),
    [
        (lambda t: t.encode("utf-16"), "line 1 column 1", "UTF-16 mark"),
        (lambda t: t.encode("utf-16-be"), "line 1 column 1", "NUL character"),
        (lambda t: t.encode("utf-32"), "line 1 column 1", "UTF-32 mark"),
        (lambda t: t.encode("utf-8-sig"), "line 1 column 1", "UTF-8 byte-order mark"),
        (lambda t: t.replace("A box", "\nA b\xe9x").encode("latin-1"), "line 2 column 4", ""),
    ],
    ids=["utf-16", "utf-16-be without mark", "utf-32", "utf-8 with mark", "latin-1"],
)
def test_files_that_are_not_plain_utf8_are_refused(
    world_data: dict[str, Any], encode: Callable[[str], bytes], field: str, hint: str
) -> None:
    """World files are UTF-8: other encodings and byte-order marks are refused where they start."""
    with pytest.raises(WorldError) as info:
        W.loads_world(encode(json.dumps(world_data)), SOURCE)
    assert info.value.field == field
    assert str(info.value).startswith(f"{SOURCE}: {field}: found ")
    assert "expected UTF-8 text" in str(info.value) and hint in str(info.value)


def test_byte_order_mark_in_text_is_refused(world_data: dict[str, Any]) -> None:
    """Text (not bytes) that starts with U+FEFF is refused too, naming UTF-8."""
    error = _rejection("\ufeff" + json.dumps(world_data))
    assert error.field == "line 1 column 1" and "without a byte-order mark" in str(error)


@pytest.mark.parametrize(
    ("path", "field", "allowed"),
    [
        (["planner", "horizon"], "planner.horizon", "expected an integer in [2, 200]"),
        (["obstacles", 0, "shape", "radius"], "obstacles[0].shape.radius", "|value| <= 10000"),
        (["version"], "version", "this cdviz reads version 1"),
    ],
)
def test_integer_past_the_digit_limit_is_refused_at_its_field(
    world_data: dict[str, Any], path: list[Any], field: str, allowed: str
) -> None:
    """A 5,000-digit integer (past Python's conversion limit) is refused at its field, message whole."""
    error = _rejection(_text_with(world_data, "9" * 5000, *path))
    _assert_names(error, field, "<integer of 5000 digits>", allowed)
    assert str(error).endswith(allowed)


@pytest.mark.parametrize("limit", [1e-160, 0, 9.9e-4, math.nan, 2e4])
def test_robot_limits_outside_the_useful_range_are_refused(
    world_data: dict[str, Any], limit: float
) -> None:
    """Robot limits must lie in [MIN_LIMIT, MAX_LIMIT]: 1e-160 (which stalled the solver) is refused."""
    world_data["robot"]["limits"] = {"w": limit}
    error = _rejection(json.dumps(world_data))
    assert error.field == "robot.limits.w"
    assert f"in [{W.MIN_LIMIT:g}, {W.MAX_LIMIT:g}]" in str(error) and "MIN_LIMIT" in str(error)
    world_data["robot"]["limits"] = {"w": W.MIN_LIMIT}
    assert W.loads_world(json.dumps(world_data), SOURCE).robot.limits == {"w": 1e-3}


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("dt", 1e-300, "expected a number in [0.001, 10] s"),
        ("dt", 11, "expected a number in [0.001, 10] s"),
        ("horizon", 201, "expected an integer in [2, 200]"),
        ("horizon", 1, "expected an integer in [2, 200]"),
        ("M_g", 1e300, "expected a number in [0, 10000]"),
        ("M_i", -1, "expected a number in [0, 10000]"),
    ],
)
def test_planner_settings_outside_their_range_are_refused(
    world_data: dict[str, Any], field: str, value: float, allowed: str
) -> None:
    """The planner block's horizon, dt and weights have stated ranges; values outside are refused."""
    world_data["planner"][field] = value
    _assert_names(_rejection(json.dumps(world_data)), f"planner.{field}", repr(value), allowed)


SETTINGS_CASES: list[tuple[str, object]] = [
    ("horizon", "21"),
    ("horizon", 21.5),
    ("horizon", 1),
    ("horizon", 0),
    ("horizon", True),
    ("horizon", 10_000),
    ("M_i", math.nan),
    ("M_i", -1),
    ("M_g", math.inf),
    ("dt", 0.0),
    ("dt", "0.1"),
    ("objective", "fastest"),
    ("objective", None),
]


@pytest.mark.parametrize(("field", "value"), SETTINGS_CASES)
def test_planner_settings_check_themselves_like_the_file(
    world_data: dict[str, Any], field: str, value: object
) -> None:
    """PlannerSettings(...) refuses what the world file refuses, with the same rule, source <settings>."""
    with pytest.raises(WorldError) as info:
        PlannerSettings(**{field: value})  # type: ignore[arg-type]
    error = info.value
    assert (error.source, error.field) == ("<settings>", field)
    assert str(error).startswith(f"<settings>: {field}: found ")
    world_data["planner"][field] = value
    from_file = _rejection(json.dumps(world_data))
    assert from_file.field == f"planner.{field}"
    assert from_file.allowed == error.allowed


def test_planner_settings_store_integral_values_as_their_types() -> None:
    """horizon=21.0 is stored as the int 21 and dt=1 as the float 1.0 (as the file reader does)."""
    settings = PlannerSettings(horizon=21.0, dt=1)  # type: ignore[arg-type]
    assert settings.horizon == 21 and type(settings.horizon) is int
    assert settings.dt == 1.0 and type(settings.dt) is float
    assert dataclasses.replace(settings, M_i=0.7).horizon == 21
    with pytest.raises(WorldError, match=r"<settings>: horizon: found 0;"):
        dataclasses.replace(settings, horizon=0)


@pytest.mark.parametrize("settings", ["mcd", {"horizon": 21}, 21, None])
def test_check_settings_refuses_what_is_not_planner_settings(settings: object) -> None:
    """check_settings names what it got and how to build PlannerSettings; a real one passes through."""
    with pytest.raises(WorldError) as info:
        W.check_settings(settings)
    assert (info.value.source, info.value.field) == ("<settings>", "settings")
    assert f"not a {type(settings).__name__}" in str(info.value)
    assert "PlannerSettings(" in str(info.value)
    real = PlannerSettings(horizon=11)
    assert W.check_settings(real) is real


def test_error_messages_show_values_that_repr_cannot() -> None:
    """A value nested 100,000 deep or an integer of 5,000 digits still gives a one-line message."""
    deep: list[Any] = []
    for _ in range(100_000):
        deep = [deep]
    for value, shown in ((deep, "<list too deep"), (10**5000, "<integer of about 5001 digits>")):
        message = str(WorldError(SOURCE, "bounds", value, "expected a list of 4 numbers"))
        assert message.startswith(f"{SOURCE}: bounds: found {shown}")
        assert "\n" not in message and message.endswith("expected a list of 4 numbers")


@pytest.mark.parametrize(
    "mutate",
    [
        _set(["obstacles", 1, "shape", "size"], [1e-300, 1e-300]),
        _set(["obstacles", 0, "shape", "radius"], 5e-4),
        _set(["robot", "limits"], {"w": 1e-160}),
        _set(["planner", "dt"], 1e-300),
    ],
    ids=["box 1e-300", "circle 0.5 mm", "limit 1e-160", "dt 1e-300"],
)
def test_schema_states_the_floors(world_data: dict[str, Any], mutate: Mutation) -> None:
    """The schema refuses shapes under 1 mm, limits under 1e-3 and dt under 1 ms, as parse_world does."""
    mutate(world_data)
    assert list(_validator().iter_errors(world_data)) != []
    with pytest.raises(WorldError):
        W.parse_world(world_data, SOURCE)


def test_subnormal_coordinates_read_as_zero():
    """A coordinate of 2.2e-313 (subnormal noise that makes GEOS raise topology errors in a
    solve) is read as 0; ordinary small numbers are kept."""
    import json as _json

    from cdviz.world import load_world as _load
    from cdviz.world import parse_world as _parse
    from cdviz.world import world_to_dict as _to_dict

    data = _to_dict(_load("tutorial"))
    data["obstacles"][0]["pose"] = [2.2e-313 + 4.0, 2.2e-313, 1e-9]
    world = _parse(_json.loads(_json.dumps(data)), "noise.json")
    assert world.obstacles[0].pose == (4.0, 0.0, 1e-9)


def test_with_fixed_holds_exactly_the_named_obstacles_and_leaves_the_world_as_it_was() -> None:
    """``World.with_fixed`` (a planner holding obstacles where they are: the repair
    rounds, the search with only the doors free) makes the named movable obstacles fixed,
    changes nothing else about them or the others, and returns a copy."""
    world = W.load_world("abcd")
    named = {o.id for o in world.movable[:3]}
    held = world.with_fixed(named)
    assert [o.id for o in held.obstacles] == [o.id for o in world.obstacles]
    for before, after in zip(world.obstacles, held.obstacles, strict=True):
        if before.id in named:
            assert before.movable and not after.movable
            assert dataclasses.replace(after, movable=True) == before
        else:
            assert after == before
    assert {o.id for o in world.movable} - {o.id for o in held.movable} == named
    assert all(o.movable for o in world.obstacles if o.id in named)  # the original as it was


def test_only_a_movable_non_circular_rotate_only_obstacle_turns_in_place() -> None:
    """``turns_in_place`` (what the doors-only search frees and what gets turn candidates):
    a movable rotate-only box does; a rotate-only disk (a turn about its centre moves
    nothing), a fixed rotate-only box and a rigid box do not."""
    door = Obstacle("door", Box((1.0, 0.1)), pose=(0.0, 0.0, 0.0), motion="rotate")
    assert door.turns_in_place
    assert not Obstacle("disk", Circle(0.3), pose=(0.0, 0.0, 0.0), motion="rotate").turns_in_place
    assert not dataclasses.replace(door, movable=False).turns_in_place
    assert not dataclasses.replace(door, motion="rigid").turns_in_place
