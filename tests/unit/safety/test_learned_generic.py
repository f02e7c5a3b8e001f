"""The generic learned-value path on the Dubins car: training by the HJ residual, the grid comparison,
verification alone on the plant."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry import (
    Arena, Box, CombinedFailure, ConvexPolygon, Disc, FunctionFailure, HalfPlane, PlanarFailureGeometry)
from svmpc.safety.learned.problem import box_hamiltonian, jax_margin, scenario_problem
from svmpc.safety.learned.training import TrainingConfig
from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.studies.learned_grid_comparison import agreement, compare_with_grid, train_scenario_value


def dubins_problem(scenario):
    return scenario_problem(scenario), scenario


@pytest.fixture(scope="module")
def scenario():
    return load_shipped("dubins")


def test_the_jax_margin_is_the_failure_geometry(scenario) -> None:
    problem, generic = dubins_problem(scenario)
    lo, hi = problem.state_box()
    x = np.random.default_rng(0).uniform(lo - 0.5, hi + 0.5, size=(200, 4))
    ours = np.array([float(problem.failure(jnp.asarray(s))) for s in x])
    np.testing.assert_allclose(ours, generic.failure.margin_grid(x), atol=1e-5)


def test_the_jax_margin_covers_every_shape_and_combination() -> None:
    geo = PlanarFailureGeometry((0, 1), Arena(-3.0, 3.0, -2.0, 2.0), (
        Disc((1.0, 0.5), 0.5), Box((-1.0, -0.5), (0.4, 0.3), 0.5),
        ConvexPolygon(((0.0, -1.5), (1.0, -1.5), (0.5, -0.8))), HalfPlane((1.0, 1.0), 4.0)))
    speed = FunctionFailure(lambda x: 1.5 - jnp.abs(x[2]), state_dim=3, name="speed")
    x = np.random.default_rng(2).uniform([-4.0, -3.0, -2.0], [4.0, 3.0, 2.0], size=(100, 3))
    for failure in (geo, speed, CombinedFailure((geo, speed))):
        margin = jax_margin(failure)
        ours = np.array([float(margin(jnp.asarray(s))) for s in x])
        np.testing.assert_allclose(ours, failure.margin_grid(x), atol=1e-5)
    with pytest.raises(ConfigError, match="margin_jax"):
        jax_margin(object())


def test_the_hamiltonian_is_the_maximum_over_the_box_corners(scenario) -> None:
    problem, generic = dubins_problem(scenario)
    system = generic.system
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, p = rng.uniform(problem.lower, problem.upper), rng.normal(size=4)
        corners = [
            np.array([a, b]) for a in (system.control_lower[0], system.control_upper[0])
            for b in (system.control_lower[1], system.control_upper[1])]
        brute = max(float(p @ system.dynamics(x, u)) for u in corners)
        assert float(problem.hamiltonian(jnp.asarray(x), jnp.asarray(p))) == pytest.approx(brute, rel=1e-4, abs=1e-4)
        u = np.asarray(problem.optimal_control(jnp.asarray(x), jnp.asarray(p)))
        assert float(p @ system.dynamics(x, u)) == pytest.approx(brute, rel=1e-4, abs=1e-4)
    assert float(box_hamiltonian(jnp.ones(2), jnp.zeros(2), jnp.eye(2), -jnp.ones(2), 2 * jnp.ones(2))) == 4.0


def test_agreement_figures() -> None:
    a = agreement(np.array([1.0, 1.0, -1.0, -1.0]), np.array([1.0, -1.0, -1.0, 1.0]))
    assert (a.sign_agreement, a.iou_safe_sets, a.false_safe, a.false_unsafe) == (0.5, 1 / 3, 0.25, 0.25)


@pytest.mark.slow  # ~30-60 s: a short training run and the grid comparison
def test_a_short_training_run_beats_the_failure_margin_on_false_safe_states(scenario, tmp_path) -> None:
    """The learned zero set is compared with the cached grid's; the dangerous error must fall below l(x)'s."""
    config = TrainingConfig(minutes=2.0, max_iterations=1500, width=32, batch_size=512, horizon=1.5, seed=3,
                            log_every=10_000, final_learning_rate=1e-5)
    vf, result = train_scenario_value(scenario, config)
    assert result.iterations == 1500 and result.final_losses["residual"] < result.initial_losses["residual"] * 10
    grid, _ = resolve_value(scenario, None, _grid_cache(tmp_path))
    rows = compare_with_grid(vf, scenario, grid, 20_000, seed=3)
    learned, baseline = rows["learned"], rows["l(x) baseline"]
    assert learned.false_safe < baseline.false_safe
    assert learned.sign_agreement > max(learned.grid_safe, 1 - learned.grid_safe)  # beats the majority class


def _grid_cache(tmp_path):
    from pathlib import Path

    shipped = Path("cache")
    return shipped if any(shipped.glob("dubins4d-*.npz")) else tmp_path  # computed when absent (minutes)


@pytest.mark.slow  # ~20 s
def test_verification_alone_runs_on_the_plant(scenario) -> None:
    from svmpc.safety.learned.verification import required_samples, verify_alone

    config = TrainingConfig(minutes=1.0, max_iterations=200, width=16, batch_size=256, horizon=1.5, log_every=10_000)
    vf, _ = train_scenario_value(scenario, config)
    _, generic = dubins_problem(scenario)
    short = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, duration=0.2))
    record = verify_alone(vf, generic.system, generic.failure.margin_grid, short, short.task.steps,
                          short.task.time_step, "test", eps=0.3, beta=0.1, volume_samples=2000)
    assert record.mode == "alone" and record.samples == required_samples(0.3, 0.1)
    assert record.passed == (record.level is not None) and record.calibration_violations >= 0
