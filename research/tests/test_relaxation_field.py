"""The learned relaxation field of the braking value's cylinder term: features, value, training, records."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.errors import ArtifactError
from svmpc.safety.learned.arm_hj_residual import braking_path_features, braking_terms
from svmpc.safety.learned.braking_extension import (
    BrakingExtensionValueFunction,
    ExtensionFamily,
    FieldRelaxation,
    load_extension_record,
    sample_extension,
    sample_family,
    save_extension_verification,
    verify_braking_extension,
)
from svmpc.safety.learned.plan_policy import PlanConfig
from svmpc.safety.learned.relaxation_field import FieldEvaluator, RelaxationField, load_field, save_field
from svmpc.safety.learned.relaxation_training import (
    RelaxationLabels,
    RelaxationTrainingConfig,
    admitted_counts,
    relaxation_labels,
    train_field,
)
from arm_extension_setup import arm_extension_setup

SMALL_PLAN = PlanConfig(horizon=10, iterations=60)


def random_field(seed: int = 0, c_max: float = 0.06) -> RelaxationField:
    rng = np.random.default_rng(seed)
    sizes = [9, 8, 1]
    layers = tuple((rng.normal(size=(a, b)).astype(np.float32) / np.sqrt(a), rng.normal(size=b).astype(np.float32))
                   for a, b in zip(sizes[:-1], sizes[1:]))
    return RelaxationField(layers, np.zeros(9, np.float32), np.ones(9, np.float32), c_max, 0.002)


@pytest.fixture(scope="module")
def setup():
    return arm_extension_setup(0.03, 32, 5)


def test_features_start_with_the_braking_terms(setup) -> None:
    _, _, spec, _, _, states, _ = setup
    f = np.asarray(jax.vmap(lambda s: braking_path_features(spec, s))(jnp.asarray(states, jnp.float32)))
    terms = np.asarray(jax.vmap(lambda s: jnp.stack(braking_terms(spec, s)))(jnp.asarray(states, jnp.float32)))
    assert f.shape == (32, 9) and np.all(np.isfinite(f))
    np.testing.assert_allclose(f[:, :3], terms, atol=1e-6)
    assert np.all(f[:, 3] <= f[:, 4] + 0.011)  # the closest approach is on the path (sampled every 10 ms)
    assert np.all(f[:, 5] >= 0.0) and np.all(f[:, 8] > 0.0)


def test_zero_field_family_is_the_constant_extension(setup) -> None:
    """Same draws, same states: the constant relaxation is the zero field with its level as offset."""
    _, _, spec, _, batch, _, _ = setup
    a, ra = sample_extension(batch, spec, 0.02, 40, np.random.default_rng(9))
    b, rb = sample_family(ExtensionFamily(batch, 0.03), spec, 0.02, 40, np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ra, rb)


def test_learned_relaxation_value_and_gradient(setup) -> None:
    """V with a field crosses zero where r = c(x) + level, never drops below V_b, and its gradient matches FD."""
    _, _, spec, braking, _, states, needed = setup
    field = random_field()
    evaluator = FieldEvaluator(field, spec)
    c = evaluator(states)
    assert np.all((c > 0.0) & (c < field.c_max))
    level = -0.01
    vf = braking.relaxed(FieldRelaxation(evaluator, level))
    checked = 0
    for x, r, ci in zip(states, needed, c):
        v = vf.value(x)
        assert v >= braking.value(x) - 1e-9
        assert (v >= 0.0) == (r <= ci + level) or abs(r - (ci + level)) < 1e-4
        value, g = vf.value_and_gradient(x)
        eps = 1e-4  # the field runs in float32
        fd = np.array([(vf.value(x + eps * e) - vf.value(x - eps * e)) / (2 * eps) for e in np.eye(12)])
        if np.max(np.abs(fd - g)) > 1e-2 * max(1.0, np.max(np.abs(fd))) and np.max(np.abs(fd)) > 1e2:
            continue  # straddles a kink of the min or of the path's argmin
        np.testing.assert_allclose(g, fd, atol=2e-2, rtol=2e-2)
        checked += 1
    assert checked >= 20


def test_field_file_round_trip_and_refusals(setup, tmp_path) -> None:
    scenario, _, spec, _, _, states, _ = setup
    field = random_field(1)
    path = save_field(field, scenario, {"note": "test"}, "test", tmp_path / "field.json")
    loaded, record = load_field(scenario, path)
    assert loaded.params_sha256() == field.params_sha256() == record["params_sha256"]
    np.testing.assert_allclose(FieldEvaluator(loaded, spec)(states), FieldEvaluator(field, spec)(states), atol=1e-7)
    other = dataclasses.replace(scenario, cylinder=dataclasses.replace(scenario.cylinder, radius=0.2))
    with pytest.raises(ArtifactError, match="another scenario"):
        load_field(other, path)
    text = path.read_text().replace('"c_max": 0.06', '"c_max": 0.07')
    (tmp_path / "edited.json").write_text(text)
    with pytest.raises(ArtifactError, match="recorded hash"):
        load_field(scenario, tmp_path / "edited.json")
    with pytest.raises(ArtifactError, match="no relaxation field"):
        load_field(scenario, tmp_path / "missing.json")


def test_admitted_counts() -> None:
    score = np.arange(10.0)[::-1]  # state i has score 9 - i
    saved = np.ones(10, bool)
    saved[3] = False  # the 4th best is unsaved
    counts = admitted_counts(score, saved)
    assert counts["0.002"] == 3 and counts["0.01"] == 3
    assert admitted_counts(score, np.ones(10, bool))["0.002"] == 10


def test_training_learns_a_planted_relaxation(setup) -> None:
    """Synthetic labels saved iff r <= 0.02 + 0.01 * tanh(feature 6): the fit beats the constant rule."""
    _, _, spec, _, batch, _, _ = setup
    x, r = sample_extension(batch, spec, 0.06, 3000, np.random.default_rng(2))
    f = np.asarray(jax.vmap(lambda s: braking_path_features(spec, s))(jnp.asarray(x, jnp.float32)))
    truth = 0.02 + 0.01 * np.tanh((f[:, 6] - f[:, 6].mean()) / f[:, 6].std())
    labels = RelaxationLabels(x, r, np.where(r <= truth, 1.0, -1.0), f)
    config = RelaxationTrainingConfig(states=3000, held_out=800, iterations=600, width=16)
    field, report = train_field(labels, config)
    assert report["loss_held_out"] < 0.3
    admitted = report["held_out_admitted"]
    assert admitted["field"]["0.01"] > admitted["constant"]["0.01"]
    assert isinstance(field, RelaxationField) and len(field.layers) == 3


def test_labels_are_cached(setup, tmp_path) -> None:
    scenario, _, spec, _, _, _, _ = setup
    config = RelaxationTrainingConfig(states=64, seed=3)
    first = relaxation_labels(scenario, spec, config, tmp_path)
    assert first.states.shape == (64, 12) and first.features.shape == (64, 9)
    assert np.all((first.needed > 0.0) & (first.needed <= config.c_max))
    again = relaxation_labels(scenario, spec, config, tmp_path)
    np.testing.assert_array_equal(first.plan_value, again.plan_value)


def test_learned_extension_verification_record(setup, tmp_path) -> None:
    """A (loose) verification of a field: its record is tied to the field's weights."""
    scenario, robot, _, _, _, _, _ = setup
    field = random_field(2)
    result = verify_braking_extension(scenario, robot, eps=0.3, beta=0.05, plan=SMALL_PLAN, volume_samples=2000,
                                      field=field)
    assert result.mode == "learned-extension"
    path = save_extension_verification(result, scenario, "test", tmp_path / "learned.json", field)
    record = load_extension_record(scenario, path, field)
    assert record["field"]["params_sha256"] == field.params_sha256()
    with pytest.raises(ArtifactError, match="another relaxation field"):
        load_extension_record(scenario, path, random_field(3))
    with pytest.raises(ArtifactError, match="not a braking-extension record"):
        load_extension_record(scenario, path)  # the constant relaxation's loader refuses it
    field_path = save_field(field, scenario, {}, "test", tmp_path / "field.json")
    assert field_path.is_file()
    if result.passed:
        assert result.level is not None and result.volume["extension_fraction"] > 0.0


def test_learned_extension_value_function_loads(setup, tmp_path, monkeypatch) -> None:
    scenario, robot, spec, braking, _, states, needed = setup
    import svmpc.safety.learned.braking_extension as ext

    field = random_field(4)
    field_path = save_field(field, scenario, {}, "test", tmp_path / "field.json")
    monkeypatch.setattr(ext, "load_field", lambda sc: load_field(sc, field_path))
    record = {"mode": "learned-extension", "safety_hash": scenario.safety_hash(), "level": -0.005, "plan": {},
              "field": {"params_sha256": field.params_sha256()}, "eps": 0.01, "beta": 1e-6, "violations": 0,
              "samples": 1, "eps_achieved": 0.0, "confidence": 1.0, "volume": {}}
    import json

    (tmp_path / "record.json").write_text(json.dumps(record))
    vf = BrakingExtensionValueFunction.load(scenario, robot, tmp_path / "record.json", learned=True)
    assert "learned extension" in vf.describe()
    c = FieldEvaluator(field, spec)(states)
    for x, r, ci in zip(states[:10], needed[:10], c[:10]):
        assert (vf.value(x) >= 0.0) == (r <= ci - 0.005) or abs(r - ci + 0.005) < 1e-4


def test_the_shipped_field_and_record_load_for_the_default_scenario(setup) -> None:
    """``--value learned`` loads the committed field and its record; the extension is E_level of the field."""
    scenario, robot, spec, braking, _, states, needed = setup
    vf = BrakingExtensionValueFunction.load(scenario, robot, learned=True)
    assert vf.record["passed"] and vf.field is not None and vf.level == pytest.approx(vf.record["level"])
    assert "learned extension" in vf.describe()
    c = vf.field(states) + vf.level
    inside = states[(needed <= c - 1e-3)]
    assert inside.shape[0] >= 3
    assert all(vf.value(x) >= 0.0 > braking.value(x) for x in inside[:5])
    outside = states[needed >= c + 1e-3]
    assert all(vf.value(x) < 0.0 for x in outside[:5])


def test_cli_describes_the_field_and_refuses_a_missing_one(tmp_path) -> None:
    from typer.testing import CliRunner

    from svmpc.cli import learned_commands  # noqa: F401  (registers the commands)
    from svmpc.cli.app import app

    described = CliRunner().invoke(app, ["value", "kuka-relaxation"])
    assert described.exit_code == 0 and "params_sha256" in described.output
    missing = CliRunner().invoke(app, ["verify", "kuka", "--mode", "learned-extension",
                                       "--field", str(tmp_path / "none.json")])
    assert missing.exit_code != 0
    wrong_mode = CliRunner().invoke(app, ["verify", "kuka", "--field", str(tmp_path / "none.json")])
    assert wrong_mode.exit_code != 0 and "--field is for" in wrong_mode.output


def test_a_broken_label_cache_is_ignored_not_a_crash(tmp_path):
    from svmpc.safety.learned.relaxation_training import _read_cached_labels

    garbage = tmp_path / "labels.npz"
    garbage.write_bytes(b"not an archive")
    assert _read_cached_labels(garbage, 4) is None
    short = tmp_path / "short.npz"
    np.savez(short, states=np.zeros((3, 12)), needed=np.zeros(3), plan_value=np.zeros(3), features=np.zeros((3, 5)))
    assert _read_cached_labels(short, 4) is None
    good = tmp_path / "good.npz"
    np.savez(good, states=np.zeros((4, 12)), needed=np.array([0.0, 1.0, np.inf, 2.0]), plan_value=np.zeros(4),
             features=np.zeros((4, 5)))
    assert _read_cached_labels(good, 4).needed[2] == np.inf
