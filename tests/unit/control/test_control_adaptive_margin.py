"""SV-MPC demands V_s(x_h) >= min(margin, V_s(x_0)): the margin only where it is attainable, as a
ratchet that never follows V_s down within a rollout."""

import numpy as np

from svmpc.control import GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.system_problem import SystemProblemBuilder


def _controller(scenario, value_function, adaptive=True):
    settings = MpcSettings(horizon=10, time_step=scenario.task.time_step, value_margin=0.1,
                           adaptive_value_margin=adaptive)
    return MpcController(SystemProblemBuilder(scenario), GoalDistanceCost(scenario.task.goal),
                         settings, value_function)


def _state_with_value_between(vf, low, high, seed=0):
    rng = np.random.default_rng(seed)
    lower = np.array([-4.5, -4.5, -np.pi, 0.5])
    upper = np.array([4.5, 4.5, np.pi, 2.5])
    states = rng.uniform(lower, upper, size=(20000, 4))
    values = vf.values_at(states)
    return states[np.argmax((values > low) & (values < high))]


def test_margin_is_the_setting_when_attainable(coarse_dubins_scenario, coarse_dubins_value):
    x = _state_with_value_between(coarse_dubins_value, 0.5, 5.0)
    controller = _controller(coarse_dubins_scenario, coarse_dubins_value)
    _, record = controller.step(x)
    assert record.terminal_margin == 0.1
    row = controller.models.terminal.value_row_index
    assert controller.models.terminal.g_lb[row] == 0.1 * controller.settings.value_scale


def test_margin_is_the_current_value_inside_the_band(coarse_dubins_scenario, coarse_dubins_value):
    x = _state_with_value_between(coarse_dubins_value, 0.01, 0.09)
    level = coarse_dubins_value.value(x)
    controller = _controller(coarse_dubins_scenario, coarse_dubins_value)
    _, record = controller.step(x)
    assert record.terminal_margin == level
    fixed = _controller(coarse_dubins_scenario, coarse_dubins_value, adaptive=False)
    _, record = fixed.step(x)
    assert record.terminal_margin == 0.1


def test_baseline_has_no_terminal_margin(coarse_dubins_scenario, coarse_dubins_value):
    controller = _controller(coarse_dubins_scenario, None)
    _, record = controller.step(np.array([0.0, 3.0, 0.0, 1.0]))
    assert record.terminal_margin is None


def test_the_level_never_follows_the_value_down(coarse_dubins_scenario, coarse_dubins_value):
    high = _state_with_value_between(coarse_dubins_value, 0.06, 0.09)
    low = _state_with_value_between(coarse_dubins_value, 0.01, 0.03)
    controller = _controller(coarse_dubins_scenario, coarse_dubins_value)
    _, first = controller.step(high)
    _, second = controller.step(low)  # the value fell: the demand stays
    assert first.terminal_margin == coarse_dubins_value.value(high)
    assert second.terminal_margin == first.terminal_margin
    controller.reset()  # a new rollout starts the ratchet again
    _, fresh = controller.step(low)
    assert fresh.terminal_margin == coarse_dubins_value.value(low)
