"""Closed-loop checks against a coarse computed HJ grid value function on the default obstacles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from svmpc.config import load_dubins_scenario
from svmpc.control import ControlSource, DubinsProblemBuilder, GoalDistanceCost, MpcController, MpcSettings
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.dubins_plant import dubins_plant

dubins_value = pytest.importorskip("svmpc.safety.dubins_value")

COARSE_SHAPE = (25, 25, 24, 12)
MARGIN = 0.05  # a coarse grid over-estimates V near obstacles; see docs/control.md


@pytest.fixture(scope="module")
def scenario():
    default = load_dubins_scenario()
    return dataclasses.replace(default, value_grid=dataclasses.replace(default.value_grid, shape=COARSE_SHAPE))


@pytest.fixture(scope="module")
def grid_value(scenario, tmp_path_factory):
    """The coarse converged value function, computed once (about 5 s) and cached on disk."""
    path = tmp_path_factory.getbasetemp() / "control-coarse-dubins-value.npz"
    if path.exists():
        return dubins_value.load_value_function(path, scenario)
    value_function = dubins_value.compute_dubins_value(scenario, progress=False)
    dubins_value.save_value_function(value_function, path)
    return value_function


@pytest.fixture(scope="module")
def builder(scenario):
    return DubinsProblemBuilder.from_scenario(scenario)


def _controller(scenario, builder, value_function, horizon=10):
    settings = MpcSettings(horizon=horizon, time_step=scenario.task.time_step, value_margin=MARGIN)
    return MpcController(builder, GoalDistanceCost(scenario.task.goal), settings, value_function)


@pytest.mark.parametrize("x0", [(-3.649, 2.215, 0.159, 0.931), (3.133, 4.128, 0.67, 2.188)])
def test_short_horizon_baseline_fails_where_sv_mpc_does_not(scenario, builder, grid_value, x0):
    x0 = np.array(x0)
    assert grid_value.value(x0) > MARGIN
    baseline = run_closed_loop(_controller(scenario, builder, None), dubins_plant(builder.car, builder.failure_set, 0.01), x0, 200)
    sv_mpc = run_closed_loop(_controller(scenario, builder, grid_value), dubins_plant(builder.car, builder.failure_set, 0.01), x0, 200)
    assert baseline.failed
    assert not sv_mpc.failed and sv_mpc.min_margin > 0.0


def test_forced_failure_falls_back_to_grid_safe_policy(scenario, builder, grid_value):
    controller = _controller(scenario, builder, grid_value)
    calls = {"n": 0}
    make_solver = controller._new_solver

    class _Solver:
        """Wraps each new solver (reset() rebuilds it); solve raises after 10 calls in all."""

        def __init__(self):
            self._solver = make_solver()

        def __getattr__(self, name):
            return getattr(self._solver, name)

        def solve(self, *args):
            calls["n"] += 1
            if calls["n"] > 10:
                raise RuntimeError("forced failure")
            return self._solver.solve(*args)

    controller._new_solver = _Solver
    x0 = np.array([-3.649, 2.215, 0.159, 0.931])
    rollout = run_closed_loop(controller, dubins_plant(builder.car, builder.failure_set, 0.01), x0, 150)
    sources = [r.source for r in rollout.records]
    assert sources.count(ControlSource.PLAN_TAIL) == controller.settings.horizon - 1
    assert sources[-1] is ControlSource.SAFE_CONTROL
    assert controller.fallback_count == 140
    assert not rollout.failed and rollout.min_margin > 0.0
