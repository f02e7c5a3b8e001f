"""The goal cost's stop-at-goal term: exact gradient, PSD Hessian, and its braking profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svmpc.config.scenario_tables import TaskConfig, ValueGridConfig
from svmpc.control import GoalDistanceCost
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry
from svmpc.scenarios import Scenario
from svmpc.systems.builtin_systems import builtin_system

from derivative_checks import check_gradient

GOAL = (1.0, 0.5)
STEP = 1e-6


def _scenario(name: str) -> Scenario:
    system = builtin_system(name)
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Disc((-2.0, -2.0), 0.5),))
    grid = ValueGridConfig((9,) * system.state_dim, 0.5, "low", 1e-3, 0.5, 0.1)
    return Scenario(f"stop-{name}", system, failure, TaskConfig(GOAL, 1.0, 0.01), grid)


def _cost_and_derivatives(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    n = model.state.nx
    return float(data.cost), np.array(data.Lx, dtype=float).reshape(n), np.array(data.Lxx, dtype=float).reshape(n, n)


def _models(name: str, task: GoalDistanceCost):
    builder = SystemProblemBuilder(_scenario(name))
    nodes = builder.build(task, 4, 0.02, None)
    return nodes.running[1], nodes.terminal


@pytest.mark.parametrize("name", ["dubins4d", "double_integrator2d"])
def test_stop_term_gradient_is_exact_and_hessian_psd(name):
    plain = GoalDistanceCost(goal=GOAL, heading_weight=1.0)
    stop = GoalDistanceCost(goal=GOAL, heading_weight=1.0, stop_weight=20.0, stop_deceleration=0.8)
    rng = np.random.default_rng(3)
    checked = {True: 0, False: 0}
    for terminal, model_plain, model_stop in zip((False, True), _models(name, plain), _models(name, stop)):
        for _ in range(4):
            x = np.array([rng.uniform(0.0, 2.0), rng.uniform(-0.5, 1.5), rng.uniform(-3, 3), rng.uniform(0.3, 2.0)])
            u = None if terminal else rng.uniform(-0.5, 0.5, size=2)
            c0, g0, h0 = _cost_and_derivatives(model_plain, x, u)
            c1, g1, h1 = _cost_and_derivatives(model_stop, x, u)
            check_gradient(lambda xx: _cost_and_derivatives(model_stop, xx, u)[0], g1, x, rtol=1e-5, atol=1e-5,
                           step=STEP)
            extra = h1 - h0
            assert np.min(np.linalg.eigvalsh(0.5 * (extra + extra.T))) >= -1e-9
            velocity = [3] if name != "double_integrator2d" else [2, 3]
            s = math.sqrt((x[0] - GOAL[0]) ** 2 + (x[1] - GOAL[1]) ** 2 + 0.05**2) - 0.05
            profile = math.sqrt(2 * 0.8 * s + 0.1**2) - 0.1
            excess = max(0.0, math.sqrt(sum(x[a] ** 2 for a in velocity)) - profile)
            assert c1 - c0 == pytest.approx(20.0 * excess**2, rel=1e-9, abs=1e-12)
            checked[excess > 0.0] += 1
    assert checked[True] >= 2 and checked[False] >= 1  # both sides of the profile were exercised


def test_stop_profile_is_the_braking_speed_and_zero_at_the_goal():
    cost = GoalDistanceCost(goal=(0.0, 0.0), stop_weight=10.0, stop_deceleration=1.5)
    far = cost.stop_residual(3.5, 0.0, 2.9)[0]  # braking from 2.9 m/s at 1.5 m/s^2 takes 2.8 m
    assert far < 0.0
    assert cost.stop_residual(0.0, 0.0, 0.05)[0] == pytest.approx(0.05)
    assert cost.stop_residual(1.0, 0.0, 1.0)[0] == pytest.approx(1.0 - (math.sqrt(3.0 * (math.sqrt(1.0025) - 0.05) + 0.01) - 0.1))


@pytest.mark.parametrize("field, value", [("stop_weight", -1.0), ("stop_weight", math.inf),
                                          ("stop_deceleration", 0.0), ("stop_blend_speed", -1.0)])
def test_stop_fields_are_validated(field, value):
    with pytest.raises(ConfigError):
        GoalDistanceCost(goal=(0.0, 0.0), **{field: value})
