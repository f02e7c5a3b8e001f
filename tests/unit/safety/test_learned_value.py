"""Checkpoints, the learned value's protocol, the shipped arm checkpoint's pinned values, the factories."""

from __future__ import annotations

import dataclasses
import shutil

import jax
import numpy as np
import pytest

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.errors import ArtifactError
from svmpc.safety.learned import network
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem
from svmpc.safety.learned.checkpoint import VERIFICATION_FILE, default_checkpoint_path, load_checkpoint, save_checkpoint
from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.learned.network import NetworkConfig
from svmpc.safety.learned.value_model import params_to_numpy
from svmpc.safety.value_function import SafetyValueFunction

from derivative_checks import numeric_jacobian
from shipped_files import REPO_ROOT

NET = NetworkConfig(input_dim=13, width=16, depth=2, omega0=5.0)


@pytest.fixture(scope="module")
def scenario():
    return load_arm_scenario(shipped_scenario_path("kuka_paper.toml"))


@pytest.fixture()
def folder(tmp_path, scenario):
    params = params_to_numpy(network.init_params(NET, jax.random.PRNGKey(0)))
    return save_checkpoint(tmp_path / "ckpt", params, NET, 1.0, 1.0, scenario, {"iterations": 0}, "test")


def _other_scenario(scenario):
    from svmpc.geometry.solid_shapes import Cylinder

    return dataclasses.replace(scenario, obstacles=(Cylinder.vertical((0.52, 0.0), 0.2, 0.0, 1.0),),
                               name="kuka-wider-cylinder")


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


def test_a_record_for_other_weights_is_ignored(folder, scenario, tmp_path) -> None:
    shipped = default_checkpoint_path() / VERIFICATION_FILE
    shutil.copy(shipped, folder / VERIFICATION_FILE)  # made for the shipped weights, not these
    assert load_checkpoint(folder, scenario).verification is None


def test_value_protocol_and_gradient(folder, scenario) -> None:
    spec = ArmSafetySpec.from_scenario(scenario)
    vf = LearnedValueFunction.from_checkpoint(load_checkpoint(folder, scenario), ArmValueProblem(spec), 0.05)
    assert isinstance(vf, SafetyValueFunction)
    lo, hi = spec.state_box()
    states = np.random.default_rng(1).uniform(0.8 * lo, 0.8 * hi, size=(4, 12))
    batch_v, batch_g = vf.batch_value_and_gradient(states)
    for x, bv, bg in zip(states, batch_v, batch_g):
        value, grad = vf.value_and_gradient(x)
        assert value == pytest.approx(bv - 0.05, abs=1e-5) and np.max(np.abs(grad - bg)) < 1e-4
        fd = numeric_jacobian(vf.value, x, step=1e-3)
        assert np.max(np.abs(fd - grad)) < 2e-2  # float32 central differences
    assert vf.batch_policy(states).shape == (4, 6)


def test_shipped_checkpoint_gives_the_values_it_gave_before_the_generic_path(scenario) -> None:
    """V(x, T) of ``kuka_deepreach`` at four seeded states, as computed at commit f9aa8cf."""
    spec = ArmSafetySpec.from_scenario(scenario)
    vf = LearnedValueFunction.from_checkpoint(load_checkpoint(default_checkpoint_path(), scenario),
                                              ArmValueProblem(spec), 0.0)
    lo, hi = spec.state_box()
    x = np.random.default_rng(3).uniform(lo, hi, size=(4, 12))
    before = [0.29759249091148376, -0.008875961415469646, 0.032950907945632935, 0.20862293243408203]
    np.testing.assert_allclose(vf.batch_value_and_gradient(x)[0], before, atol=1e-6)
    np.testing.assert_allclose([vf.value(s) for s in x], before, atol=1e-5)


def test_the_shipped_checkpoint_carries_its_union_record(scenario) -> None:
    record = load_checkpoint(default_checkpoint_path(), scenario).verification
    assert record is not None and record.mode == "braking-union" and record.samples == 2964
    assert record.level is None and record.volume["ratio_union_to_braking"] == 1.0  # nothing verified: the union is V_b


def test_learned_factories_need_a_record_of_the_scenario(tmp_path) -> None:
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.studies.arm_values import VALUE_FACTORIES, make_value_function

    general = load_arm_scenario(REPO_ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml")
    with pytest.raises(ArtifactError, match="no learned value shipped for scenario 'kuka'"):
        make_value_function("learned", general, build_arm(general))
    with pytest.raises(ArtifactError, match="no learned-value checkpoint"):
        make_value_function(f"learned:{tmp_path}", general, build_arm(general))
    assert {"learned", "extended", "braking-extended"} <= set(VALUE_FACTORIES)
    assert "learned-union" not in VALUE_FACTORIES
