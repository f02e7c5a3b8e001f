"""The HJ solve against a closed-form safety value: a double integrator braking before a wall."""

import numpy as np
import pytest

from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid
from svmpc.safety.grid_spec import GridSpec
from svmpc.systems import DoubleIntegrator


@pytest.fixture(scope="module")
def solved():
    system = DoubleIntegrator(max_acceleration=1.0, max_speed=2.0, wall=1.0)
    spec = GridSpec((-2.0, -2.0), (2.0, 2.0), (81, 81), (False, False), ("p", "v"))
    nodes = spec.node_states()
    values, report = solve_converged_avoid(
        system, spec, system.failure_margin(nodes), ConvergenceSettings("low", 1e-3, 10.0, 0.1),
        progress=False,
    )
    return system, spec, nodes, values, report


def test_converges_and_reports(solved):
    _, _, _, _, report = solved
    assert report.converged
    assert report.residual < report.tolerance
    assert report.solver_steps > 0 and 0.0 < report.safe_fraction < 1.0


def test_zero_level_set_matches_closed_form_within_two_cells(solved):
    system, spec, nodes, values, _ = solved
    exact = system.analytic_safety_value(nodes)
    mismatch = (values >= 0.0) != (exact >= 0.0)
    cell = max(spec.spacings)
    # Every misclassified node lies within two cells of the true boundary.
    p, v = nodes[..., 0][mismatch], nodes[..., 1][mismatch]
    boundary_p = system.wall - np.maximum(v, 0.0) ** 2 / (2 * system.max_acceleration)
    assert np.all(np.abs(p - boundary_p) <= 2 * cell)


def test_value_error_is_within_a_cell_and_conservative(solved):
    system, spec, nodes, values, _ = solved
    exact = system.analytic_safety_value(nodes)
    interior = nodes[..., 0] < 1.5  # far from the extrapolated grid edge past the wall
    error = (values - exact)[interior]
    assert np.max(np.abs(error)) <= 1.5 * max(spec.spacings)
    # The first-order scheme's dissipation errs on the safe side: never optimistic.
    assert np.max(error) <= 1e-5
