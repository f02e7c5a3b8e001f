"""Analytic derivatives of the Dubins action model against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.config import load_dubins_scenario
from svmpc.control.dubins_problem import DubinsProblemBuilder
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.task_cost import GoalDistanceCost
from test_control_doubles import BrakingValueFunction

STEP = 1e-6


def _evaluate(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    xnext = np.array(data.xnext) if u is not None else np.zeros(4)
    return xnext, float(data.cost), np.array(data.g, dtype=float).reshape(-1)


def _numeric(model, x, u):
    """Central differences of xnext, cost and g w.r.t. x and u; and of Lx, Lu (for the Hessians)."""
    nx, nu = 4, 2
    n_g = model.ng
    fx, fu = np.zeros((4, nx)), np.zeros((4, nu))
    lx, lu = np.zeros(nx), np.zeros(nu)
    gx, gu = np.zeros((n_g, nx)), np.zeros((n_g, nu))
    lxx = np.zeros((nx, nx))
    luu = np.zeros((nu, nu))
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = STEP
        (a, ca, ga), (b, cb, gb) = _evaluate(model, x + e, u), _evaluate(model, x - e, u)
        fx[:, i], lx[i], gx[:, i] = (a - b) / (2 * STEP), (ca - cb) / (2 * STEP), (ga - gb) / (2 * STEP)
        lxx[:, i] = (_grad(model, x + e, u)[0] - _grad(model, x - e, u)[0]) / (2 * STEP)
    if u is not None:
        for j in range(nu):
            e = np.zeros(nu)
            e[j] = STEP
            (a, ca, ga), (b, cb, gb) = _evaluate(model, x, u + e), _evaluate(model, x, u - e)
            fu[:, j], lu[j], gu[:, j] = (a - b) / (2 * STEP), (ca - cb) / (2 * STEP), (ga - gb) / (2 * STEP)
            luu[:, j] = (_grad(model, x, u + e)[1] - _grad(model, x, u - e)[1]) / (2 * STEP)
    return fx, fu, lx, lu, gx, gu, lxx, luu


def _grad(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    return np.array(data.Lx), np.array(data.Lu)


def _analytic(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    ng = model.ng
    return (
        np.array(data.Fx), np.array(data.Fu), np.array(data.Lx), np.array(data.Lu),
        np.array(data.Gx).reshape(ng, 4), np.array(data.Gu).reshape(ng, 2),
        np.array(data.Lxx), np.array(data.Luu),
    )


@pytest.fixture(scope="module")
def models():
    scenario = load_dubins_scenario()
    builder = DubinsProblemBuilder.from_scenario(scenario)
    task = GoalDistanceCost(goal=(4.0, 0.0))
    value = TerminalValueRow(BrakingValueFunction(scenario.arena, scenario.vehicle), 0.0, 10.0)
    sv = builder.build(task, 5, 0.01, value)
    baseline = builder.build(task, 5, 0.01, None)
    return {"first": sv.running[0], "path": sv.running[1], "sv_terminal": sv.terminal, "base_terminal": baseline.terminal}


@pytest.mark.parametrize("name", ["first", "path", "sv_terminal", "base_terminal"])
@pytest.mark.parametrize(
    "x, u",
    [
        ((1.3, -0.7, 0.4, 1.8), (0.6, -1.2)),
        ((-3.1, 2.2, 2.9, 2.5), (-2.0, 2.5)),
        ((3.99, 0.01, -1.0, 0.3), (0.0, 0.1)),  # near the goal (smoothing active)
    ],
)
def test_derivatives_match_finite_differences(models, name, x, u):
    model = models[name]
    x, u = np.array(x), np.array(u)
    control = None if model.terminal else u
    numeric = _numeric(model, x, control)
    analytic = _analytic(model, x, control)
    labels = ("Fx", "Fu", "Lx", "Lu", "Gx", "Gu", "Lxx", "Luu")
    for label, a, n in zip(labels, analytic, numeric):
        if model.terminal and label in ("Fx", "Fu", "Lu", "Gu", "Luu"):
            continue
        np.testing.assert_allclose(a, n, rtol=1e-5, atol=1e-5, err_msg=f"{name}: {label}")


def test_node_zero_has_no_state_rows(models):
    assert models["first"].row_names == ("turn_rate", "acceleration")
    assert "value" in models["sv_terminal"].row_names
    assert "obstacle_0" in models["base_terminal"].row_names
    assert "value" not in models["base_terminal"].row_names


@pytest.mark.parametrize("terminal", [False, True])
@pytest.mark.parametrize("x", [(1.3, -0.7, 0.4, 1.8), (-3.1, 2.2, 2.9, 0.05), (3.99, 0.01, -1.0, 0.3)])
def test_heading_term_gradient_and_psd_hessian(terminal, x):
    """The heading term's gradient is exact; its Hessian is the PSD approximation documented."""
    scenario = load_dubins_scenario()
    builder = DubinsProblemBuilder.from_scenario(scenario)
    task = GoalDistanceCost(goal=(4.0, 0.0), heading_weight=5.0)
    problem = builder.build(task, 5, 0.01, None)
    model = problem.terminal if terminal else problem.running[1]
    x = np.array(x)
    u = None if terminal else np.array([0.3, -0.4])
    numeric_lx = _numeric(model, x, u)[2]
    _, _, lx, _, _, _, lxx, _ = _analytic(model, x, u)
    np.testing.assert_allclose(lx, numeric_lx, rtol=1e-5, atol=1e-5)
    assert np.min(np.linalg.eigvalsh(0.5 * (lxx + lxx.T))) >= -1e-9


def test_heading_term_can_be_switched_off_between_steps():
    scenario = load_dubins_scenario()
    builder = DubinsProblemBuilder.from_scenario(scenario)
    problem = builder.build(GoalDistanceCost(goal=(4.0, 0.0), heading_weight=5.0), 5, 0.01, None)
    model = problem.running[1]
    x, u = np.array([0.0, 3.0, 2.0, 1.0]), np.array([0.0, 0.0])
    _analytic(model, x, u)
    builder.set_task(problem, GoalDistanceCost(goal=(4.0, 0.0)))
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    assert data.Lx[2] == 0.0 and data.Lxx[2, 2] == 0.0


def test_heading_term_turns_a_slow_car_facing_away_from_the_goal():
    """With the paper's plain distance the short-horizon plan parks; the heading term turns it."""
    from svmpc.control import MpcController, MpcSettings

    scenario = load_dubins_scenario()
    builder = DubinsProblemBuilder.from_scenario(scenario)
    x0 = np.array([1.37, -3.5, np.pi, 0.05])  # facing west, goal to the east
    finals = {}
    for weight in (0.0, 5.0):
        controller = MpcController(builder, GoalDistanceCost(goal=(4.0, 0.0), heading_weight=weight),
                                   MpcSettings(horizon=20, time_step=0.01))
        x = x0.copy()
        for _ in range(150):
            u, _ = controller.step(x)
            x = builder.car.rk4_step(x, u, 0.01, substeps=4)
        finals[weight] = np.hypot(x[0] - 4.0, x[1])
    start = np.hypot(x0[0] - 4.0, x0[1])
    assert finals[0.0] > start - 0.1  # parked (the myopia the term addresses)
    assert finals[5.0] < start - 0.5  # turned and made progress
