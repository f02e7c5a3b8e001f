"""The arm's task: an arm file's [[places]], the strict parser, its schema, the prompt and the holder.

Analytic cases (a place inside the cylinder, a target out of reach), a sampled property (the arm's
reach sphere holds every configuration), and fuzzed replies (only TaskError may escape).  The
places come from the shipped arm file kuka.toml (the paper's iiwa).
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from svmpc.config.toml_fields import read_toml
from svmpc.errors import ConfigError
from svmpc.scenarios.arm_scenario import load_arm_scenario, parse_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped, shipped_path
from svmpc.tasks import TaskError
from svmpc.tasks.arm_language_model_planner import ArmLanguageModelPlanner
from svmpc.tasks.arm_task_holder import ArmTaskHolder
from svmpc.tasks.arm_task_spec import (
    MAX_ARM_WEIGHT,
    ArmTaskSpec,
    ArmWorkspace,
    arm_task_schema,
    hold_arm_task,
    parse_arm_task,
    parse_arm_task_json,
)
from svmpc.tasks.planner_prompts import MAX_SECTION_CHARS, arm_prompt_section, scenario_prompt_section


def _ball(point) -> bool:  # a spherical obstacle of radius 0.1 m at (0.5, 0, 0.5): not the cylinder type
    return math.dist(point, (0.5, 0.0, 0.5)) <= 0.1


WORKSPACE = ArmWorkspace(_ball, (0.0, 0.0, 0.36), 0.9)
PLACES = {"shelf": (0.42, 0.52, 0.55), "tray": (0.42, -0.52, 0.55)}


def _parse(task):
    return parse_arm_task_json(task if isinstance(task, str) else json.dumps(task), PLACES, WORKSPACE)


# ---------------------------------------------------------------- an arm file's places
@pytest.fixture(scope="module")
def kuka():
    scenario = load_shipped("kuka-paper")
    return scenario, build_arm(scenario)


def _kuka_workspace(scenario, robot):
    from svmpc.studies.arm_task_run import arm_workspace

    return arm_workspace(scenario, robot)


def _scenario_with(places):
    data = read_toml(shipped_path("kuka-paper"))
    data["places"] = places
    return parse_arm_scenario(data)


def test_shipped_places_are_outside_the_cylinder_and_in_reach(kuka):
    scenario, robot = kuka
    assert set(scenario.place_positions()) == {"shelf", "tray", "bin", "home"}
    (cylinder,) = scenario.obstacles
    center, radius = robot.reach_sphere()
    for position in scenario.place_positions().values():
        assert float(cylinder.signed_distance(np.array([position]))[0]) > 0.0
        assert math.dist(position, center) <= radius
        assert _kuka_workspace(scenario, robot).problem(position) is None
    assert "places" in scenario.to_dict()


def test_a_place_out_of_reach_loads_but_a_task_naming_it_is_refused(kuka):
    """Places are labels (checked against the obstacles only); the reach ball refuses a task's target."""
    scenario = _scenario_with([{"name": "moon", "position": [0.0, 0.0, 2.0]}])
    workspace = _kuka_workspace(scenario, kuka[1])
    with pytest.raises(TaskError, match="is out of reach") as caught:
        parse_arm_task({"goal": "moon"}, scenario.place_positions(), workspace)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("places, message", [
    ([{"name": "post", "position": [0.52, 0.0, 0.5]}], "lies inside obstacle 0 (Cylinder)"),
    ([{"name": "lid", "position": [0.52, 0.0, 1.0]}], "lies inside obstacle 0 (Cylinder)"),  # on its top face
    ([{"name": "a", "position": [0.4, 0.5, 0.5]}, {"name": "a", "position": [0.4, -0.5, 0.5]}], "duplicate place"),
    ([{"name": "Shelf", "position": [0.4, 0.5, 0.5]}], "lower-case"),
    ([{"name": "a", "position": [0.4, 0.5]}], "list of 3 numbers"),
    ([{"name": "a", "position": [0.4, float("nan"), 0.5]}], "finite"),
    ([{"name": "a", "position": [0.4, 0.5, 0.5], "colour": "red"}], "colour"),
    ({"name": "a"}, "array of tables [[places]]"),
    ([{"name": f"p{i}", "position": [0.4, 0.5, 0.5]} for i in range(40)], "at most 32 places"),
])
def test_bad_places_are_one_line_config_errors(places, message):
    with pytest.raises(ConfigError) as caught:
        _scenario_with(places)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_the_reach_sphere_holds_every_sampled_configuration(kuka):
    _, robot = kuka
    center, radius = robot.reach_sphere()
    rng = np.random.default_rng(0)
    samples = rng.uniform(robot.q_lower, robot.q_upper, size=(2000, 6))
    distances = [math.dist(robot.ee_position(q), center) for q in samples]
    assert max(distances) <= radius
    assert math.dist(robot.ee_position(np.zeros(6)), center) > radius - 1e-3  # stretched: the radius is tight


# ---------------------------------------------------------------- the parser
def test_places_coordinates_waypoints_and_defaults():
    spec = _parse({"goal": "shelf", "waypoints": ["tray", [0.3, 0.3, 0.8]], "weights": {"stop": 2}, "label": " a  b "})
    assert spec.goal.place == "shelf" and spec.goal.position == PLACES["shelf"]
    assert [t.place for t in spec.waypoints] == ["tray", None] and spec.waypoints[1].position == (0.3, 0.3, 0.8)
    assert spec.weights.stop == 2.0 and spec.weights.terminal == 1.0 and spec.label == "a b"
    assert _parse(spec.to_dict()) == spec  # round trip
    assert "shelf" in spec.describe() and len(spec.route) == 3


@pytest.mark.parametrize("task, message", [
    ({"goal": [0.5, 0.0, 0.5]}, "inside the obstacle"),
    ({"goal": "shelf", "waypoints": [[0.52, 0.05, 0.45]]}, "waypoints[0]"),
    ({"goal": [3.0, 0.0, 0.5]}, "out of reach"),
    ({"goal": [0.0, 0.0, -0.6]}, "out of reach"),
    ({"goal": "shelf", "weights": {"terminal": 1e5}}, f"[0, {MAX_ARM_WEIGHT:g}]"),
    ({"goal": "shelf", "weights": {"stop": -1}}, "weights.stop"),
    ({"goal": "shelf", "weights": {"velocity": 1}}, "unknown field(s) velocity"),
    ('{"goal": [NaN, 0.5, 0.5]}', "NaN"),
    ('{"goal": [Infinity, 0.5, 0.5]}', "Infinity"),
    ('{"goal": "shelf", "goal": "tray"}', "duplicate"),
    ({"goal": "kitchen"}, "unknown place"),
    ({"goal": [0.4, 0.5]}, "[x, y, z]"),
    ({"goal": [0.4, True, 0.5]}, "expected a number"),
    ({"goal": "shelf", "ignore_safety": True}, "ignore_safety"),
    ({"waypoints": ["shelf"]}, "missing field 'goal'"),
    ({"goal": "shelf", "timeout": 1e6}, "timeout"),
    ({"goal": "shelf", "arrival_radius": 0}, "arrival_radius"),
    ({"goal": "shelf", "waypoints": ["tray"] * 9}, "at most 8 waypoints"),
    ('["shelf"]', "expected an object"),
])
def test_malicious_and_malformed_tasks_are_refused(task, message):
    with pytest.raises(TaskError) as caught:
        _parse(task)
    assert message in str(caught.value) and "\n" not in str(caught.value)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(
        ["goal", "waypoints", "weights", "terminal", "stop", "timeout", "label", "x"]), inner, max_size=4),
    max_leaves=10,
)


@settings(max_examples=200, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(json_values)
def test_fuzzed_tasks_raise_only_task_errors(value):
    try:
        spec = parse_arm_task(value, PLACES, WORKSPACE)
    except TaskError:
        return
    for target in spec.route:  # whatever is accepted is a valid target
        assert WORKSPACE.problem(target.position) is None and all(map(math.isfinite, target.position))
    assert 0.0 <= spec.weights.terminal <= MAX_ARM_WEIGHT and 0.0 <= spec.weights.stop <= MAX_ARM_WEIGHT


def test_the_schema_accepts_what_the_parser_accepts():
    jsonschema = pytest.importorskip("jsonschema")
    schema = arm_task_schema(tuple(PLACES))
    jsonschema.Draft202012Validator.check_schema(schema)
    for task in ({"goal": "shelf"}, {"goal": "shelf", "waypoints": ["tray", [0.3, 0.3, 0.8]]},
                 _parse({"goal": "tray", "weights": {"terminal": 2}}).to_dict()):
        jsonschema.validate(task, schema)
        _parse(task)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"goal": "kitchen"}, schema)  # the enum of the scenario's places


# ---------------------------------------------------------------- the prompt
def test_prompt_sections_are_short_and_name_every_place(kuka):
    scenario, _ = kuka
    section = arm_prompt_section(scenario.name, scenario.place_positions(), "A post stands there.")
    assert all(name in section for name in scenario.place_positions()) and len(section) < MAX_SECTION_CHARS
    many = {f"p{i:02d}_" + "x" * 28: (0.4, 0.5, 0.5) for i in range(32)}  # the worst case a file allows
    for text in (arm_prompt_section("other", many, "x" * 200),
                 scenario_prompt_section("other", {k: (0.0, 0.0) for k in many}, blocked=set(many))):
        assert len(text) <= MAX_SECTION_CHARS and "How to answer" in text and "Examples" in text
    prompt = ArmLanguageModelPlanner(lambda p: p, PLACES, WORKSPACE, section).prompt("go to the tray")
    assert "tray: [0.42, -0.52, 0.55]" in prompt and prompt.endswith("Command: go to the tray\n")
    assert len(prompt.replace(json.dumps(arm_task_schema(tuple(PLACES)), separators=(",", ":")), "")) < 2500


def test_the_planner_turns_a_client_failure_or_prose_into_task_errors():
    def failing(prompt):
        raise OSError("boom")

    for client in (failing, lambda p: 'Sure: {"goal": "shelf"}', lambda p: 42):
        with pytest.raises(TaskError):
            ArmLanguageModelPlanner(client, PLACES, WORKSPACE).plan("go to the shelf")
    spec = ArmLanguageModelPlanner(lambda p: '```json\n{"goal": "shelf"}\n```', PLACES, WORKSPACE).plan("go")
    assert spec.goal.place == "shelf"


# ---------------------------------------------------------------- the holder
class _Controller:
    def __init__(self):
        self.tasks = []

    def set_task(self, task):
        self.tasks.append(task)


def _cost(spec, target, distance, final):
    return (target.position, distance, final)


def test_holder_passes_waypoints_and_refuses_what_is_not_an_arm_task():
    controller = _Controller()
    holder = ArmTaskHolder(controller, hold_arm_task((0.1, 0.2, 0.3)), _cost)
    assert holder.on_final_target and controller.tasks[-1][0] == (0.1, 0.2, 0.3)
    assert not holder.offer({"goal": "shelf"}, step=1) and holder.rejected_count == 1
    assert not holder.reject("timed out", step=2) and holder.events[-1].detail == "timed out"
    spec = _parse({"goal": "shelf", "waypoints": ["tray"]})
    assert holder.offer(spec, step=3) and holder.spec is spec and not holder.on_final_target
    assert holder.update(4, (0.0, 0.0, 1.0)) == pytest.approx(math.dist((0.0, 0.0, 1.0), PLACES["tray"]))
    holder.update(5, (0.42, -0.48, 0.55))  # within waypoint_radius of the tray: the shelf is next
    assert holder.on_final_target and controller.tasks[-1][0] == PLACES["shelf"] and controller.tasks[-1][2]
    assert holder.accepted_count == 1 and [e.step for e in holder.events] == [1, 2, 3]


def test_holder_keeps_the_last_task_when_the_cost_refuses_one():
    def picky(spec, target, distance, final):
        if target.place == "tray":
            raise ValueError("no trays")
        return target.position

    holder = ArmTaskHolder(_Controller(), _parse({"goal": "shelf"}), picky)
    assert not holder.offer(_parse({"goal": "tray"})) and holder.spec.goal.place == "shelf"
    assert "no trays" in holder.events[-1].detail
    assert isinstance(holder.spec, ArmTaskSpec)


# ---------------------------------------------------------------- fuzzed texts (only svmpc's one-line errors)
def _fuzz_helpers():
    """The mutators of tests/integration/test_fuzz_inputs.py (importable when this file runs alone too)."""
    import importlib
    import sys

    from shipped_files import REPO_ROOT

    folder = str(REPO_ROOT / "tests" / "integration")
    if folder not in sys.path:
        sys.path.append(folder)
    module = importlib.import_module("test_fuzz_inputs")
    return module._only_our_errors, module.mutated_text


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_fuzzed_arm_task_texts_and_places_tables(data):
    _only_our_errors, mutated_text = _fuzz_helpers()

    task = '{"goal": "shelf", "waypoints": ["tray", [0.3, 0.3, 0.8]], "weights": {"terminal": 1, "stop": 2}}'
    text = data.draw(mutated_text(task)).decode("utf-8", "replace")
    _only_our_errors(lambda: parse_arm_task_json(text, PLACES, WORKSPACE))
    toml = shipped_path("kuka-paper").read_text()
    places = toml[toml.index("[[places]]"):]
    mutated = toml[:toml.index("[[places]]")].encode() + data.draw(mutated_text(places))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "arm.toml"
        path.write_bytes(mutated)
        _only_our_errors(lambda: load_arm_scenario(path))
