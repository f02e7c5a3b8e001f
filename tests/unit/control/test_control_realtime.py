"""The real-time budget, the skipped repeat of a node calc, the dual shift and the new CSQP settings."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.config.scenario_tables import TaskConfig, ValueGridConfig
from svmpc.control import GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.mpc_controller import shifted_duals
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry
from svmpc.scenarios import Scenario
from svmpc.systems.builtin_systems import builtin_system

START = np.array([-2.0, 0.5, 0.0, 1.0])


def _controller(**settings) -> MpcController:
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Disc((0.0, 0.0), 0.8),))
    scenario = Scenario("realtime", builtin_system("dubins4d"), failure, TaskConfig((3.0, 1.0), 1.0, 0.01),
                        ValueGridConfig((21, 21, 16, 9), 0.5, "low", 1e-3, 0.5, 0.1))
    return MpcController(SystemProblemBuilder(scenario, backend="python"), GoalDistanceCost(goal=(3.0, 1.0)),
                         MpcSettings(horizon=10, **settings))


def test_budget_hits_are_recorded_and_the_plan_is_still_checked():
    controller = _controller(time_budget=1e-6)
    _, record = controller.step(START)
    assert record.budget_hit and controller.budget_hits == 1
    assert record.step_time >= record.solve_time > 0.0
    # the stopped iterate went through the plan check: either applied as feasible or replaced by the fallback
    assert record.used_fallback == (record.constraint_violation > controller.settings.constraint_tolerance)


def test_no_budget_no_hits():
    controller = _controller()
    for _ in range(3):
        _, record = controller.step(START)
    assert controller.budget_hits == 0 and not record.budget_hit


def test_repeated_calc_is_skipped_and_a_new_task_recomputes():
    controller = _controller()
    model = controller.models.running[3]
    data = model.createData()
    x, u = np.array([1.0, -0.5, 0.3, 1.2]), np.array([0.2, -0.4])
    model.calc(data, x, u)
    cost, xnext, g = data.cost, np.array(data.xnext), np.array(data.g)
    data.cost = -1.0  # a skipped calc leaves the data as it is
    model.calc(data, x, u)
    assert data.cost == -1.0
    model.task = GoalDistanceCost(goal=(-3.0, 0.0))
    model.calc(data, x, u)
    assert data.cost != -1.0 and data.cost != cost
    model.task = GoalDistanceCost(goal=(3.0, 1.0))
    model.calc(data, x, u)
    assert data.cost == pytest.approx(cost) and np.allclose(data.xnext, xnext) and np.allclose(data.g, g)


def test_calc_after_calcdiff_elsewhere_recomputes():
    controller = _controller()
    model = controller.models.running[3]
    data = model.createData()
    x, u = np.array([1.0, -0.5, 0.3, 1.2]), np.array([0.2, -0.4])
    model.calc(data, x, u)
    reference = (data.cost, np.array(data.xnext), np.array(data.g))
    model.calcDiff(data, x + 0.1, u)  # rows and buffers now hold another point
    data.cost = -1.0
    model.calc(data, x, u)
    assert data.cost == pytest.approx(reference[0])
    assert np.allclose(data.xnext, reference[1]) and np.allclose(data.g, reference[2])


def test_shifted_duals_move_matching_nodes_only():
    duals = [np.array([1.0]), np.array([2.0, 2.0]), np.array([3.0, 3.0]), np.array([4.0, 4.0]), np.array([5.0])]
    shifted = shifted_duals(duals)
    assert [d.tolist() for d in shifted] == [[1.0], [3.0, 3.0], [4.0, 4.0], [4.0, 4.0], [5.0]]


def test_shifted_dual_warm_start_runs():
    controller = _controller(shift_duals=True)
    for _ in range(3):
        controller.step(START)
    assert len(controller.records) == 3


@pytest.mark.parametrize("field, value", [("time_budget", 0.0), ("rho_update_interval", 0),
                                          ("adaptive_rho_tolerance", 0), ("termination_tolerance", 0.0)])
def test_bad_solver_settings_are_config_errors(field, value):
    with pytest.raises(ConfigError, match=field):
        MpcSettings(**{field: value})
