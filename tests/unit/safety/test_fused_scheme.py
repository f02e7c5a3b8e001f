"""The fused schemes against hj_reachability's own step, and the robust value's properties."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid
from svmpc.safety.scenario_value import scenario_grid_spec
from svmpc.scenarios import load_scenario
from svmpc.systems.rate_disturbance import RateDisturbance
from shipped_files import REPO_ROOT

EXAMPLES = REPO_ROOT / "examples"
COARSE = {
    "dubins4d": (13, 13, 10, 6),
    "unicycle3d": (17, 17, 12),
    "double_integrator2d": (11, 11, 6, 6),
    "kinematic_bicycle4d": (13, 13, 10, 6),
}


def _coarse(name: str):
    scenario = load_scenario(EXAMPLES / f"{name}.toml")
    grid = dataclasses.replace(scenario.value_grid, shape=COARSE[name], max_time=1.0)
    scenario = dataclasses.replace(scenario, value_grid=grid)
    spec = scenario_grid_spec(scenario)
    margin = np.asarray(scenario.failure.margin_grid(spec.node_states()), dtype=np.float32)
    return scenario, spec, margin


def _solve(scenario, spec, margin, kernel, disturbance=None, accuracy="low"):
    settings = ConvergenceSettings(accuracy=accuracy, max_time=scenario.value_grid.max_time, kernel=kernel)
    return solve_converged_avoid(scenario.system, spec, margin, settings, progress=False, disturbance=disturbance)


@pytest.mark.parametrize("name", sorted(COARSE))
@pytest.mark.parametrize("disturbed", [False, True])
def test_fused_kernel_equals_hj_reachability(name, disturbed):
    scenario, spec, margin = _coarse(name)
    n = spec.ndim
    # disturb the last axis (a speed or heading rate) and the first position rate
    disturbance = RateDisturbance((0, n - 1), (0.2, 0.3), n) if disturbed else None
    fused, fused_report = _solve(scenario, spec, margin, "fused", disturbance)
    reference, reference_report = _solve(scenario, spec, margin, "hj_reachability", disturbance)
    assert fused_report.kernel == "fused" and reference_report.kernel == "hj_reachability"
    assert fused_report.solver_steps == reference_report.solver_steps
    assert np.max(np.abs(fused - reference)) < 1e-5  # float32 rounding of a different summation order
    assert fused_report.safe_fraction == pytest.approx(reference_report.safe_fraction, abs=1e-4)


@pytest.mark.parametrize("accuracy, tolerance", [("medium", 2e-2), ("high", 1e-5), ("very_high", 1e-5)])
def test_higher_order_schemes_equal_hj_reachability(accuracy, tolerance):
    # ENO2 picks its stencil by comparing |second differences|; at exact ties (common where V is
    # piecewise linear) the float32 rounding of another summation order picks the other stencil, a
    # difference of O(dx |V''|) there (measured up to 6e-3 on these 13-node grids). The smooth
    # WENO weights and the first-order scheme agree to rounding.
    scenario, spec, margin = _coarse("dubins4d")
    disturbance = RateDisturbance((3,), (0.2,), 4)
    fused, fused_report = _solve(scenario, spec, margin, "fused", disturbance, accuracy)
    reference, reference_report = _solve(scenario, spec, margin, "hj_reachability", disturbance, accuracy)
    assert fused_report.solver_steps == reference_report.solver_steps
    assert np.max(np.abs(fused - reference)) < tolerance


def test_robust_value_is_below_nominal_and_shrinks_with_the_bound():
    scenario, spec, margin = _coarse("dubins4d")
    nominal, _ = _solve(scenario, spec, margin, "fused")
    previous = nominal
    for bound in (0.2, 0.5, 1.0):
        robust, _ = _solve(scenario, spec, margin, "fused", RateDisturbance((3,), (bound,), 4))
        assert np.all(robust <= previous + 1e-6)  # a stronger adversary can only lower the value
        previous = robust
    assert np.mean(previous >= 0) < np.mean(nominal >= 0)


def test_zero_disturbance_is_the_nominal_value():
    scenario, spec, margin = _coarse("unicycle3d")
    nominal, _ = _solve(scenario, spec, margin, "fused")
    zero, _ = _solve(scenario, spec, margin, "fused", RateDisturbance((2,), (0.0,), 3))
    np.testing.assert_array_equal(nominal, zero)


def test_unknown_kernel_is_refused():
    with pytest.raises(ValueError, match="kernel"):
        ConvergenceSettings(kernel="gpu-magic")
