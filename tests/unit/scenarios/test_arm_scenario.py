"""The general arm scenario: shipped examples, the paper's iiwa as an ordinary arm file, strict validation."""

from __future__ import annotations

from dataclasses import replace

import textwrap
from pathlib import Path

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.scenarios.arm_scenario import load_arm_scenario, parse_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.scenarios.shipped import load_shipped
from svmpc.systems.fixed_base_arm import FixedBaseArm
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT
EXAMPLES = sorted((ROOT / "examples" / "arms").glob("*.toml"))

MINIMAL = {
    "name": "t",
    "robot": {"name": "ur5", "end_effector": "tool0"},
    "collision": {"mode": "end-effector"},
    "obstacles": [{"type": "sphere", "center": [0.5, 0.0, 0.3], "radius": 0.1}],
    "acceleration": {"lower": [-3.0] * 6, "upper": [3.0] * 6},
    "task": {"goal": [0.3, 0.3, 0.3], "duration": 0.1, "time_step": 0.01, "planning_horizon": 5},
    "initial_states": {"count": 2, "seed": 0, "posture": [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]},
}


def _with(path: str, value: object) -> dict:
    import copy

    data = copy.deepcopy(MINIMAL)
    node = data
    keys = path.split(".")
    for key in keys[:-1]:
        node = node[key]
    if value is None:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_shipped_arm_scenarios_load_and_build(path: Path) -> None:
    scenario = load_arm_scenario(path)
    robot = build_arm(scenario)
    collision = arm_collision(scenario, robot)
    assert robot.nq == scenario.joint_count == len(scenario.initial_states.posture)
    assert collision.pair_distances(np.array(scenario.initial_states.posture)).shape == (
        collision.spheres.size, len(scenario.obstacles))


def test_whole_arm_scenarios_have_many_spheres() -> None:
    panda = load_arm_scenario(ROOT / "examples" / "arms" / "panda_table.toml")
    collision = arm_collision(panda, build_arm(panda))
    assert collision.spheres.size >= 20 and len(panda.obstacles) >= 3


def test_iiwa_example_matches_the_paper_file() -> None:
    """svmpc/config/scenarios/kuka.toml is kuka.toml's arm (rounded limits), braking at the default 0.8 and
    checked with its whole body, of which the paper's end-effector point is one sphere."""
    paper = load_shipped("kuka-paper")
    general = load_arm_scenario(ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml")
    a, b = build_arm(paper), build_arm(general)
    for name in ("q_lower", "q_upper", "v_max", "torque_limits", "reach_radii"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-5)
    assert paper.acceleration_lower == general.acceleration_lower
    # the same task but for the timeout (the paper's 1 s task; the example runs until arrival, at most 5 s)
    # and the cost's route (the paper's straight goal cost; the example's joint route around the cylinder)
    assert replace(paper.task, duration=general.task.duration, route=general.task.route) == general.task
    assert (paper.task.duration, paper.task.route) == (1.0, "none") and general.task.route == "joint"
    assert paper.acceleration_upper == general.acceleration_upper and paper.obstacles == general.obstacles
    assert paper.braking_fraction == 1.0 and general.braking_fraction == 0.8
    rng = np.random.default_rng(0)
    ca, cb = arm_collision(paper, a), arm_collision(general, b)
    assert paper.sphere_mode == "end-effector" and general.sphere_mode == "default"
    assert len(ca.pair_distances(a.q_lower * 0.0)) == 1 < len(cb.pair_distances(b.q_lower * 0.0))
    for _ in range(20):  # the whole body is never farther from the cylinder than the end effector alone
        q = rng.uniform(a.q_lower, a.q_upper)
        assert cb.pair_distances(q).min() <= ca.pair_distances(q).min() + 0.05
    init = paper.initial_states
    np.testing.assert_allclose(init.posture, general.initial_states.posture, atol=1e-12)
    np.testing.assert_allclose(init.posture_jitter, general.initial_states.posture_jitter, atol=1e-12)


def test_paper_scenario_is_a_plain_arm_with_the_checkpoints_hash() -> None:
    """kuka.toml builds an ordinary 6-DoF FixedBaseArm; the shipped learned checkpoint was trained for its hash."""
    import json

    from svmpc.safety.learned.checkpoint import default_checkpoint_path

    kuka = load_shipped("kuka-paper")
    robot = build_arm(kuka)
    assert type(robot) is FixedBaseArm and robot.nq == 6
    assert kuka.braking_fraction == 1.0
    manifest = json.loads((default_checkpoint_path() / "manifest.json").read_text())
    assert manifest["safety_hash"] == kuka.safety_hash()
    example = load_arm_scenario(ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml")
    assert example.safety_hash() != kuka.safety_hash()  # another braking fraction is another value


def test_minimal_scenario_parses() -> None:
    scenario = parse_arm_scenario(MINIMAL)
    assert scenario.robot_name == "ur5" and scenario.joint_count == 6
    assert scenario.braking_fraction == 0.8
    assert scenario.safety_hash() != parse_arm_scenario(_with("acceleration.braking_fraction", 0.7)).safety_hash()


@pytest.mark.parametrize("path, value, message", [
    ("robot.name", "robonaut", "unknown robot"),
    ("robot.urdf", "/nonexistent.urdf", "exactly one of name"),
    ("robot.joints", ["shoulder_pan_joint", "nope"], "not in the URDF"),
    ("robot.end_effector", "no_link", "end_effector"),
    ("obstacles", [{"type": "sphere", "center": [0.5, 0, 0.3], "radius": -0.1}], "radius"),
    ("obstacles", [], "1 to"),
    ("obstacles", None, "at least one"),
    ("obstacles", [{"type": "sphere", "center": [0.3, 0.3, 0.3], "radius": 0.1}], "inside obstacle"),
    ("acceleration.lower", [-3.0] * 5, "expected 6"),
    ("acceleration.upper", [3.0, 3.0, 3.0, 3.0, 3.0, -1.0], "lower < 0 < upper"),
    ("acceleration.braking_fraction", 1.5, "braking_fraction"),
    ("initial_states.posture", [0.0] * 7, "expected 6"),
    ("collision.mode", "all", "mode"),
    ("collision.spheres", [{"link": "wrist_3_link", "radius": -0.1}], "radius"),
    ("task.goal", [float("nan"), 0.0, 0.0], "goal"),
    ("extra", 1, "unknown"),
])
def test_bad_scenarios_are_one_line_config_errors(path: str, value: object, message: str) -> None:
    data = _with(path, value)
    if path == "robot.urdf":
        data["robot"]["name"] = "ur5"
    with pytest.raises(ConfigError, match=message) as info:
        scenario = parse_arm_scenario(data)
        arm_collision(scenario, build_arm(scenario))  # links and frames resolve when the arm is built
    assert "\n" not in str(info.value)


def test_sphere_on_a_link_not_in_the_model_is_rejected() -> None:
    data = _with("collision", {"mode": "listed", "spheres": [{"link": "no_such_link", "radius": 0.05}]})
    scenario = parse_arm_scenario(data)
    with pytest.raises(ConfigError, match="no_such_link"):
        arm_collision(scenario, build_arm(scenario))


def test_unparsable_urdf_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>")
    data = _with("robot", {"urdf": str(bad)})
    with pytest.raises(ConfigError) as info:
        parse_arm_scenario(data)
    assert "\n" not in str(info.value)


def test_cli_bad_arm_scenario_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(textwrap.dedent("""
        name = "x"
        [robot]
        name = "panda"
        [acceleration]
        lower = [-3.0]
        upper = [3.0]
    """))
    from cli_runner import svmpc_in_process

    run = svmpc_in_process("study", "--scenario", bad, cwd=ROOT)
    assert run.returncode == 2, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr


def test_missing_urdf_file_is_one_line() -> None:
    with pytest.raises(ConfigError) as info:
        parse_arm_scenario(_with("robot", {"urdf": "/nonexistent/robot.urdf"}))
    assert "robot.urdf" in str(info.value) or "not found" in str(info.value) or "nonexistent" in str(info.value)
    assert "\n" not in str(info.value)


def test_limits_that_empty_the_braking_set_are_one_line() -> None:
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.studies.arm_trial import initial_states

    data = _with("robot.limits", {"velocity": [0.05] * 6})  # every draw moves faster than the speed limits
    data["initial_states"]["velocity"] = [0.5] * 6
    data["initial_states"]["blocked_path"] = False
    scenario = parse_arm_scenario(data)
    robot = build_arm(scenario)
    with pytest.raises(ConfigError, match="outside the braking set") as info:
        initial_states(scenario, robot, braking_value_function(scenario, robot), 2)
    assert "\n" not in str(info.value)
