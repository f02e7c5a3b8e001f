"""The plan-then-brake policy and the verified relaxation of the braking value's cylinder term."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.geometry.solid_shapes import Cylinder

from svmpc.errors import ArtifactError
from svmpc.safety.learned.arm_hj_residual import braking_value, failure_value
from svmpc.safety.braking_extension import (
    BrakingExtensionValueFunction,
    load_extension_record,
    rollout_plan_then_brake,
    save_extension_record,
    verify_braking_extension,
)
from svmpc.safety.plan_policy import PlanConfig, PlanValues, plan_margins
from svmpc.safety.value_function import SafetyValueFunction
from arm_extension_setup import arm_extension_setup
from derivative_checks import numeric_jacobian

SMALL_PLAN = PlanConfig(horizon=10, iterations=60)


@pytest.fixture(scope="module")
def setup():
    return arm_extension_setup(0.02, 24, 3)


def test_relaxation_zero_is_the_braking_value(setup) -> None:
    scenario, robot, spec, braking, batch, states, _ = setup
    same = braking.relaxed(0.0)
    for x in states[:5]:
        assert same.value(x) == pytest.approx(braking.value(x), abs=1e-12)


def test_relaxation_needed_matches_the_relaxed_value(setup) -> None:
    """r(x) (float32 JAX) is where the float64 relaxed value crosses zero; the extension's states are outside the braking set."""
    _, robot, _, braking, _, states, needed = setup
    assert np.all(needed > 0.0) and np.all(needed <= 0.02)
    for x, r in zip(states[:8], needed[:8]):
        assert braking.value(x) < 1e-4
        above = braking.relaxed(r + 2e-4)
        below = braking.relaxed(max(r - 2e-4, 0.0))
        assert above.value(x) >= 0.0 > below.value(x)


def test_relaxation_is_zero_inside_the_braking_set(setup) -> None:
    _, _, spec, _, batch, _, _ = setup
    lo, hi = spec.state_box()
    x = np.random.default_rng(4).uniform(lo, hi, size=(2000, 12))
    vb, needed = batch(x), batch.relaxation_needed(x)
    assert np.all(needed[vb >= 0.0] == 0.0)
    assert np.all(needed[vb < 0.0] > 0.0)


def test_relaxed_gradient_matches_finite_differences(setup) -> None:
    _, robot, _, braking, _, states, needed = setup
    checked = 0
    for x, r in zip(states, needed):
        vf = braking.relaxed(float(r))
        _, g = vf.value_and_gradient(x)
        fd = numeric_jacobian(vf.value, x, step=1e-6)
        if np.max(np.abs(fd)) > 1e3:  # straddles a kink of the min
            continue
        np.testing.assert_allclose(g, fd, atol=1e-4)
        checked += 1
    assert checked >= 10


@pytest.mark.slow  # ~38 s
def test_plan_value_is_achieved_by_its_plan(setup) -> None:
    """y_h >= V_b, and replaying the returned plan on the model achieves y_h = min(l(x0), its margins)."""
    scenario, _, spec, _, batch, states, _ = setup
    plans = PlanValues(spec, scenario.task.time_step, SMALL_PLAN)
    y, a = plans(states[:8])
    vb = batch(states[:8])
    assert np.all(y >= vb - 1e-6)
    for x0, yi, vi, plan in zip(states[:8], y, vb, a):
        if yi > vi + 1e-6:  # the plan branch is active
            x = jnp.asarray(x0, jnp.float32)
            margins = plan_margins(spec, x, jnp.asarray(plan, jnp.float32), scenario.task.time_step)
            achieved = min(float(jnp.min(margins)), float(failure_value(spec, x)))
            assert achieved == pytest.approx(yi, abs=2e-5)
    # the optimiser saves some of these states the braking policy cannot
    assert np.mean(y >= 0.0) > 0.5
    assert float(braking_value(spec, jnp.asarray(states[0], jnp.float32))) < 1e-4


@pytest.mark.slow  # 25 s of plant rollouts; test_safe_control_brakes_inside_and_plans_outside keeps the policy's step
def test_plan_then_brake_saves_planned_states_on_the_plant(setup) -> None:
    scenario, robot, spec, _, batch, states, _ = setup
    plans = PlanValues(spec, scenario.task.time_step, SMALL_PLAN)
    y, _ = plans(states)
    saved = states[y >= 0.002][:6]
    assert saved.shape[0] >= 3
    failed = rollout_plan_then_brake(robot, spec, saved, scenario, plans, batch)
    assert not failed.any()


def test_verification_record_round_trip_and_refusals(setup, tmp_path) -> None:
    from svmpc.studies.arm_compare import arm_run_scenario

    full, robot, _, _, _, _, _ = setup
    scenario = arm_run_scenario(full, steps=30)  # a short rollout per sample: the record is what is tested
    result = verify_braking_extension(scenario, "test", robot, eps=0.5, beta=0.2, plan=SMALL_PLAN,
                                      volume_samples=500)  # a loose certificate: the record is what is tested
    n = math.ceil((2 / 0.5) * (math.log(1 / 0.2) + 1))
    assert result.samples == n
    path = save_extension_record(result, tmp_path / "record.json")
    record = load_extension_record(scenario, path)
    assert record == result and record.mode == "braking-extension" and record.samples == n
    vf = BrakingExtensionValueFunction.load(scenario, robot, path)
    assert isinstance(vf, SafetyValueFunction)
    assert "braking set" in vf.describe()
    other = dataclasses.replace(scenario, obstacles=(Cylinder.vertical((0.52, 0.0), 0.2, 0.0, 1.0),))
    with pytest.raises(ArtifactError, match="another scenario"):
        load_extension_record(other, path)
    with pytest.raises(ArtifactError, match="no braking-extension verification"):
        load_extension_record(scenario, tmp_path / "missing.json")


def test_safe_control_brakes_inside_and_plans_outside(setup) -> None:
    scenario, robot, spec, braking, _, states, needed = setup
    vf = BrakingExtensionValueFunction(braking, 0.01, SMALL_PLAN)
    vf.attach_plans(PlanValues(spec, scenario.task.time_step, SMALL_PLAN))
    x = states[int(np.argmax(needed))]  # the deepest state: a step of the plan does not reach the braking set
    tau = vf.safe_control(x)
    assert tau.shape == (6,) and np.all(np.abs(tau) <= robot.torque_limits + 1e-9)
    # following: the next state (on the plant) continues the same plan
    nxt = robot.step(x, tau, scenario.task.time_step, scenario.task.plant_substeps)
    vf.safe_control(nxt)
    assert braking.value(nxt) >= 0.0 or vf.follower._step == 2
    inside = np.concatenate([robot.q_lower * 0.0 + 0.1, np.zeros(6)])
    if braking.value(inside) >= 0.0:
        np.testing.assert_allclose(vf.safe_control(inside), braking.safe_control(inside))


def test_batch_braking_value_matches_the_jax_port(setup) -> None:
    _, _, spec, _, batch, states, _ = setup
    direct = np.asarray(jax.vmap(lambda s: braking_value(spec, s))(jnp.asarray(states, jnp.float32)))
    np.testing.assert_allclose(batch(states), direct, atol=1e-6)


def test_the_shipped_record_loads_for_the_default_scenario(setup) -> None:
    """The study's ``--value extended`` loads the committed record (its figures kept); its value is V_b's, relaxed."""
    scenario, robot, _, braking, _, states, needed = setup
    vf = BrakingExtensionValueFunction.load(scenario, robot)
    assert vf.record.passed and vf.level == pytest.approx(vf.record.level) == pytest.approx(0.0113126, abs=1e-6)
    assert (vf.record.violations, vf.record.samples, vf.record.calibration_violations) == (2, 2964, 225)
    assert vf.record.volume["extension_fraction"] == pytest.approx(0.0054)
    assert "verified extension" in vf.describe()
    inside = states[needed <= vf.level - 1e-3]
    assert inside.shape[0] >= 3
    assert all(vf.value(x) >= 0.0 > braking.value(x) for x in inside[:5])


@pytest.mark.slow  # ~50 s: plans solved on the plant in both branches
def test_a_prepared_plan_is_followed_when_still_good_and_replaced_when_not(setup) -> None:
    """The fallback's background plan: used if its replay from the actual state keeps y_h >= 0, else solved anew."""
    scenario, _, spec, braking, _, states, needed = setup
    vf = BrakingExtensionValueFunction(braking, 0.02, SMALL_PLAN)
    plans = PlanValues(spec, scenario.task.time_step, SMALL_PLAN)
    vf.attach_plans(plans)
    y, _ = plans(states)
    x = states[int(np.argmax(y))]  # a state the plan saves with the largest margin
    assert y.max() >= 0.0
    vf.prepare_safe_control(x)
    vf.safe_control(x)
    t = vf.follower.timing
    assert (t.prepared, t.used_prepared, t.on_the_spot) == (1, 1, 0)
    np.testing.assert_allclose(vf.follower._plan, plans(x[None])[1][0], atol=1e-6)
    # the actual state is past joint 1's upper limit (l < 0): no plan's replay is >= 0 there, so it is solved anew
    vf.follower.reset()
    far = x.copy()
    far[0] = spec.q_upper[0] + 0.01
    vf.prepare_safe_control(x)
    vf.safe_control(far)
    assert (t.prepared, t.used_prepared, t.on_the_spot) == (2, 1, 1)
    vf.follower.drain()
    assert len(t.solve_seconds) == 3 and len(t.waits) == 2
    inside = np.concatenate([np.zeros(6), np.zeros(6)])
    if braking.value(inside) >= 0.0:
        vf.prepare_safe_control(inside)  # inside the braking set: nothing to prepare
        assert t.prepared == 2
