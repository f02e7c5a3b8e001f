"""The two-resolution check: coarse grids are subsets of the fine one, and the verdict follows the values."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.resolution_check import coarser_shape, compare_values, finer_shape
from svmpc.systems.builtin_systems import builtin_system

SYSTEM = builtin_system("unicycle3d")
LOWER, UPPER = (-2.0, -2.0, -np.pi), (2.0, 2.0, np.pi)
PERIODIC = (False, False, True)


def _value(shape, field) -> GridValueFunction:
    spec = GridSpec(LOWER, UPPER, tuple(shape), PERIODIC, ("px", "py", "theta"))
    nodes = spec.node_states()
    return GridValueFunction(field(nodes).astype(np.float32), spec, SYSTEM, {})


def _disc(radius):
    return lambda x: np.hypot(x[..., 0], x[..., 1]) - radius  # safe outside a disc: V = distance - r


@pytest.mark.parametrize("shape", [(21, 21, 16), (9, 7, 8), (50, 31, 30)])
def test_the_coarse_nodes_are_fine_nodes(shape):
    coarse = coarser_shape(shape, PERIODIC)
    fine_axes = GridSpec(LOWER, UPPER, shape, PERIODIC, ("a", "b", "c")).coordinate_vectors()
    coarse_axes = GridSpec(LOWER, UPPER, coarse, PERIODIC, ("a", "b", "c")).coordinate_vectors()
    for n, periodic, fine, axis in zip(shape, PERIODIC, fine_axes, coarse_axes):
        if n % 2 == (0 if periodic else 1):  # odd non-periodic, even periodic: every other node
            assert np.allclose(axis, fine[::2][: len(axis)]), (n, axis, fine)
    assert finer_shape(coarse, PERIODIC)[2] == coarse[2] * 2


def test_the_same_value_on_both_grids_is_resolved():
    fine, coarse = _value((41, 41, 16), _disc(0.8)), _value((21, 21, 8), _disc(0.8))
    report = compare_values(fine, coarse)
    assert report.resolved and report.gained == report.optimistic == 0
    assert report.max_difference < 1e-5 and "resolved within 5%" in report.summary()


def test_dissipation_on_the_coarse_grid_is_reported_as_gained_and_not_resolved():
    fine, coarse = _value((41, 41, 16), _disc(0.8)), _value((21, 21, 8), _disc(1.4))  # coarse set eroded
    report = compare_values(fine, coarse)
    assert report.gained > 0 and report.optimistic == 0
    assert not report.resolved and report.change > 0.05
    line = report.summary()
    assert "NOT resolved" in line and "[81, 81, 32]" in line and "\n" not in line


def test_a_coarse_grid_that_is_optimistic_is_counted_apart():
    fine, coarse = _value((41, 41, 16), _disc(0.8)), _value((21, 21, 8), _disc(0.5))
    report = compare_values(fine, coarse)
    assert report.optimistic > 0 and report.gained == 0


def test_an_empty_fine_safe_set_is_never_resolved():
    fine = _value((41, 41, 16), lambda x: -np.ones(x.shape[:-1]))
    report = compare_values(fine, _value((21, 21, 8), _disc(0.8)))
    assert report.fine_safe == 0 and report.change == float("inf") and not report.resolved


@pytest.mark.parametrize("tolerance", [0.0, 1.0, -0.1])
def test_a_tolerance_outside_the_unit_interval_is_refused(tolerance):
    value = _value((21, 21, 8), _disc(0.8))
    with pytest.raises(ConfigError, match="resolution tolerance"):
        compare_values(value, value, tolerance)


def test_an_empty_coarse_safe_set_counts_as_nothing_safe_there(monkeypatch):
    import svmpc.safety.scenario_value as scenario_value
    from svmpc.errors import EmptySafeSetError
    from svmpc.safety.resolution_check import compare_resolutions

    def empty(*args, **kwargs):
        raise EmptySafeSetError("scenario 'x': the safe set is empty")

    class Axis:
        periodic = False

    class Grid:
        shape = (21, 21, 16)

    class Scenario:  # only what the coarse grid is made from
        system = type("System", (), {"state_axes": (Axis, Axis, type("P", (), {"periodic": True}))})()
        value_grid = Grid

    fine = _value((21, 21, 16), _disc(0.8))
    monkeypatch.setattr(scenario_value, "compute_value", empty)
    monkeypatch.setattr("svmpc.safety.resolution_check.with_grid_shape", lambda s, shape: s)
    monkeypatch.setattr(scenario_value, "scenario_grid_spec", lambda s: GridSpec(LOWER, UPPER, (11, 11, 8), PERIODIC,
                                                                                   ("px", "py", "theta")))
    report = compare_resolutions(Scenario(), fine)
    assert report.coarse_safe == 0 and report.gained == report.fine_safe > 0 and not report.resolved
