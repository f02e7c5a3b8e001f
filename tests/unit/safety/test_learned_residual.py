"""The HJ residual is zero on an exact avoid solution and the loss falls in a short training run."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem, double_integrator_hamiltonian
from svmpc.safety.learned.problem import box_hamiltonian, hj_residual
from svmpc.safety.learned.training import TrainingConfig, lower_bound_labels, make_loss, sample_states, train

WALL, BRAKE = 1.0, 2.0


def wall_value(x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
    """Exact avoid value of p' = v, v' = a, |a| <= BRAKE, failure p >= WALL, time-to-go tau."""
    p, v = x[0], x[1]
    vp = jnp.maximum(v, 0.0)
    stop = vp / BRAKE
    moving = WALL - p - vp * tau + 0.5 * BRAKE * tau**2
    stopped = WALL - p - vp**2 / (2 * BRAKE)
    return jnp.where(tau < stop, moving, stopped)


def wall_failure(x: jnp.ndarray) -> jnp.ndarray:
    return WALL - x[0]


class WallProblem:
    """p' = v, v' = a in [lo, hi], failure p >= wall (the test's 1D problem)."""

    state_dim, periodic_axes, lower_bound = 2, (), None

    def __init__(self, failure, lo=-BRAKE, hi=BRAKE) -> None:
        self.failure, self.lo, self.hi = failure, jnp.array([lo]), jnp.array([hi])

    def hamiltonian(self, x, p):
        return double_integrator_hamiltonian(p, x[1:], self.lo.astype(x.dtype), self.hi.astype(x.dtype))


def _states():
    rng = np.random.default_rng(0)
    p = rng.uniform(-2.0, 0.9, 400)
    v = rng.uniform(-2.0, 2.0, 400)
    tau = rng.uniform(0.0, 1.5, 400)
    keep = (np.abs(v) > 1e-3) & (np.abs(tau - np.maximum(v, 0) / BRAKE) > 1e-3)  # off the kinks
    return jnp.asarray(np.stack([p, v], 1)[keep]), jnp.asarray(tau[keep])


def test_residual_vanishes_on_exact_solution() -> None:
    residual = jax.vmap(hj_residual(WallProblem(wall_failure), wall_value))
    x, tau = _states()
    assert float(jnp.max(jnp.abs(residual(x, tau)))) < 1e-5


def test_residual_detects_wrong_solution() -> None:
    wrong = lambda x, tau: wall_failure(x) - 0.1 * tau  # noqa: E731
    residual = jax.vmap(hj_residual(WallProblem(wall_failure), wrong))
    x, tau = _states()
    assert float(jnp.mean(jnp.abs(residual(x, tau)))) > 0.05


def test_separable_hamiltonian_respects_asymmetric_box() -> None:
    grad = jnp.array([1.0, -2.0, 0.5, -1.0])  # p_q (2), p_v (2)
    v = jnp.array([0.3, -0.4])
    lo, hi = jnp.array([-1.0, -3.0]), jnp.array([2.0, 4.0])
    # max over the box corners, brute force
    corners = [jnp.array([a, b]) for a in (lo[0], hi[0]) for b in (lo[1], hi[1])]
    brute = max(float(grad[:2] @ v + grad[2:] @ c) for c in corners)
    assert float(double_integrator_hamiltonian(grad, v, lo, hi)) == pytest.approx(brute)
    # the control-affine form of the same system: f = (v, 0), G = [0; I]
    matrix = jnp.concatenate([jnp.zeros((2, 2)), jnp.eye(2)])
    drift = jnp.concatenate([v, jnp.zeros(2)])
    assert float(box_hamiltonian(grad, drift, matrix, lo, hi)) == pytest.approx(brute)


@pytest.mark.slow  # ~33 s of DeepReach training
def test_short_training_lowers_the_loss() -> None:
    spec = ArmValueProblem(ArmSafetySpec.from_scenario(load_arm_scenario(shipped_scenario_path("kuka_paper.toml"))))
    config = TrainingConfig(minutes=2.0, max_iterations=150, width=32, batch_size=256, label_batch_size=128,
                            label_pool=1024, curriculum_fraction=0.01, log_every=1000)
    key = jax.random.PRNGKey(5)
    states = sample_states(key, spec, 1024)
    taus = jax.random.uniform(jax.random.fold_in(key, 1), (1024,), maxval=config.horizon)
    labels = lower_bound_labels(spec, states)
    from svmpc.safety.learned import network
    from svmpc.safety.learned.value_model import ValueModel

    model = ValueModel(spec, config.network_config(spec.state_dim), config.horizon)
    loss = jax.jit(make_loss(model, config.hinge_weight))
    before = float(loss(network.init_params(model.network, jax.random.PRNGKey(config.seed)), states, taus, states, taus, labels)[0])
    result = train(spec, config, progress=False)
    after = float(loss(result.params, states, taus, states, taus, labels)[0])
    assert result.iterations == 150
    assert after < 0.7 * before


@pytest.mark.parametrize("side", range(12))
def test_per_joint_range_values_are_exact(side: int) -> None:
    """Each closed-form joint-range value has zero residual for its own 1-joint failure."""
    from svmpc.safety.learned.arm_hj_residual import joint_range_values

    spec = ArmSafetySpec.from_scenario(load_arm_scenario(shipped_scenario_path("kuka_paper.toml")))
    j = side % 6
    lower = side < 6
    margin = (lambda x: x[j] - spec.q_lower[j]) if lower else (lambda x: spec.q_upper[j] - x[j])
    problem = ArmValueProblem(spec)
    one_side = type("OneSide", (), {"failure": staticmethod(margin), "hamiltonian": problem.hamiltonian})()
    residual = jax.vmap(hj_residual(one_side, lambda x, tau: joint_range_values(spec, x, tau)[side]))
    lo, hi = spec.state_box()
    rng = np.random.default_rng(side)
    x = rng.uniform(lo, hi, size=(300, 12))
    tau = rng.uniform(0.0, 1.0, 300)
    b = -spec.a_lower[j] if not lower else spec.a_upper[j]
    towards = np.maximum(x[:, 6 + j], 0.0) if not lower else np.maximum(-x[:, 6 + j], 0.0)
    keep = (np.abs(x[:, 6 + j]) > 1e-3) & (np.abs(tau - towards / b) > 1e-3)
    r = residual(jnp.asarray(x[keep], jnp.float32), jnp.asarray(tau[keep], jnp.float32))
    assert float(jnp.max(jnp.abs(r))) < 1e-4
