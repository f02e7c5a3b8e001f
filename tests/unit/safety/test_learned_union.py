"""The braking-lookahead policy and the union of the learned value with the braking set."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned import network
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value
from svmpc.safety.learned.checkpoint import save_checkpoint
from svmpc.safety.learned.lookahead_policy import (
    LookaheadPolicy, braking_acceleration, candidate_accelerations, step_model,
)
from svmpc.safety.learned.network import NetworkConfig
from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction
from svmpc.safety.learned.value_model import params_to_numpy
from svmpc.safety.value_function import SafetyValueFunction
NQ = 6  # the paper's iiwa (A7 locked)

NET = NetworkConfig(input_dim=13, width=16, depth=2, omega0=5.0)
DT = 0.01


@pytest.fixture(scope="module")
def scenario():
    return load_arm_scenario(shipped_scenario_path("kuka_paper.toml"))


@pytest.fixture(scope="module")
def robot(scenario):
    return build_arm(scenario)


@pytest.fixture(scope="module")
def spec(scenario, robot):
    return ArmSafetySpec.from_scenario(scenario, robot)


@pytest.fixture(scope="module")
def policy(spec):
    return LookaheadPolicy(spec, DT)


@pytest.fixture()
def folder(tmp_path, scenario):
    """Random weights whose output bias makes softplus ~ 0: V ~ B, optimistic, so the extension is not empty."""
    params = params_to_numpy(network.init_params(NET, jax.random.PRNGKey(0)))
    w, b = params[-1]
    params[-1] = (w * 0.0, b - 20.0)
    return save_checkpoint(tmp_path / "ckpt", params, NET, 1.0, 1.0, scenario, {"iterations": 0}, "test")


def _states(spec, count, seed):
    lo, hi = spec.state_box()
    return np.random.default_rng(seed).uniform(lo, hi, size=(count, lo.size))


def _doomed(robot):
    """A1 racing into its upper range limit at its speed limit: no policy can stop it."""
    x = np.concatenate([np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8]), np.zeros(NQ)])
    x[0], x[NQ] = robot.q_upper[0] - 0.05, robot.v_max[0]
    return x


def test_policy_brakes_inside_the_braking_set_and_picks_the_best_candidate_outside(spec, policy) -> None:
    x = _states(spec, 400, 1)
    vb = policy.braking_values(x)
    accel = policy(x)
    brake = np.asarray(jax.vmap(lambda s: braking_acceleration(spec, s, DT))(jnp.asarray(x, jnp.float32)))
    inside = vb >= 0.0
    assert inside.any() and (~inside).any()
    np.testing.assert_allclose(accel[inside], brake[inside], atol=1e-5)
    score = jax.jit(jax.vmap(lambda s: braking_value(spec, s)))
    for i in np.flatnonzero(~inside)[:20]:
        xi = jnp.asarray(x[i], jnp.float32)
        cands = candidate_accelerations(spec, xi, DT)
        scores = np.asarray(score(jax.vmap(lambda a: step_model(xi, a, DT))(cands)))
        chosen = float(score(step_model(xi, jnp.asarray(accel[i], jnp.float32), DT)[None])[0])
        assert chosen >= scores.max() - 1e-5


def test_candidates_respect_the_box_and_the_speed_cap(spec) -> None:
    x = jnp.asarray(_states(spec, 1, 2)[0], jnp.float32)
    cands = np.asarray(candidate_accelerations(spec, x, DT))
    assert cands.shape == (1 + 2 * NQ, NQ)
    assert np.all(cands >= np.array(spec.a_lower) - 1e-6) and np.all(cands <= np.array(spec.a_upper) + 1e-6)
    v_next = np.asarray(x[NQ:]) + DT * cands
    assert np.all(np.abs(v_next) <= np.maximum(0.98 * np.array(spec.v_max), np.abs(np.asarray(x[NQ:]))) + 1e-5)


def test_union_is_the_larger_branch_with_its_gradient(folder, scenario, robot) -> None:
    union = BrakingUnionValueFunction.load(scenario, robot, path=folder, delta=0.05)
    assert isinstance(union, SafetyValueFunction)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    learned = union.learned
    for x in _states(union.spec, 30, 5):
        v, g = union.value_and_gradient(x)
        vb, gb = braking.value_and_gradient(x)
        vl, gl = learned.value_and_gradient(x)
        assert v == pytest.approx(max(vb, vl)) == pytest.approx(union.value(x))
        np.testing.assert_allclose(g, gb if vb >= vl else gl)
        tau = union.safe_control(x)
        assert np.all(np.abs(tau) <= robot.torque_limits + 1e-9)


def test_union_without_a_verified_extension_is_the_braking_set(folder, scenario, robot) -> None:
    union = BrakingUnionValueFunction.load(scenario, robot, path=folder, delta=math.inf)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    for x in _states(union.spec, 10, 6):
        assert union.value(x) == pytest.approx(braking.value(x))


def test_factory_gives_the_shipped_union(scenario, robot) -> None:
    from svmpc.safety.learned.union_value_function import union_value_factory

    vf = union_value_factory(scenario, robot)
    assert isinstance(vf, BrakingUnionValueFunction) and math.isinf(vf.delta)
    assert vf.describe().startswith("braking set only")


def test_union_needs_a_union_record(folder, scenario, robot) -> None:
    with pytest.raises(ArtifactError, match="braking-union"):
        BrakingUnionValueFunction.load(scenario, robot, path=folder)


@pytest.mark.slow  # ~39 s: a whole scenario-approach verification
def test_union_verification_runs_end_to_end(folder, scenario, robot) -> None:
    """Tiny eps/beta and a 0.1 s horizon: the record is consistent, whatever the random weights give."""
    from svmpc.safety.learned.union_value_function import save_union_record, verify_union
    from svmpc.safety.learned.verification import required_samples

    short = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, duration=0.1))
    union = BrakingUnionValueFunction.load(short, robot, path=folder, delta=0.0)
    result = verify_union(union, short, "test", eps=0.3, beta=0.1, volume_samples=2000, braking_check_samples=20)
    assert result.samples == required_samples(0.3, 0.1)
    assert result.passed == (result.level is not None)
    assert result.settings["braking_check_samples"] == 20
    assert result.volume["ratio_union_to_braking"] >= 1.0 and result.volume["braking_fraction"] > 0.5
    save_union_record(result, union)
    reloaded = BrakingUnionValueFunction.load(short, robot, path=folder)
    assert reloaded.record == result


def test_verification_draws_are_not_the_training_draws(spec) -> None:
    from svmpc.safety.learned.verification import VOLUME_STREAM, verification_rng

    lo, hi = spec.state_box()
    pool = np.random.default_rng(0).uniform(lo, hi, size=(64, lo.size))  # a training stream for seed 0
    for stream in (verification_rng(0), verification_rng(0, VOLUME_STREAM)):
        drawn = stream.uniform(lo, hi, size=(64, lo.size))
        assert not np.isclose(drawn[:, None, :], pool[None, :, :]).all(axis=2).any()


def test_verify_rejects_an_unknown_mode(tmp_path) -> None:
    from cli_runner import svmpc_in_process

    done = svmpc_in_process("verify", "kuka-paper", "--mode", "both", cwd=tmp_path)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert "--mode must be" in lines[0] and "both" in lines[0]
    assert not any(tmp_path.iterdir())
