"""MPC controller: input checks, task swap, the safety comparison, and the forced-failure fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from svmpc.control import ControlSource, GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.geometry import PlanarFailureGeometry
from svmpc.scenarios.shipped import load_shipped
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.errors import StateError
from test_control_doubles import BrakingValueFunction


@pytest.fixture(scope="module")
def wall_scenario():
    """The default vehicle and arena without obstacles: only the walls can be hit."""
    scenario = load_shipped("dubins")
    walls = PlanarFailureGeometry(scenario.failure.position_axes, scenario.arena, ())
    return dataclasses.replace(scenario, failure=walls)


@pytest.fixture(scope="module")
def builder(wall_scenario):
    return SystemProblemBuilder(wall_scenario)


@pytest.fixture(scope="module")
def braking_value(wall_scenario):
    return BrakingValueFunction(wall_scenario.arena, wall_scenario.system.parameters["max_acceleration"])


def _controller(builder, value_function=None, horizon=10, goal=(4.6, 0.0)):
    return MpcController(builder, GoalDistanceCost(goal), MpcSettings(horizon=horizon), value_function)


@pytest.mark.parametrize(
    "state, message",
    [
        ([0.0, 0.0, np.nan, 1.0], "not finite"),
        ([0.0, 0.0, 0.0, np.inf], "not finite"),
        ([0.0, 0.0, 0.0], "size 4"),
        (np.zeros((4, 1)), "size 4"),
    ],
)
def test_rejects_bad_states(builder, state, message):
    controller = _controller(builder)
    with pytest.raises(StateError, match=message):
        controller.step(state)
    assert controller.records == []


def test_rejects_value_function_of_another_dimension(builder):
    class TwoD:
        state_dim = 2

    with pytest.raises(StateError, match="state_dim"):
        _controller(builder, TwoD())


def test_task_swap_keeps_constraints(builder, braking_value):
    controller = _controller(builder, braking_value)
    bounds = [(m.g_lb.copy(), m.g_ub.copy()) for m in (*controller.models.running, controller.models.terminal)]
    x = np.array([0.0, 0.0, 0.0, 1.0])
    controller.step(x)
    controller.set_task(GoalDistanceCost((-4.0, 0.0)))
    _, record = controller.step(x)
    assert all(m.task.goal == (-4.0, 0.0) for m in (*controller.models.running, controller.models.terminal))
    for (lb, ub), m in zip(bounds, (*controller.models.running, controller.models.terminal)):
        np.testing.assert_array_equal(lb, m.g_lb)
        np.testing.assert_array_equal(ub, m.g_ub)
    assert record.source is ControlSource.SOLVER


def test_step_record_is_complete_and_frozen(builder):
    controller = _controller(builder)
    _, record = controller.step([0.0, 0.0, 0.0, 1.0])
    assert record.step == 0 and record.sqp_iterations >= 1 and record.qp_iterations >= 1
    assert record.solve_time > 0.0 and np.isfinite(record.cost)
    assert record.constraint_violation <= controller.settings.constraint_tolerance
    assert not record.used_fallback
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.cost = 0.0  # type: ignore[misc]


def test_short_horizon_baseline_crashes_where_sv_mpc_stays_safe(wall_scenario, builder, braking_value):
    """At full speed toward a wall the 0.1 s baseline sees the wall too late (braking needs 1.5 m)."""
    plant = scenario_plant(wall_scenario)
    x0 = np.array([0.0, 0.0, 0.0, 3.0])
    baseline = run_closed_loop(_controller(builder), plant, x0, 200)
    sv_mpc = run_closed_loop(_controller(builder, braking_value), plant, x0, 200)
    assert baseline.failed
    assert not sv_mpc.failed and sv_mpc.min_margin >= 0.0


class _FailingSolver:
    """Wraps the real solver and raises from ``solve`` on chosen calls (forced failure)."""

    def __init__(self, solver, fail_from: int):
        self._solver = solver
        self._calls = 0
        self._fail_from = fail_from

    def solve(self, *args):
        self._calls += 1
        if self._calls > self._fail_from:
            raise RuntimeError("forced failure")
        return self._solver.solve(*args)

    def __getattr__(self, name):
        return getattr(self._solver, name)


def test_forced_solver_failure_uses_tail_then_safe_control(wall_scenario, builder, braking_value):
    controller = _controller(builder, braking_value)
    make_solver = controller._new_solver  # reset() rebuilds the solver: wrap every new one
    controller._new_solver = lambda: _FailingSolver(make_solver(), fail_from=5)
    x0 = np.array([2.0, 0.0, 0.0, 3.0])  # 3 m from the wall at full speed: V = 1.5 > 0
    rollout = run_closed_loop(controller, scenario_plant(wall_scenario), x0, 150)
    sources = [r.source for r in rollout.records]
    horizon = controller.settings.horizon
    assert sources[:5] == [ControlSource.SOLVER] * 5
    assert sources[5 : 5 + horizon - 1] == [ControlSource.PLAN_TAIL] * (horizon - 1)
    assert set(sources[5 + horizon - 1 :]) == {ControlSource.SAFE_CONTROL}
    assert rollout.fallback_count == 150 - 5 == controller.fallback_count
    assert all(r.solver_error == "RuntimeError: forced failure" for r in rollout.records[5:])
    assert not rollout.failed and rollout.min_margin >= 0.0
    assert rollout.states[-1, 3] == pytest.approx(0.0, abs=1e-9)  # braked to a stop


def test_non_finite_solution_is_rejected(builder, braking_value):
    controller = _controller(builder, braking_value)
    x = np.array([0.0, 0.0, 0.0, 1.0])
    controller.step(x)
    real = controller.solver

    class _NanSolver(_FailingSolver):
        def solve(self, *args):
            self._solver.solve(*args)
            return False

        @property
        def xs(self):
            return [np.full(4, np.nan)] * (controller.settings.horizon + 1)

    controller.solver = _NanSolver(real, fail_from=0)
    _, record = controller.step(x)
    assert record.source is ControlSource.PLAN_TAIL and record.solver_error == "non-finite solution"


class _PreparingValue(BrakingValueFunction):
    """A value function with the optional hook: records where the fallback says its tail ends."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.prepared: list[np.ndarray] = []

    def prepare_safe_control(self, state):
        self.prepared.append(np.array(state))


def test_the_tail_announces_its_predicted_end_once(wall_scenario):
    """When the tail starts being used, the value function learns the last plan's predicted end state, once."""
    from svmpc.control.fallback import FeasiblePlanFallback

    vf = _PreparingValue(wall_scenario.arena, wall_scenario.system.parameters["max_acceleration"])
    fallback = FeasiblePlanFallback(vf)
    us, xs = np.ones((5, 2)), np.arange(24.0).reshape(6, 4)
    fallback.accept(us, xs)
    for _ in range(4):
        assert fallback.next_control(xs[0])[1] == ControlSource.PLAN_TAIL
    assert fallback.next_control(xs[0])[1] == ControlSource.SAFE_CONTROL
    assert len(vf.prepared) == 1
    np.testing.assert_array_equal(vf.prepared[0], xs[-1])
    fallback.accept(us)  # no predicted states: nothing to announce
    fallback.next_control(xs[0])
    assert len(vf.prepared) == 1
