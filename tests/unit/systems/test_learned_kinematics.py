"""The JAX kinematics, failure function and braking labels match the pinocchio/numpy code."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.scenarios.shipped import load_shipped
from svmpc.scenarios.arm_setup import build_arm
from svmpc.control.arm_controllers import braking_value_function
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, failure_value
from svmpc.systems.jax_kinematics import ee_position

NQ = 6  # the paper's iiwa (A7 locked)


def joint_margins(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The joint-range margins (q - lower, upper - q), >= 0 inside the range."""
    return np.concatenate([q - lower, upper - q])


@pytest.fixture(scope="module")
def setup():
    scenario = load_shipped("kuka-paper")
    robot = build_arm(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    lo, hi = spec.state_box()
    states = np.random.default_rng(3).uniform(lo, hi, size=(40, 12))
    return scenario, robot, spec, states


def test_fk_matches_pinocchio(setup) -> None:
    _, robot, spec, states = setup
    fk = np.asarray(jax.vmap(lambda q: ee_position(spec.kinematics, q))(jnp.asarray(states[:, :NQ], jnp.float32)))
    expected = np.array([robot.ee_position(x[:NQ]) for x in states])
    assert np.max(np.abs(fk - expected)) < 1e-5


def test_fk_jacobian_matches_pinocchio(setup) -> None:
    _, robot, spec, states = setup
    jac = jax.jit(jax.jacfwd(lambda q: ee_position(spec.kinematics, q)))
    for x in states[:5]:
        _, expected = robot.ee_position_jacobian(x[:NQ])
        assert np.max(np.abs(np.asarray(jac(jnp.asarray(x[:NQ], jnp.float32))) - expected)) < 1e-4


def test_failure_value_matches_numpy(setup) -> None:
    scenario, robot, spec, states = setup
    cylinder = scenario.obstacles[0]
    got = np.asarray(jax.vmap(lambda x: failure_value(spec, x))(jnp.asarray(states, jnp.float32)))
    for x, value in zip(states, got):
        q, v = x[:NQ], x[NQ:]
        expected = min(float(cylinder.signed_distance(robot.ee_position(q)[None])[0]),
                       float(np.min(joint_margins(q, robot.q_lower, robot.q_upper))),
                       float(np.min(robot.v_max - np.abs(v))))
        assert value == pytest.approx(expected, abs=1e-5)


@pytest.mark.slow  # 12 s; tests/unit/safety/test_arm_value_layer.py compares the JAX V_b with numpy on three arms
def test_braking_labels_match_braking_value(setup) -> None:
    scenario, robot, spec, states = setup
    braking = braking_value_function(scenario, robot)
    got = np.asarray(jax.vmap(lambda x: braking_value(spec, x))(jnp.asarray(states, jnp.float32)))
    expected = np.array([braking.value(x) for x in states])
    assert np.max(np.abs(got - expected)) < 1e-4
