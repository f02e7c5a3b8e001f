"""The braking value with self-collision pairs: they enter the minimum, soundly, with the right gradient,
and the compiled value row computes the same numbers."""

from __future__ import annotations

from dataclasses import replace

import crocoddyl
import numpy as np
import pytest

from svmpc.control import native_build
from svmpc.errors import ConfigError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm

from derivative_checks import check_gradient
from shipped_files import REPO_ROOT


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_self.toml")
    robot = build_arm(scenario)
    on = BrakingValueFunction.from_scenario(scenario, robot)
    off = BrakingValueFunction.from_scenario(replace(scenario, self_collision=False), robot)
    return scenario, robot, on, off


def _states(robot, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield np.concatenate([rng.uniform(robot.q_lower + 0.2, robot.q_upper - 0.2),
                              rng.uniform(-0.8, 0.8, robot.nq) * robot.v_max])


def _self_bound(vf, x):
    """min over the braking path's samples of the self pairs' distances less the inter-sample bound."""
    n = vf.n
    v = x[n:]
    times = vf.sample_times(v)
    pairs = vf.collision.self_collision
    slack = 0.5 * vf.sample_dt * (pairs.reach_radii() @ np.abs(v))
    return min(float((pairs.pair_distances(vf.braking_state(x, t)[:n]) - slack).min()) for t in times)


@pytest.fixture(scope="module")
def self_limited(panda):
    """States whose braking value is set by a self pair (below the obstacles', stop and speed terms)."""
    _, robot, on, off = panda
    found = []
    for x in _states(robot, 400, seed=2):
        value, other = on.value(x), off.value(x)
        if value < other - 1e-3 and abs(value) < 0.2:
            found.append(x)
        if len(found) == 6:
            return found
    raise AssertionError("no state whose braking value is a self pair's")


def test_self_pairs_enter_the_minimum(panda, self_limited):
    _, robot, on, off = panda
    for x in self_limited:
        assert on.value(x) == pytest.approx(_self_bound(on, x), abs=1e-12)
        assert on.value(x) < off.value(x)
    for x in _states(robot, 30, seed=9):  # in general: the smaller of the obstacle value and the self bound
        assert on.value(x) == pytest.approx(min(off.value(x), _self_bound(on, x)), abs=1e-12)


def test_gradient_of_the_self_term_matches_finite_differences(panda, self_limited):
    _, _, on, _ = panda
    for x in self_limited:
        _, grad = on.value_and_gradient(x)
        check_gradient(on.value, grad, x, rtol=1e-4, atol=1e-6, step=1e-7)


def test_nonnegative_value_keeps_the_braking_path_out_of_self_contact(panda):
    """V_b >= 0: along the exact braking path (every millisecond) no two checked spheres overlap."""
    _, robot, on, _ = panda
    checked = 0
    for x in _states(robot, 300, seed=4):
        if on.value(x) < 0.0:
            continue
        v = x[robot.nq:]
        path = np.array([on.braking_state(x, t)[: robot.nq]
                         for t in np.arange(0.0, float(np.max(on.stop_times(v))) + 1e-3, 1e-3)])
        assert on.collision.self_collision.pair_distances_along(path).min() >= 0.0
        checked += 1
        if checked == 8:
            break
    assert checked == 8


def test_compiled_value_row_includes_the_self_pairs(panda, self_limited):
    try:
        native_build.arm_rows_module()
    except native_build.NativeBuildError as exc:
        pytest.skip(f"compiled arm rows not buildable here: {exc}")
    from svmpc.control.native_arm_rows import ArmRowFactory

    _, robot, on, _ = panda
    factory = ArmRowFactory(on.collision)
    state = crocoddyl.StateMultibody(robot.model)
    row = factory.value_row(state, robot.nq, on, 1.0)
    for x in list(self_limited) + list(_states(robot, 30, seed=6)):
        r, rx, _ = factory.module.evaluate_residual(row, x, np.zeros(robot.nq))
        value, grad = on.value_and_gradient(x)
        assert float(np.atleast_1d(r)[0]) == pytest.approx(value, abs=1e-12)
        np.testing.assert_allclose(np.reshape(rx, -1), grad, rtol=0, atol=1e-10)


def test_learned_values_refuse_self_collision(panda):
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec

    scenario, robot, _, _ = panda
    with pytest.raises(ConfigError, match="self = true"):
        ArmSafetySpec.from_scenario(scenario, robot)


def test_a_diverged_iterate_skips_the_self_samples_and_keeps_the_value(panda, monkeypatch):
    """Far beyond the speed limits the speed term is below anything a self pair can reach: V_b is that term,
    computed without sampling the pairs (a solver's diverged iterate would otherwise sample them for long)."""
    _, robot, on, off = panda
    x = np.concatenate([np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]), np.full(robot.nq, 60.0)])
    calls = []
    monkeypatch.setattr(type(on.collision.self_collision), "pair_distances_along",
                        lambda self, qs: calls.append(len(qs)) or np.zeros((len(qs), self.pair_count)))
    value, grad = on.value_and_gradient(x)
    assert not calls and value < float(np.min(robot.v_max)) - 60.0 + 1e-9  # a stop or speed term
    assert value == off.value(x) and np.array_equal(grad, off.value_and_gradient(x)[1])


def test_the_model_error_tube_widens_the_self_term_too(panda, self_limited):
    """With a deceleration error bound each centre may leave the model's path by rho . (tube v^2): the self
    term subtracts both spheres', and its gradient stays the active term's."""
    _, robot, on, _ = panda
    tubed = BrakingValueFunction(robot, on.collision, on.a_lo, on.a_hi, on.tau_max, on.sample_dt, on.control_dt,
                                 on.plant_substeps, decel_error=np.full(robot.nq, 0.1))
    for x in self_limited[:3]:
        value, grad = tubed.value_and_gradient(x)
        assert value < on.value(x)
        check_gradient(tubed.value, grad, x, rtol=1e-4, atol=1e-6, step=1e-7)
