"""The first script a user writes: load a scenario, its value, a controller, a step and a rollout."""

import numpy as np
import pytest

import svmpc
from svmpc.errors import ConfigError


def test_the_first_script_runs_on_the_shipped_car(coarse_dubins_path, coarse_dubins_value):
    scenario = svmpc.load_scenario(coarse_dubins_path)
    controller = svmpc.Controller.for_scenario(scenario, coarse_dubins_value)
    x = np.array([-3.0, 0.5, 0.0, 1.0])
    u, record = controller.step(x)
    assert u.shape == (2,) and record.terminal_margin == scenario.mpc.value_margin
    result = svmpc.run_rollout(scenario, coarse_dubins_value, x, steps=20)
    assert len(result.states) == 21 and not result.failed
    baseline = svmpc.Controller.for_scenario(scenario)  # no value: the state-constrained baseline
    assert baseline.step(x)[1].terminal_margin is None


def test_grid_settings_have_defaults_and_are_checked():
    grid = svmpc.ValueGridConfig((31, 31, 24))
    assert (grid.padding, grid.accuracy, grid.tolerance) == (0.5, "low", 1e-3)
    assert svmpc.ValueGridConfig([9, 9]).shape == (9, 9)
    for bad in (dict(shape=(3, 9)), dict(shape=(9, 9), accuracy="ultra"), dict(shape=(9, 9), max_time=-1.0),
                dict(shape=(9, 9), tolerance=float("nan"))):
        with pytest.raises(ConfigError):
            svmpc.ValueGridConfig(**bad)
