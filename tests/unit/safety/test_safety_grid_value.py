"""The grid safety value of the paper's car (the shipped scenario, coarse): properties, queries, artifact."""

import dataclasses
import json
import os

import numpy as np
import pytest

import svmpc
from svmpc.errors import ArtifactError, StateError
from svmpc.safety.value_artifact import save_value_function
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.simulation.safe_policy_rollouts import check_safe_policy
from svmpc.geometry import PlanarFailureGeometry

from derivative_checks import numeric_jacobian


def _margin(scenario, states):
    return scenario.failure.margin_grid(states)


def test_converged_with_report(coarse_dubins_value):
    report = coarse_dubins_value.metadata["convergence"]
    assert report["converged"] and report["residual"] < report["tolerance"]
    assert 0.0 < report["safe_fraction"] < 1.0


def test_value_never_exceeds_failure_margin(coarse_dubins_scenario, coarse_dubins_value):
    nodes = coarse_dubins_value.spec.node_states()
    assert np.all(coarse_dubins_value.values <= _margin(coarse_dubins_scenario, nodes) + 1e-5)


def test_value_equals_margin_at_rest_outside_obstacles(coarse_dubins_scenario, coarse_dubins_value):
    # At v = 0 the car can stay where it is forever, so V = l there.
    nodes = coarse_dubins_value.spec.node_states()[..., 0, :]
    at_rest = coarse_dubins_value.values[..., 0]
    margin = _margin(coarse_dubins_scenario, nodes)
    free = margin > 0
    cell = max(coarse_dubins_value.spec.spacings[:2])
    assert np.max(np.abs(at_rest[free] - margin[free])) <= cell
    assert np.all(at_rest[free] >= 0.0)


def test_faster_is_never_safer_when_heading_at_a_wall(coarse_dubins_value):
    # Heading straight at the east wall, V decreases with speed.
    speeds = np.linspace(0.0, 3.0, 7)
    states = np.array([[4.5, -4.0, 0.0, v] for v in speeds])  # 0.5 m from the wall
    values = coarse_dubins_value.values_at(states)
    assert np.all(np.diff(values) <= 1e-6)
    assert values[0] > 0 > values[-1]


def test_scalar_and_batched_queries_agree(coarse_dubins_value):
    rng = np.random.default_rng(1)
    spec = coarse_dubins_value.spec
    states = rng.uniform(spec.lower, spec.upper, size=(100, 4))
    values, gradients = coarse_dubins_value.values_and_gradients(states)
    for state, value, gradient in zip(states, values, gradients):
        v, g = coarse_dubins_value.value_and_gradient(state)
        assert v == pytest.approx(value, abs=1e-9)
        np.testing.assert_allclose(g, gradient, atol=1e-9)


def test_gradient_matches_finite_differences(coarse_dubins_value):
    rng = np.random.default_rng(2)
    spec = coarse_dubins_value.spec
    h = 1e-6
    checked = 0
    for state in rng.uniform(np.array(spec.lower) + 0.5, np.array(spec.upper) - 0.5, size=(50, 4)):
        _, gradient = coarse_dubins_value.value_and_gradient(state)
        fd = numeric_jacobian(coarse_dubins_value.value, state, step=h)
        for axis in range(4):
            assert fd[axis] == pytest.approx(gradient[axis], rel=1e-4, abs=1e-6)
            checked += 1
    assert checked == 200


def test_heading_is_periodic(coarse_dubins_value):
    state = np.array([1.3, -2.1, 0.7, 1.5])
    wrapped = state + np.array([0.0, 0.0, 2 * np.pi, 0.0])
    assert coarse_dubins_value.value(state) == pytest.approx(coarse_dubins_value.value(wrapped), abs=1e-9)
    near_pi = np.array([1.3, -2.1, np.pi - 1e-9, 1.5])
    assert coarse_dubins_value.value(near_pi) == pytest.approx(
        coarse_dubins_value.value(near_pi - [0, 0, 2 * np.pi, 0]), abs=1e-6)


def test_outside_the_grid_is_a_clear_error(coarse_dubins_value):
    with pytest.raises(StateError, match="outside the value grid: v"):
        coarse_dubins_value.value([0.0, 0.0, 0.0, 4.0])
    with pytest.raises(StateError, match="not finite"):
        coarse_dubins_value.value([np.nan, 0.0, 0.0, 1.0])
    value, _ = coarse_dubins_value.value_and_gradient([0.0, 0.0, 0.0, 4.0], extrapolate=True)
    assert np.isfinite(value)


def test_artifact_round_trip_and_numpy_only_format(tmp_path, coarse_dubins_scenario, coarse_dubins_value):
    path = save_value_function(coarse_dubins_value, tmp_path / "v.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["v.npz"]  # no temporary file left
    with np.load(path) as data:
        assert data["values"].shape == tuple(data["shape"])
        assert list(data["periodic"]) == [False, False, True, False]
        meta = json.loads(str(data["metadata"]))
    assert meta["safety_hash"] == coarse_dubins_scenario.safety_hash()
    assert {"convergence", "solver", "software", "scenario"} <= set(meta)
    loaded = svmpc.load_value(path, coarse_dubins_scenario)
    state = [0.5, 3.0, 1.0, 2.0]
    assert loaded.value(state) == pytest.approx(coarse_dubins_value.value(state), abs=1e-6)
    np.testing.assert_allclose(loaded.safe_control(state), coarse_dubins_value.safe_control(state))


def test_artifact_for_another_scenario_is_refused(tmp_path, coarse_dubins_scenario, coarse_dubins_value):
    path = save_value_function(coarse_dubins_value, tmp_path / "v.npz")
    planar = coarse_dubins_scenario.failure
    moved = dataclasses.replace(coarse_dubins_scenario, failure=PlanarFailureGeometry(
        planar.position_axes, planar.arena, planar.obstacles[1:]))
    with pytest.raises(ArtifactError, match="another scenario"):
        svmpc.load_value(path, moved)
    # A new goal does not change what V depends on.
    svmpc.load_value(path, coarse_dubins_scenario.with_goal((1.0, 4.0)))


def test_corrupt_and_missing_artifacts_are_refused(tmp_path, coarse_dubins_scenario):
    with pytest.raises(ArtifactError, match="not found"):
        svmpc.load_value(tmp_path / "absent.npz", coarse_dubins_scenario)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ArtifactError, match="not a value-function file"):
        svmpc.load_value(junk, coarse_dubins_scenario)
    partial = tmp_path / "partial.npz"
    np.savez(partial, values=np.zeros(3))
    with pytest.raises(ArtifactError, match="missing"):
        svmpc.load_value(partial, coarse_dubins_scenario)


def test_failed_write_keeps_the_previous_artifact(tmp_path, coarse_dubins_value, monkeypatch):
    path = save_value_function(coarse_dubins_value, tmp_path / "v.npz")
    before = path.read_bytes()

    def broken_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError):
        save_value_function(coarse_dubins_value, path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["v.npz"]


def test_safe_policy_keeps_sampled_safe_states_safe(coarse_dubins_scenario, coarse_dubins_value):
    """Soundness by simulation on the coarse test grid.

    On this coarse grid (cells of ~0.4 m) states right at the zero level set
    can fail through interpolation error, so the check samples V >= 0.2
    (half a cell); the full-grid study at margin 0 is in
    svmpc bench soundness dubins and its figures are in the README.
    """
    rng = np.random.default_rng(3)
    states = sample_superlevel_set(coarse_dubins_value, 1000, 0.2, rng)
    result = check_safe_policy(
        coarse_dubins_value, states, lambda s: _margin(coarse_dubins_scenario, s),
        duration=3.0, time_step=0.005, margin=0.2,
    )
    assert result.samples == 1000
    assert result.failures == 0, result.summary()


def test_the_one_state_and_batched_safe_policies_are_one_policy(coarse_dubins_value, coarse_dubins_scenario):
    """The fallback (one state) and the certified policy (batched) pick the same control everywhere: their
    gradients differ by round-off, which the Hamiltonian maximiser's tie rule does not act on."""
    lower, upper = coarse_dubins_scenario.sampling_box()
    states = np.random.default_rng(0).uniform(lower, upper, size=(2000, len(lower)))
    one = np.array([coarse_dubins_value.safe_control(x) for x in states])
    np.testing.assert_array_equal(one, coarse_dubins_value.safe_controls(states))
    assert np.any(one == 0.0) and np.any(one != 0.0)  # ties and bangs both occur
