"""The least-restrictive and CBF-QP safety filters on a toy value with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from svmpc.control.safety_filters import CbfQpFilter, FilterModel, LeastRestrictiveFilter
from svmpc.errors import ConfigError

DT = 0.1


class _Fixed:
    """A nominal controller returning a set control."""

    def __init__(self, control):
        self.control = np.asarray(control, dtype=float)
        self.records: list = []

    def reset(self) -> None:
        self.records = []

    def step(self, state):
        return self.control.copy(), None


class _Plane:
    """V(x) = w . x + c, safe policy = the box maximiser of w . G u (G constant)."""

    def __init__(self, weights, offset, matrix, lower, upper):
        self.w, self.c = np.asarray(weights, float), float(offset)
        self.G, self.lower, self.upper = np.asarray(matrix, float), np.asarray(lower, float), np.asarray(upper, float)
        self.state_dim = self.w.size

    def value(self, x):
        return float(self.w @ x + self.c)

    def value_and_gradient(self, x, extrapolate=False):
        return self.value(x), self.w.copy()

    def safe_control(self, x):
        return np.where(self.w @ self.G > 0.0, self.upper, self.lower)


def _double_integrator(lower=(-1.0,), upper=(1.0,)):
    """p' = v, v' = u; V = p + v (>= level is safe)."""
    matrix = np.array([[0.0], [1.0]])
    lower, upper = np.array(lower), np.array(upper)
    model = FilterModel(predict=lambda x, u: x + DT * np.array([x[1], u[0]]),
                        affine=lambda x: (np.array([x[1], 0.0]), matrix), control_lower=lower, control_upper=upper)
    return model, _Plane([1.0, 1.0], 0.0, matrix, lower, upper)


def test_least_restrictive_filter_passes_the_nominal_control_when_safe():
    model, value = _double_integrator()
    lr = LeastRestrictiveFilter(_Fixed([-1.0]), value, model, level=0.2)
    u, record = lr.step(np.array([2.0, 0.0]))  # V(x+) = 2 - 0.1 >= 0.2
    assert u.tolist() == [-1.0] and not record.intervened and not record.safe_policy
    assert record.solve_time >= record.filter_time >= 0.0 and lr.interventions == 0


def test_least_restrictive_filter_switches_to_the_safe_policy_near_the_boundary():
    model, value = _double_integrator()
    lr = LeastRestrictiveFilter(_Fixed([-1.0]), value, model, level=0.2)
    x = np.array([0.22, 0.0])  # V(x) = 0.22 >= level but V(x+) = 0.12 < level
    assert value.value(model.predict(x, np.array([-1.0]))) < 0.2 <= value.value(x)
    u, record = lr.step(x)
    assert u.tolist() == [1.0] and record.intervened and record.safe_policy
    assert lr.interventions == 1
    lr.reset()
    assert lr.records == []


def _reference(u_nom, a, b, lower, upper):
    """An independent solution of min ||u - u_nom||^2 s.t. a . u >= b, box (scipy SLSQP)."""
    done = minimize(lambda u: float(np.sum((u - u_nom) ** 2)), np.clip(u_nom, lower, upper), method="SLSQP",
                    bounds=list(zip(lower, upper)), constraints=[{"type": "ineq", "fun": lambda u: a @ u - b}],
                    options={"ftol": 1e-12, "maxiter": 200})
    return done.x


def test_cbf_qp_solution_meets_its_constraint_and_box_and_is_the_projection():
    rng = np.random.default_rng(3)
    lower, upper = np.array([-2.5, -3.0]), np.array([2.5, 3.0])
    matrix = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    model = FilterModel(predict=lambda x, u: x, affine=lambda x: (np.array([x[3], 0.0, 0.0, 0.0]), matrix),
                        control_lower=lower, control_upper=upper)
    active = 0
    for _ in range(40):
        w = rng.normal(size=4)
        value = _Plane(w, rng.normal(), matrix, lower, upper)
        cbf = CbfQpFilter(_Fixed(rng.uniform(-4, 4, 2)), value, model, level=0.1, alpha=rng.uniform(0.5, 10))
        x = rng.normal(size=4)
        _, a, b = cbf.barrier_row(x)
        u_nom = cbf.nominal.control
        u, record = cbf.step(x)
        assert np.all(u >= lower) and np.all(u <= upper)
        if record.safe_policy:  # the box cannot meet the condition: the safe policy is the best it can do
            assert np.sum(np.maximum(a * lower, a * upper)) < b
            continue
        assert a @ u >= b - 1e-6 * (1 + np.abs(a).sum())
        feasible_nominal = np.all(u_nom >= lower) and np.all(u_nom <= upper) and a @ u_nom >= b
        if feasible_nominal:
            assert np.array_equal(u, u_nom) and not record.intervened
        else:
            active += 1
            assert np.allclose(u, _reference(u_nom, a, b, lower, upper), atol=1e-4)
    assert active >= 10  # the sample exercised the active constraint


def test_cbf_qp_equals_the_nominal_control_when_the_constraint_is_inactive():
    model, value = _double_integrator()
    cbf = CbfQpFilter(_Fixed([-0.3]), value, model, level=0.0, alpha=2.0)
    u, record = cbf.step(np.array([3.0, 0.0]))  # -0.3 >= -2 * 3 - 0
    assert u.tolist() == [-0.3] and not record.intervened
    u, record = cbf.step(np.array([0.05, 0.0]))  # need u >= -0.1: the constraint binds
    assert u[0] == pytest.approx(-0.1, abs=1e-6) and record.intervened and not record.safe_policy


def test_cbf_qp_keeps_extra_linear_rows():
    base, value = _double_integrator(lower=(-5.0,), upper=(5.0,))
    rows = lambda x: (np.array([[2.0]]), np.array([-1.0]), np.array([1.0]))  # -0.5 <= u <= 0.5
    model = FilterModel(base.predict, base.affine, base.control_lower, base.control_upper, rows)
    cbf = CbfQpFilter(_Fixed([4.0]), value, model, level=0.0, alpha=1.0)
    u, record = cbf.step(np.array([3.0, 0.0]))
    assert u[0] == pytest.approx(0.5, abs=1e-5) and record.intervened


@pytest.mark.parametrize("alpha", [0.0, -1.0, float("nan"), float("inf")])
def test_cbf_alpha_must_be_positive_and_finite(alpha):
    model, value = _double_integrator()
    with pytest.raises(ConfigError, match="--alpha"):
        CbfQpFilter(_Fixed([0.0]), value, model, level=0.0, alpha=alpha)
