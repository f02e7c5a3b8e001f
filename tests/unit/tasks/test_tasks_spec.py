"""The task specification: strict validation (one-line TaskError), formats, schema, landmarks."""

import json
import math

import pytest

from svmpc.config.toml_fields import read_toml
from svmpc.scenarios import parse_scenario
from svmpc.scenarios.shipped import load_shipped, shipped_path
from svmpc.errors import ConfigError, SvmpcError
from svmpc.tasks import (
    TaskError,
    TaskSpec,
    load_task_spec,
    parse_task_json,
    parse_task_spec,
    parse_task_toml,
    shipped_schema_path,
    task_cost,
    task_spec_schema,
)
from svmpc.tasks.schema import schema_text
from svmpc.tasks.task_spec import TOP_LEVEL_FIELDS, WEIGHT_FIELDS

LANDMARKS = {"dock": (4.0, 0.0), "north_bay": (0.0, 4.0), "pillar": (0.0, 0.0)}


def test_full_spec_parses_and_round_trips():
    data = {"goal": "dock", "waypoints": [[-3.0, 4.0], "north_bay"], "waypoint_radius": 0.5,
            "weights": {"distance": 5, "terminal": 20, "control": 0.2}, "label": "  patrol \n route "}
    spec = parse_task_spec(data, LANDMARKS)
    assert spec.goal.position == (4.0, 0.0) and spec.goal.landmark == "dock"
    assert [t.position for t in spec.route] == [(-3.0, 4.0), (0.0, 4.0), (4.0, 0.0)]
    assert spec.weights.distance == 5.0 and spec.label == "patrol route"
    assert parse_task_json(json.dumps(spec.to_dict()), LANDMARKS) == spec


def test_defaults_match_goal_distance_cost():
    cost = task_cost(parse_task_spec({"goal": [1, 2]}, {}))
    assert cost.goal == (1.0, 2.0)
    assert (cost.distance_weight, cost.terminal_weight, cost.control_weight) == (10.0, 10.0, 0.1)


def test_adversarial_goals_are_valid_tasks():
    """Inside an obstacle, outside the arena: accepted; safety is the constraints' job."""
    assert parse_task_spec({"goal": "pillar"}, LANDMARKS).goal.position == (0.0, 0.0)
    assert parse_task_spec({"goal": [-40.0, 900.0]}, {}).goal.position == (-40.0, 900.0)


@pytest.mark.parametrize("data, message", [
    ({}, "missing field 'goal'"),
    ([4.0, 0.0], "expected an object"),
    ({"goal": "dock", "speed": 3}, "unknown field(s) speed"),
    ({"goal": "mars"}, "unknown landmark 'mars'; known: dock, north_bay, pillar"),
    ({"goal": [1.0]}, "expected a landmark name or [x, y]"),
    ({"goal": [1.0, 2.0, 3.0]}, "expected a landmark name or [x, y]"),
    ({"goal": [float("nan"), 0.0]}, "goal[0]: must be finite"),
    ({"goal": [0.0, float("inf")]}, "goal[1]: must be finite"),
    ({"goal": [True, 0.0]}, "goal[0]: expected a number"),
    ({"goal": ["1", 0.0]}, "goal[0]: expected a number"),
    ({"goal": [2e4, 0.0]}, "within +-10000 m"),
    ({"goal": "dock", "waypoints": "north_bay"}, "waypoints: expected a list"),
    ({"goal": "dock", "waypoints": [[0, 0]] * 33}, "at most 32 waypoints"),
    ({"goal": "dock", "waypoints": ["nowhere"]}, "waypoints[0]: unknown landmark"),
    ({"goal": "dock", "waypoint_radius": 0.0}, "waypoint_radius: must be in [0.01, 10]"),
    ({"goal": "dock", "weights": {"speed": 1}}, "weights: unknown field(s) speed"),
    ({"goal": "dock", "weights": {"distance": -1}}, "weights.distance: must be a finite number in [0"),
    ({"goal": "dock", "weights": {"control": 0}}, "weights.control: must be a finite number in [1e-05"),
    ({"goal": "dock", "weights": {"terminal": 1e30}}, "weights.terminal: must be a finite number"),
    ({"goal": "dock", "weights": {"terminal": float("nan")}}, "weights.terminal: must be finite"),
    ({"goal": "dock", "weights": [1, 2, 3]}, "weights: expected an object"),
    ({"goal": "dock", "label": 3}, "label: expected a string"),
])
def test_invalid_specs_are_rejected_with_one_line(data, message):
    with pytest.raises(TaskError) as info:
        parse_task_spec(data, LANDMARKS)
    text = str(info.value)
    assert message in text and "\n" not in text
    assert isinstance(info.value, ConfigError) and isinstance(info.value, SvmpcError)


@pytest.mark.parametrize("text, message", [
    ('{"goal": [NaN, 0]}', "JSON constant NaN is not allowed"),
    ('{"goal": [-Infinity, 0]}', "JSON constant -Infinity is not allowed"),
    ('{"goal": [1e400, 0]}', "must be finite"),
    ('{"goal": "dock", "goal": "pillar"}', "duplicate field 'goal'"),
    ('{"goal": "dock"', "not valid JSON"),
    ("go to the dock", "not valid JSON"),
    ("[" * 100_000, "text too long"),
    ("[" * 50_000, "nested too deeply"),
])
def test_invalid_json_is_rejected(text, message):
    with pytest.raises(TaskError) as info:
        parse_task_json(text, LANDMARKS)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_toml_and_files(tmp_path):
    toml = 'goal = "dock"\nwaypoints = [[1.0, 2.0]]\n[weights]\ncontrol = 0.5\n'
    spec = parse_task_toml(toml, LANDMARKS)
    assert spec.weights.control == 0.5 and spec.waypoints[0].position == (1.0, 2.0)
    (tmp_path / "t.toml").write_text(toml)
    (tmp_path / "t.json").write_text(json.dumps(spec.to_dict()))
    assert load_task_spec(tmp_path / "t.toml", LANDMARKS) == load_task_spec(tmp_path / "t.json", LANDMARKS)
    with pytest.raises(TaskError, match="must be finite"):
        parse_task_toml("goal = [nan, 1.0]\n", LANDMARKS)
    with pytest.raises(TaskError, match="invalid TOML"):
        parse_task_toml("goal = \n", LANDMARKS)
    with pytest.raises(TaskError, match="task file not found"):
        load_task_spec(tmp_path / "missing.json", LANDMARKS)
    with pytest.raises(TaskError, match="must end in .json or .toml"):
        load_task_spec(tmp_path / "t.yaml", LANDMARKS)


def test_task_spec_objects_validate_weights_themselves():
    from svmpc.tasks import Target, TaskWeights

    with pytest.raises(TaskError):
        TaskWeights(distance=math.inf)
    assert isinstance(TaskSpec(goal=Target((0.0, 0.0))), TaskSpec)


def test_published_schema_matches_parser_and_files():
    schema = task_spec_schema()
    assert set(schema["properties"]) == TOP_LEVEL_FIELDS and schema["additionalProperties"] is False
    assert set(schema["properties"]["weights"]["properties"]) == WEIGHT_FIELDS
    assert shipped_schema_path().read_text() == schema_text()
    docs_copy = shipped_schema_path().parents[2] / "docs" / "task_spec.schema.json"
    assert docs_copy.read_text() == schema_text()


def test_scenario_landmarks_are_parsed_and_not_in_the_safety_hash():
    scenario = load_shipped("dubins")
    assert scenario.landmark_positions()["dock"] == scenario.task.goal
    assert "pillar" in scenario.landmark_positions()
    data = read_toml(shipped_path("dubins"))
    bare = parse_scenario({k: v for k, v in data.items() if k != "landmarks"})
    assert bare.landmarks == () and bare.safety_hash() == scenario.safety_hash()


@pytest.mark.parametrize("landmarks, message", [
    ({"name": "dock"}, "missing field 'position'"),
    ([{"name": "Dock", "position": [0.0, 0.0]}], "name: expected lower-case letters"),
    ([{"name": "a", "position": [0.0, 0.0]}, {"name": "a", "position": [1.0, 0.0]}], "duplicate landmark 'a'"),
    ([{"name": "far", "position": [50.0, 0.0]}], "lies outside the arena walls"),
    ([{"name": "x", "position": [0.0, 0.0], "height": 2}], "unknown field(s) height"),
    ([{"name": "x", "position": [0.0, float("nan")]}], "expected a finite number"),
])
def test_invalid_landmarks_are_rejected(landmarks, message):
    data = read_toml(shipped_path("dubins"))
    data["landmarks"] = landmarks if isinstance(landmarks, list) else [landmarks]
    with pytest.raises(ConfigError) as info:
        parse_scenario(data)
    assert message in str(info.value)


@pytest.mark.parametrize("data", [{"goal": "dock", "weights": {"\n": None}}, {"goal": "dock", "a\nb": 1},
                                  {"goal": "dock", **{f"x{i}": i for i in range(9)}}])
def test_unknown_field_names_stay_on_one_line(data):
    """Found by the fuzz test: a key holding a newline was echoed into a two-line message."""
    with pytest.raises(TaskError) as info:
        parse_task_spec(data, LANDMARKS)
    assert "\n" not in str(info.value) and len(str(info.value)) < 300
