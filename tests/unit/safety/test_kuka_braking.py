"""The braking safe set: gradient, and soundness by simulating the braking policy."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.control.arm_controllers import braking_value_function
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped
from svmpc.systems.fixed_base_arm import FixedBaseArm

from derivative_checks import numeric_jacobian


@pytest.fixture(scope="module")
def setup():
    scenario = load_shipped("kuka-paper")
    robot = build_arm(scenario)
    return scenario, robot, braking_value_function(scenario, robot)


def _sample(robot: FixedBaseArm, rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.uniform(0.8 * robot.q_lower, 0.8 * robot.q_upper, (n, 6))
    q[:, 0] = rng.uniform(-1.2, 1.2, n)
    q[:, 1] = rng.uniform(0.2, 1.0, n)
    q[:, 3] = rng.uniform(-1.6, -0.6, n)
    v = rng.uniform(-0.9 * robot.v_max, 0.9 * robot.v_max, (n, 6))
    return np.hstack([q, v])


def test_implements_protocol(setup) -> None:
    _, _, value = setup
    assert isinstance(value, SafetyValueFunction) and value.state_dim == 12


def test_gradient_matches_finite_differences(setup) -> None:
    _, robot, value = setup
    rng = np.random.default_rng(3)
    checked = 0
    for x in _sample(robot, rng, 20):
        v, g = value.value_and_gradient(x)
        fd = numeric_jacobian(value.value, x, step=1e-6)
        if np.max(np.abs(fd)) > 1e3:  # straddles a kink of the min (rare)
            continue
        np.testing.assert_allclose(g, fd, atol=1e-4)
        checked += 1
    assert checked >= 15


def test_braking_is_sound_by_simulation(setup) -> None:
    """From sampled states with V_b >= 0, the braking policy on the true plant never fails."""
    scenario, robot, value = setup
    rng = np.random.default_rng(4)
    kept = 0
    for x in _sample(robot, rng, 200):
        if value.value(x) < 0.0:
            continue
        kept += 1
        # soundness condition: the torque limits realise braking along the way
        assert value.torque_margin(x) >= 0.0
        state = x.copy()
        for _ in range(60):
            tau = value.safe_control(state)
            state = robot.step(state, tau, scenario.task.time_step, 10)
            d = float(value.collision.pair_distances(state[:6]).min())
            assert d > 0.0
            assert np.all(state[:6] >= robot.q_lower) and np.all(state[:6] <= robot.q_upper)
        assert np.max(np.abs(state[6:])) < 0.05  # at rest
        if kept >= 12:
            break
    assert kept >= 12


def test_value_negative_inside_cylinder(setup) -> None:
    scenario, robot, value = setup
    # find a configuration with the end effector inside the cylinder
    rng = np.random.default_rng(5)
    for x in _sample(robot, rng, 2000):
        if float(value.collision.pair_distances(x[:6]).min()) < 0.0:
            assert value.value(x) < 0.0
            return
    pytest.skip("no sample inside the cylinder")


def test_braking_on_the_plant_stops_where_the_model_stops(setup) -> None:
    """The zero-order-hold braking torque stops every joint within 2 mrad of the certificate's stop point.

    (With plain RNEA torques the plant brakes slower and stop points moved by up to 93.5 mrad:
    5 of 3,000 braking-set states then left a joint range.)
    """
    scenario, robot, value = setup
    rng = np.random.default_rng(8)
    for x in _sample(robot, rng, 6):
        v0 = x[6:]
        t_stop = value.stop_times(v0)
        q_stop = value.braking_state(x, float(np.max(t_stop)))[:6]
        state = x.copy()
        for _ in range(int(np.ceil(np.max(t_stop) / scenario.task.time_step)) + 3):
            state = robot.step(state, value.safe_control(state), scenario.task.time_step, scenario.task.plant_substeps)
        assert np.max(np.abs(state[:6] - q_stop)) < 2e-3
        assert np.max(np.abs(state[6:])) < 1e-3


@pytest.mark.parametrize("state", [None, "abcdefghijkl", [1j] * 12, np.zeros(12, complex), [None] * 12,
                                   {"q": 1}, object(), np.zeros(11), np.full(12, np.nan), [[1.0] * 6, [1.0] * 5]])
def test_bad_states_raise_state_error(setup, state):
    from svmpc.errors import StateError

    _, robot, vf = setup
    for query in (vf.value, vf.value_and_gradient, robot.check_state):
        with pytest.raises(StateError):
            query(state)


@pytest.mark.parametrize("state", [None, "abcd", [1j, 0, 0, 0], [None] * 4, object(), np.zeros(3), [[1, 2], [3]]])
def test_control_affine_check_state_raises_state_error(state):
    from svmpc.errors import StateError
    from svmpc.systems.builtin_systems import builtin_system

    with pytest.raises(StateError):
        builtin_system("dubins4d", {}, where="test").check_state(state)
