"""Closed-loop checks against a coarse computed HJ grid value function on the default obstacles."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import coarse_scenario_file
from svmpc.control import ControlSource, GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.safety.scenario_value import compute_value, load_value
from svmpc.safety.value_artifact import save_value_function
from svmpc.scenarios import load_scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant

COARSE_SHAPE = (25, 25, 24, 12)
MARGIN = 0.05  # a coarse grid over-estimates V near obstacles; see docs/control.md


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    return load_scenario(coarse_scenario_file(tmp_path_factory.mktemp("grid-rollout"), shape=COARSE_SHAPE))


@pytest.fixture(scope="module")
def grid_value(scenario, tmp_path_factory):
    """The coarse converged value function, computed once (about 5 s) and cached on disk."""
    path = tmp_path_factory.getbasetemp() / "control-coarse-dubins-value.npz"
    if path.exists():
        return load_value(path, scenario)
    value_function = compute_value(scenario, progress=False)
    save_value_function(value_function, path)
    return value_function


@pytest.fixture(scope="module")
def builder(scenario):
    return SystemProblemBuilder(scenario)


def _controller(scenario, builder, value_function, horizon=10):
    settings = MpcSettings(horizon=horizon, time_step=scenario.task.time_step, value_margin=MARGIN)
    return MpcController(builder, GoalDistanceCost(scenario.task.goal), settings, value_function)


@pytest.mark.parametrize("x0", [(-3.649, 2.215, 0.159, 0.931), (3.133, 4.128, 0.67, 2.188)])
def test_short_horizon_baseline_fails_where_sv_mpc_does_not(scenario, builder, grid_value, x0):
    x0 = np.array(x0)
    assert grid_value.value(x0) > MARGIN
    baseline = run_closed_loop(_controller(scenario, builder, None), scenario_plant(scenario), x0, 200)
    sv_mpc = run_closed_loop(_controller(scenario, builder, grid_value), scenario_plant(scenario), x0, 200)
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
    rollout = run_closed_loop(controller, scenario_plant(scenario), x0, 150)
    sources = [r.source for r in rollout.records]
    assert sources.count(ControlSource.PLAN_TAIL) == controller.settings.horizon - 1
    assert sources[-1] is ControlSource.SAFE_CONTROL
    assert controller.fallback_count == 140
    assert not rollout.failed and rollout.min_margin > 0.0
