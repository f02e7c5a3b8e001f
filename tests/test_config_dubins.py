"""Scenario files: the default is valid and in the myopic regime; bad files fail clearly."""

from pathlib import Path

import pytest

from svmpc.config import default_dubins_scenario_path, load_dubins_scenario
from svmpc.errors import ConfigError


def test_default_scenario_loads_with_paper_settings():
    scenario = load_dubins_scenario()
    assert scenario.value_grid.shape == (50, 50, 50, 30)
    assert scenario.task.duration == 2.0 and scenario.task.time_step == 0.01
    assert scenario.task.steps == 200
    assert len(scenario.obstacles) >= 1


def test_default_scenario_is_myopic_for_every_study_horizon():
    scenario = load_dubins_scenario()
    vehicle, dt = scenario.vehicle, scenario.task.time_step
    for horizon in (10, 20, 40):
        assert vehicle.max_speed * horizon * dt < vehicle.braking_distance


def test_safety_hash_ignores_goal_but_not_obstacles():
    scenario = load_dubins_scenario()
    assert scenario.with_goal((1.0, 1.0)).safety_hash() == scenario.safety_hash()
    text = default_dubins_scenario_path().read_text().replace("radius = 1.0", "radius = 1.1")
    other = _write_and_load(text)
    assert other.safety_hash() != scenario.safety_hash()


_tmp_counter = [0]


def _write_and_load(text: str):
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scenario.toml"
        path.write_text(text)
        return load_dubins_scenario(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("max_speed = 3.0", "max_speed = 3.0\nmax_sped = 2.0", "unknown field"),
        ("radius = 1.0", "radius = -1.0", "must be > 0"),
        ("radius = 1.0", "radius = nan", "must be finite"),
        ("duration = 2.0", "duration = 2.005", "whole number of time steps"),
        ("goal = [4.0, 0.0]", "goal = [9.0, 0.0]", "outside the arena"),
        ("goal = [4.0, 0.0]", "goal = [4.0]", "list of 2 numbers"),
        ("shape = [50, 50, 50, 30]", "shape = [50, 50, 50]", "expected 4 integers"),
        ("min_speed = 0.0", "min_speed = 5.0", "must exceed min_speed"),
        ('accuracy = "low"', 'accuracy = "ultra"', "expected one of"),
        ("[task]", "[tsk]", "unknown field"),
        ("x_max = 5.0", "x_max = -6.0", "x_min < x_max"),
        ("max_turn_rate = 2.5", 'max_turn_rate = "fast"', "expected a number"),
    ],
)
def test_malformed_scenarios_are_rejected_with_a_clear_message(old, new, message):
    text = default_dubins_scenario_path().read_text()
    assert old in text
    with pytest.raises(ConfigError, match=message):
        _write_and_load(text.replace(old, new, 1))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_dubins_scenario(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nmax_speed = 3")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_dubins_scenario(bad)
