"""Shipped scenarios: the paper's car is an ordinary planar file, reached by name from every verb."""

from pathlib import Path

import pytest

from svmpc.errors import ConfigError
from svmpc.scenarios import load_scenario
from svmpc.scenarios.shipped import load_shipped, shipped_names, shipped_path


def test_the_paper_car_loads_with_the_papers_settings():
    scenario = load_shipped("dubins")
    assert scenario.system.name == "dubins4d"
    assert scenario.value_grid.shape == (50, 50, 50, 30)
    assert scenario.task.duration == 2.0 and scenario.task.time_step == 0.01 and scenario.task.steps == 200
    assert len(scenario.planar_geometry.obstacles) == 5
    assert scenario.study.trials == 100 and scenario.study.horizons == (10, 20, 40)
    assert scenario.study.reference_horizon == 20


def test_every_study_horizon_is_myopic():
    """Every plan is shorter than the braking distance: the regime where V_s matters."""
    scenario = load_shipped("dubins")
    p = scenario.system.parameters
    braking = (p["max_speed"] ** 2 - p["min_speed"] ** 2) / (2.0 * p["max_acceleration"])
    for horizon in scenario.study.horizons:
        assert p["max_speed"] * horizon * scenario.task.time_step < braking


def test_safety_hash_ignores_goal_and_study_but_not_obstacles(tmp_path):
    scenario = load_shipped("dubins")
    assert scenario.with_goal((1.0, 1.0)).safety_hash() == scenario.safety_hash()
    text = shipped_path("dubins").read_text()
    assert load_scenario(_write(tmp_path, text.replace("trials = 100", "trials = 3"))).safety_hash() == \
        scenario.safety_hash()
    other = load_scenario(_write(tmp_path, text.replace("radius = 1.0", "radius = 1.1")))
    assert other.safety_hash() != scenario.safety_hash()


def _write(folder: Path, text: str) -> Path:
    path = folder / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("old", "new", "message"), [
    ("trials = 100", "trials = 0", "must be >= 1"),
    ("trials = 100", "trials = 1000000", "at most"),
    ("horizons = [10, 20, 40]", "horizons = [10, 10]", "distinct integers"),
    ("horizons = [10, 20, 40]", "horizons = [1]", "distinct integers"),
    ("horizons = [10, 20, 40]", 'horizons = "10,20"', "distinct integers"),
    ("reference_horizon = 20", "reference_horizon = 30", "one of the horizons"),
    ("reference_horizon = 20", "reference_horizn = 20", "unknown field"),
])
def test_a_bad_study_table_is_one_line(tmp_path, old, new, message):
    text = shipped_path("dubins").read_text()
    assert old in text
    with pytest.raises(ConfigError, match=message):
        load_scenario(_write(tmp_path, text.replace(old, new, 1)))


def test_unknown_shipped_name_names_the_choices():
    with pytest.raises(ConfigError, match="choose one of dubins"):
        shipped_path("dubbins")
    assert "dubins" in shipped_names()


def test_the_removed_vehicle_format_is_refused_in_one_line(tmp_path, svmpc_main):
    old = tmp_path / "old.toml"
    old.write_text('name = "old"\n[vehicle]\nmax_speed = 3.0\n')
    status, _, err = svmpc_main(["study", "--scenario", str(old)], tmp_path)
    assert status == 2 and "[vehicle] format is gone" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("verb", ["value", "verify", "run", "study", "compare", "stress", "sweep"])
def test_every_verb_takes_the_shipped_name(tmp_path, svmpc_main, verb):
    status, out, err = svmpc_main([verb, "dubins", "--help"], tmp_path)
    assert status == 0, err
    assert "--scenario" in out


def test_a_name_and_a_file_together_are_refused(tmp_path, svmpc_main):
    status, _, err = svmpc_main(["study", "dubins", "--scenario", str(shipped_path("dubins"))], tmp_path)
    assert status == 2 and "not both" in err


def test_shipped_kuka_arm_file_is_the_paper_scenario():
    """The arm-format kuka.toml holds exactly the paper's iiwa scenario (the old [arm]+[cylinder] file)."""
    from dataclasses import fields

    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.config.toml_fields import shipped_scenario_path
    from svmpc.scenarios.arm_scenario import arm_scenario_from_kuka, load_arm_scenario

    new = load_arm_scenario(shipped_scenario_path("kuka.toml"))
    old = arm_scenario_from_kuka(load_kuka_scenario())
    unused_in_end_effector_mode = {"max_spheres", "padding"}
    differ = {f.name for f in fields(new) if getattr(new, f.name) != getattr(old, f.name)}
    assert differ <= {"name", "robot", "paper", "source", "acceleration_row_scale"} | unused_in_end_effector_mode
    from svmpc.control.arm_problem import ArmRowScaling, acceleration_row_scale
    from svmpc.scenarios.arm_setup import build_arm

    # the old format's rows took the iiwa's figures; kuka.toml names them, so the MPC is the same
    assert acceleration_row_scale(new, build_arm(new)) == acceleration_row_scale(old, build_arm(old)) \
        == tuple(ArmRowScaling().acceleration)
    assert new.sphere_mode == "end-effector"
    for key in ("joints", "locked", "end_effector", "tool_offset", "position_lower", "position_upper",
                "velocity", "torque"):
        assert getattr(new.robot, key) == getattr(old.robot, key), key
    assert new.place_positions()["tray"] == (0.42, -0.52, 0.55)
