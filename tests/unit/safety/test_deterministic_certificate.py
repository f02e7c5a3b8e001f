"""The deterministic certificate: an invariant union of grid cells under the safe policy, by sound bounds."""

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.errors import ArtifactError, ConfigError
from svmpc.geometry.failure_geometry import PlanarFailureGeometry
from svmpc.geometry.planar_shapes import Arena, Disc
from svmpc.safety.deterministic_certificate import (
    DETERMINISTIC_KEY, DeterministicCertificate, GridCells, control_options, deterministic_certificate,
    deterministic_certificate_of, _successor_ranges)
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.systems.interval_code import Interval
from svmpc.systems.jax_system import JaxControlAffineSystem, StateAxis

FAR = PlanarFailureGeometry((0, 1), arena=Arena(-3.0, 3.0, -3.0, 3.0))  # walls well outside the grid


def _plane_system(drift):
    """x' = drift(x) + u, |u_i| <= 0.2, on [-1, 1]^2."""
    return JaxControlAffineSystem("plane", (StateAxis("px", -1.0, 1.0), StateAxis("py", -1.0, 1.0)), ("ux", "uy"),
                                  (-0.2, -0.2), (0.2, 0.2), drift, lambda x: jnp.eye(2))


def _pyramid(system, nodes=21):
    """V = 1 - max(|px|, |py|) on a nodes x nodes grid over [-1, 1]^2."""
    spec = GridSpec((-1.0, -1.0), (1.0, 1.0), (nodes, nodes), (False, False), ("px", "py"))
    return GridValueFunction(1.0 - np.max(np.abs(spec.node_states()), axis=-1), spec, system)


def _run(vf, failure, levels=(0.0,), period=0.05, substeps=2):
    return deterministic_certificate(vf, failure, period, substeps, levels, progress=False, log=lambda _: None)


def test_a_contracting_system_far_from_obstacles_is_certified_everywhere():
    vf = _pyramid(_plane_system(lambda x: -x))
    certificate = _run(vf, FAR, levels=(0.0, 0.2))
    assert certificate.level == pytest.approx(0.0)  # every cell: {V > min V}
    assert certificate.invariant_cells == 400 and certificate.share_of_safe_set == pytest.approx(1.0, abs=0.01)
    first, second = certificate.levels_tried
    assert first["fixpoint_cells"] == first["candidate_cells"] == 400 and first["rounds"] == 0
    assert second["fixpoint_cells"] == second["candidate_cells"] == 196
    assert second["covered_level"] == pytest.approx(0.3)
    assert "delta_det = 0" in certificate.summary()


def test_an_obstacle_inside_the_set_is_cut_out_with_what_flows_into_it():
    vf = _pyramid(_plane_system(lambda x: -x))
    disc = Disc((0.7, 0.0), 0.1)
    failure = PlanarFailureGeometry((0, 1), arena=Arena(-3.0, 3.0, -3.0, 3.0), obstacles=(disc,))
    certificate = _run(vf, failure)
    row = certificate.levels_tried[0]
    assert 0 < row["fixpoint_cells"] < row["local_pass"] < row["candidate_cells"] == 400
    assert certificate.level == pytest.approx(0.5)  # {V > 0.5}: the square |x| < 0.5, clear of the disc and its shadow
    # the certified states really are safe: the policy on the plant from {V > 0.5} never reaches the disc
    rng = np.random.default_rng(0)
    states = rng.uniform(-0.5, 0.5, (400, 2))
    for _ in range(200):
        states = vf.system.rk4_step(states, vf.safe_controls(states), 0.05, 2)
        assert np.all(failure.margin_grid(states) > 0.0)


def test_a_drift_towards_the_edge_of_the_grid_leaves_nothing_invariant():
    vf = _pyramid(_plane_system(lambda x: jnp.stack([jnp.ones_like(x[0]), -x[1]])))  # px' = 1 + u: it cannot stop
    certificate = _run(vf, FAR)
    row = certificate.levels_tried[0]
    assert certificate.level is None and row["fixpoint_cells"] == 0 and row["rounds"] >= 10
    checks = certificate.checks
    assert checks["fails: leaves the grid"] > 0 and checks["cells left after each round"][-1] == 0
    assert "none" in certificate.summary() and "most failing" in certificate.summary()


def test_an_obstacle_across_the_boundary_fails_the_cells_it_touches():
    vf = _pyramid(_plane_system(lambda x: -x))
    failure = PlanarFailureGeometry((0, 1), arena=Arena(-0.95, 3.0, -3.0, 3.0))  # a wall inside the grid's edge
    certificate = _run(vf, failure)
    checks = certificate.checks
    assert checks["fails: l < 0 on the path"] == pytest.approx(20 / 400)  # the column of cells at px < -0.9
    assert certificate.levels_tried[0]["fixpoint_cells"] == 380 and certificate.level == pytest.approx(0.1)


def test_control_options_follow_the_sign_of_the_switching_function():
    system = _plane_system(lambda x: -x)
    identity = [Interval(np.ones(6)), Interval(np.zeros(6)), Interval(np.zeros(6)), Interval(np.ones(6))]
    grad_lo = np.array([[0.5, -1.0], [-0.1, 0.0], [0.0, 0.0], [1e-12, 2.0], [0.0, 0.0], [0.1, 0.0]])
    grad_hi = np.array([[0.6, -0.5], [0.3, 0.0], [0.0, 0.0], [1e-12, 2.0], [0.0, 0.0], [0.3, 0.0]])
    sizes = np.array([1.0, 1.0, 0.0, 1.0, 1.0, 1.0])
    options = control_options(system, grad_lo, grad_hi, identity, sizes, np.array([10.0, 10.0]))
    assert options[0, 0].tolist() == [False, False, True]  # sure signs: one bound each
    assert options[1, 0].tolist() == [True, True, True]  # the sign changes in the cell: all three
    assert options[1, 1].tolist() == [True, True, True]  # dV/dy = 0, but |grad V| -> 0 where dV/dx does: round-off
    assert options[0, 1].tolist() == [True, False, False]
    assert options[2, 0, 1]  # V = 0 at every corner: the policy ties (outward rounding may add the bounds)
    assert options[3, 0].tolist() == [False, True, False]  # 1e-12 is within the tie band of |grad V| = 2
    assert options[4, 0].tolist() == [True, True, True]  # V flat but not 0: the policy may bang on round-off
    assert options[5, 1].tolist() == [False, True, False]  # dV/dy = 0 beside dV/dx >= 0.1: the tie alone


def test_successor_ranges_wrap_on_a_periodic_axis_and_flag_leaving_the_grid():
    spec = GridSpec((-1.0, -np.pi), (1.0, np.pi), (5, 8), (False, True), ("p", "theta"))
    vf = GridValueFunction(np.zeros((5, 8)), spec, _plane_system(lambda x: -x))
    grid = GridCells(vf)
    assert grid.shape == (4, 8)
    step = 2 * np.pi / 8
    lo = np.array([[-0.9, np.pi - 0.5 * step], [-1.2, 0.1], [-0.2, -np.pi], [0.1, -4.0]])
    hi = np.array([[-0.6, np.pi + 0.5 * step], [-0.8, 0.2], [0.2, np.pi], [0.2, 4.0]])
    first, last, off = _successor_ranges(grid, lo, hi)
    assert first[0].tolist() == [0, 7] and last[0].tolist() == [0, 8]  # the last heading cell and the first
    assert off.tolist() == [False, True, False, False]
    assert first[2, 1] == 0 and last[2, 1] == 7 and first[3, 1] == 0 and last[3, 1] == 7  # the whole turn
    assert first[2, 0] == 1 and last[2, 0] == 2  # p in [-0.2, 0.2]: cells [-0.5, 0] and [0, 0.5]


def test_the_coarse_dubins_value_reports_how_close_it_came(coarse_dubins_scenario, coarse_dubins_value):
    scenario = coarse_dubins_scenario
    certificate = deterministic_certificate(coarse_dubins_value, scenario.failure, scenario.task.time_step, 2,
                                            (0.0, 0.2), progress=False, log=lambda _: None)
    # no union of grid cells is invariant for a car that cannot stop at once (module docstring)
    assert certificate.level is None and certificate.invariant_cells == 0
    checks = certificate.checks
    assert 0.0 < checks["first_pass"] <= checks["local_pass"] <= 1.0
    assert checks["most_failing"] == "end box outside the set"
    assert checks["end box within its own cell"] == 0.0
    assert certificate.wall_time_s > 0 and certificate.peak_memory_mb > 0


def test_the_record_round_trips_through_the_artifact_and_old_files_still_load(tmp_path, coarse_dubins_value):
    from svmpc.safety.value_artifact import read_value_function, save_value_function

    vf = coarse_dubins_value
    old = tmp_path / "old.npz"
    save_value_function(vf, old)
    assert deterministic_certificate_of(read_value_function(old)) is None  # a file from before: no record, loads
    record = DeterministicCertificate(level=None, invariant_cells=0, share_of_safe_set=0.0, time_step=0.01,
                                      substeps=2, grid_shape=list(vf.spec.shape), cells=10,
                                      levels_tried=[{"level": 0.0, "fixpoint_cells": 0, "covered_level": None}],
                                      checks={"first_pass": 0.5, "most_failing": "end box outside the set"})
    copy = GridValueFunction(vf.values, vf.spec, vf.system, {**vf.metadata, DETERMINISTIC_KEY: record.to_dict()})
    new = tmp_path / "new.npz"
    save_value_function(copy, new)
    assert deterministic_certificate_of(read_value_function(new)) == record
    broken = GridValueFunction(vf.values, vf.spec, vf.system, {**vf.metadata, DETERMINISTIC_KEY: {"level": "high"}})
    save_value_function(broken, tmp_path / "broken.npz")
    with pytest.raises(ArtifactError, match="deterministic_certificate"):
        read_value_function(tmp_path / "broken.npz")


@pytest.mark.parametrize("substeps", [0, 65, 2.5, True])
def test_bad_substeps_are_refused(substeps):
    vf = _pyramid(_plane_system(lambda x: -x), nodes=3)
    with pytest.raises(ConfigError, match="--det-substeps"):
        _run(vf, FAR, substeps=substeps)


def test_dynamics_it_cannot_bound_are_refused():
    vf = _pyramid(_plane_system(lambda x: jnp.stack([jnp.fmod(x[0], 0.5), -x[1]])), nodes=3)
    with pytest.raises(ConfigError, match="cannot bound the dynamics"):
        _run(vf, FAR)


def test_a_disturbance_box_shrinks_what_is_certified_and_is_recorded():
    from svmpc.systems.rate_disturbance import RateDisturbance

    vf = _pyramid(_plane_system(lambda x: -x))
    calm = _run(vf, FAR)
    push = RateDisturbance((0, 1), (0.9, 0.9), 2)  # every end box wider: corner cells leave the grid
    gusty = deterministic_certificate(vf, FAR, 0.05, 2, (0.0,), push, ("px", "py"), progress=False,
                                      log=lambda _: None)
    assert gusty.disturbance == push.describe(("px", "py"))
    assert gusty.levels_tried[0]["first_pass"] < calm.levels_tried[0]["first_pass"]


def test_the_first_pass_is_the_first_removal_round():
    vf = _pyramid(_plane_system(lambda x: -x))
    speck = Disc((-0.85, -0.85), 0.01)  # inside cell (1, 1): the corner cell (0, 0), flat id 0, flows into it
    failure = PlanarFailureGeometry((0, 1), arena=Arena(-3.0, 3.0, -3.0, 3.0), obstacles=(speck,))
    certificate = _run(vf, failure, period=0.01)
    row = certificate.levels_tried[0]
    assert row["local_pass"] == 399 and row["first_pass"] == certificate.checks["cells left after each round"][0]
