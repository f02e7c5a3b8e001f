"""Checkpoints (atomic, scenario-checked) and the learned value function's protocol."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.errors import ArtifactError
from svmpc.safety.learned import network
from svmpc.safety.learned.checkpoint import (
    VERIFICATION_FILE, atomic_write_json, default_checkpoint_path, load_checkpoint, save_checkpoint,
)
from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.learned.network import NetworkConfig
from svmpc.safety.learned.value_model import params_to_numpy
from svmpc.safety.learned.verification import rollout_learned_policy
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa

NET = NetworkConfig(width=16, depth=2, omega0=5.0)


@pytest.fixture(scope="module")
def scenario():
    return load_kuka_scenario()


@pytest.fixture()
def folder(tmp_path, scenario):
    params = params_to_numpy(network.init_params(NET, jax.random.PRNGKey(0)))
    return save_checkpoint(tmp_path / "ckpt", params, NET, 1.0, 1.0, scenario, {"iterations": 0}, "test")


def _other_scenario(scenario):
    cylinder = dataclasses.replace(scenario.cylinder, radius=scenario.cylinder.radius + 0.05)
    return dataclasses.replace(scenario, cylinder=cylinder, name="kuka-wider-cylinder")


def test_round_trip_and_manifest(folder, scenario) -> None:
    ckpt = load_checkpoint(folder, scenario)
    assert ckpt.network == NET and ckpt.verification is None
    assert ckpt.manifest["safety_hash"] == scenario.safety_hash()
    assert {"jax", "optax", "python"} <= set(ckpt.manifest["software"])


def test_other_scenario_is_refused(folder, scenario) -> None:
    with pytest.raises(ArtifactError, match="another safety hash"):
        load_checkpoint(folder, _other_scenario(scenario))


def test_tampered_weights_are_refused(folder, scenario) -> None:
    (folder / "params.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(ArtifactError):
        load_checkpoint(folder, scenario)


def test_missing_checkpoint_is_one_line_error(tmp_path, scenario) -> None:
    with pytest.raises(ArtifactError, match="no learned-value checkpoint"):
        load_checkpoint(tmp_path / "absent", scenario)


def test_unverified_weights_need_delta(folder, scenario) -> None:
    with pytest.raises(ArtifactError, match="verify"):
        LearnedValueFunction.load(scenario, path=folder)
    # a verification record for other weights is ignored
    atomic_write_json(folder / VERIFICATION_FILE, {"params_sha256": "0" * 64, "safety_hash": scenario.safety_hash(), "delta": 0.1})
    assert load_checkpoint(folder, scenario).verification is None
    ckpt = load_checkpoint(folder, scenario)
    atomic_write_json(folder / VERIFICATION_FILE, {"params_sha256": ckpt.params_sha256, "safety_hash": scenario.safety_hash(), "delta": 0.1})
    assert LearnedValueFunction.load(scenario, path=folder).delta == 0.1


def test_value_protocol_gradient_and_delta(folder, scenario) -> None:
    robot = KukaIiwa()
    vf = LearnedValueFunction.load(scenario, robot, path=folder, delta=0.05)
    assert isinstance(vf, SafetyValueFunction)
    rng = np.random.default_rng(1)
    lo, hi = vf.spec.state_box()
    states = rng.uniform(0.8 * lo, 0.8 * hi, size=(6, 12))
    batch_v, batch_g = vf.batch_value_and_gradient(states)
    for x, bv, bg in zip(states, batch_v, batch_g):
        value, grad = vf.value_and_gradient(x)
        assert value == pytest.approx(bv - 0.05, abs=2e-4)
        assert np.max(np.abs(grad - bg)) < 2e-3
        fd = np.array([(vf.value(x + 1e-6 * e) - vf.value(x - 1e-6 * e)) / 2e-6 for e in np.eye(12)])
        assert np.max(np.abs(fd - grad)) < 1e-3
        tau = vf.safe_control(x)
        assert tau.shape == (NQ,) and np.all(np.abs(tau) <= robot.torque_limits + 1e-9)


def test_rollout_counts_failures(folder, scenario) -> None:
    vf = LearnedValueFunction.load(scenario, path=folder, delta=0.0)
    robot = vf.robot
    q = np.array([-1.5, 0.6, 0.0, -1.2, 0.0, 0.8])  # end effector far from the cylinder
    at_rest = np.concatenate([q, np.zeros(NQ)])
    # A1 racing into its range limit at its speed limit cannot stop in time
    doomed = np.concatenate([q, np.zeros(NQ)])
    doomed[0], doomed[NQ] = robot.q_upper[0] - 0.05, robot.v_max[0]
    short = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, duration=0.3))
    outcome = rollout_learned_policy(vf, np.stack([at_rest, doomed]), short)
    assert outcome.failed.tolist() == [False, True]


def test_learned_factories_are_registered_for_the_paper_scenario_only() -> None:
    from pathlib import Path

    from svmpc.errors import ConfigError
    from svmpc.scenarios.arm_scenario import load_any_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_study import VALUE_FACTORIES, make_value_function

    general = load_any_arm_scenario(Path(__file__).resolve().parents[1] / "examples" / "arms" / "iiwa_cylinder.toml")
    with pytest.raises(ConfigError, match="paper's iiwa scenario only"):
        make_value_function("learned", general, build_arm(general))  # registers the learned values on demand
    assert {"learned", "learned-union", "braking-extended"} <= set(VALUE_FACTORIES)


@pytest.mark.skipif(not (default_checkpoint_path() / "manifest.json").is_file(), reason="no shipped checkpoint")
def test_shipped_checkpoint_loads(scenario) -> None:
    ckpt = load_checkpoint(default_checkpoint_path(), scenario)
    assert ckpt.manifest["training"]["iterations"] > 0
    assert json.dumps(ckpt.manifest)


@pytest.mark.skipif(not (default_checkpoint_path() / "verification.json").is_file(), reason="shipped checkpoint not verified")
def test_shipped_checkpoint_is_verified(scenario) -> None:
    from svmpc.safety.learned.union_value_function import UNION_MODE, BrakingUnionValueFunction

    record = load_checkpoint(default_checkpoint_path(), scenario).verification
    assert record is not None and record["mode"] == UNION_MODE
    union = BrakingUnionValueFunction.load(scenario)
    if record["passed"]:
        assert record["eps_achieved"] <= record["eps"] and union.delta == record["delta"] >= 0.0
    else:  # nothing verified beyond the braking set: the union is the braking set
        assert record["delta"] is None and union.delta == float("inf")


@pytest.mark.slow
def test_shipped_extension_holds_on_fresh_samples(scenario) -> None:
    """Independent re-test of the verified extension (other seed, eps = 0.05 at beta = 1e-3)."""
    from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction
    from svmpc.safety.learned.verification import epsilon_bound, required_samples, rollout_union_policy, sample_extension

    union = BrakingUnionValueFunction.load(scenario)
    if not np.isfinite(union.delta):
        pytest.skip("no verified extension shipped")
    n = required_samples(0.05, 1e-3)
    states, _, _ = sample_extension(union, union.delta, n, np.random.default_rng(12345))
    _, failed = rollout_union_policy(union, states, scenario)
    assert epsilon_bound(n, int(failed.sum()), 1e-3) <= 0.05
