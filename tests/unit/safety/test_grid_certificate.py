"""The certified level of a grid value: scenario approach over safe-policy rollouts on the plant."""

import json

import re

import numpy as np
import pytest

from svmpc.errors import ConvergenceError
from svmpc.safety.grid_certificate import certificate_of, certify_level, safe_policy_failures
from svmpc.safety.scenario_approach import epsilon_bound, required_samples
from shipped_files import REPO_ROOT
from cli_runner import svmpc_in_process


def test_sample_counts_and_bounds():
    assert required_samples(0.01, 1e-6) == 2964
    assert epsilon_bound(2964, 0, 1e-6) == pytest.approx(0.00465, abs=1e-5)
    assert epsilon_bound(100, 100, 0.1) == 1.0


def test_certify_level_finds_the_first_level_without_failures(coarse_dubins_scenario, coarse_dubins_value):
    scenario = coarse_dubins_scenario
    lines = []
    certificate = certify_level(coarse_dubins_value, scenario.failure.margin_grid, scenario.sampling_box(),
                                horizon_s=1.0, time_step=0.01, eps=0.2, beta=0.1, seed=3,
                                levels=(0.0, 0.1, 0.3, 0.6), log=lines.append)
    assert certificate.samples == required_samples(0.2, 0.1)
    last = certificate.levels_tried[-1]
    assert last["failures"] == last["band_failures"] == 0 and certificate.level == last["level"]
    # a level is refused if either draw, uniform or boundary band, has a failure
    assert all(row["failures"] + row["band_failures"] > 0 for row in certificate.levels_tried[:-1])
    assert certificate.band == 0.1 and "band" in certificate.method and "band" in certificate.summary()
    assert 0.0 < certificate.certified_share_of_safe_set <= 1.0
    assert len(lines) == len(certificate.levels_tried)
    # the certificate is what it says: no state of {V >= level} drawn anew fails either (same N, new seed)
    from svmpc.safety.superlevel_sampling import sample_superlevel_set

    lower, upper = scenario.sampling_box()
    states = sample_superlevel_set(coarse_dubins_value, 20, certificate.level, np.random.default_rng(11), lower, upper)
    failed = safe_policy_failures(coarse_dubins_value, states, scenario.failure.margin_grid, 100, 0.01, 4)
    assert failed.sum() <= 2  # eps = 0.2: a bound on the rate, so a few are allowed, not most


def test_the_quick_check_certifies_the_same_level_from_the_same_states(coarse_dubins_scenario, coarse_dubins_value):
    """quick (the band first, a level ends at its first failure; what a study runs on an uncertified
    value): the same certified level as the full check, a failed level's count a lower bound of the full one."""
    scenario = coarse_dubins_scenario
    common = dict(horizon_s=1.0, time_step=0.01, eps=0.2, beta=0.1, seed=3, levels=(0.0, 0.1, 0.3, 0.6),
                  log=lambda line: None)
    full = certify_level(coarse_dubins_value, scenario.failure.margin_grid, scenario.sampling_box(), **common)
    quick = certify_level(coarse_dubins_value, scenario.failure.margin_grid, scenario.sampling_box(), quick=True,
                          **common)
    assert quick.level == full.level and quick.samples == full.samples
    assert len(quick.levels_tried) == len(full.levels_tried) >= 2
    for fast, slow in zip(quick.levels_tried[:-1], full.levels_tried[:-1]):
        assert fast["stopped"] and fast["level"] == slow["level"]
        if fast["band_failures"]:  # the band (drawn first) failed: the uniform draw was not run
            assert "failures" not in fast and 1 <= fast["band_failures"] <= slow["band_failures"]
        else:  # the band passed, whole, as in the full check; then the uniform draw failed
            assert slow["band_failures"] == 0 and 1 <= fast["failures"] <= slow["failures"]
    assert quick.levels_tried[-1] == full.levels_tried[-1]


def test_the_band_draw_lies_in_the_band(coarse_dubins_scenario, coarse_dubins_value):
    from svmpc.safety.superlevel_sampling import sample_superlevel_set

    lower, upper = coarse_dubins_scenario.sampling_box()
    states = sample_superlevel_set(coarse_dubins_value, 200, 0.1, np.random.default_rng(5), lower, upper, below=0.2)
    values = coarse_dubins_value.values_at(states)
    assert states.shape == (200, 4) and np.all((values >= 0.1) & (values < 0.2))


@pytest.mark.parametrize("band", [-0.1, float("nan")])
def test_a_band_that_is_not_positive_is_refused(coarse_dubins_scenario, coarse_dubins_value, band):
    from svmpc.errors import ConfigError

    with pytest.raises(ConfigError, match="--band"):
        certify_level(coarse_dubins_value, coarse_dubins_scenario.failure.margin_grid,
                      coarse_dubins_scenario.sampling_box(), 0.1, 0.01, eps=0.5, beta=0.5, levels=(0.0,), band=band)


def test_no_level_certified_is_a_clear_error(coarse_dubins_scenario, coarse_dubins_value):
    scenario = coarse_dubins_scenario

    def everything_fails(states):
        return -np.ones(len(states))

    with pytest.raises(ConvergenceError, match="no level certified"):
        certify_level(coarse_dubins_value, everything_fails, scenario.sampling_box(), 0.1, 0.01, eps=0.5,
                      beta=0.4, levels=(0.0, 0.1))


@pytest.mark.parametrize("eps, beta, message", [
    (1e-300, 1e-6, "need N = 2.96e+301 states a draw, more than 100,000"),  # was numpy's dimension error
    (1e-8, 1e-6, "need N = 2,963,102,112 states a draw"),  # was a 353 GiB allocation
    (0.01, 1e-320, "need N = 147,566 states a draw"),  # 1 / beta overflowed
    (0.5, 0.5, "confidence is 1 - 2 beta: need beta < 0.5"),
])
def test_a_draw_too_large_or_without_confidence_is_refused(eps, beta, message):
    from svmpc.errors import ConfigError
    from svmpc.safety.grid_certificate import certificate_samples

    with pytest.raises(ConfigError, match=re.escape(message)):
        certificate_samples(eps, beta)
    assert certificate_samples(0.01, 1e-6) == 2964 and certificate_samples(0.5, 0.5, band=None) == 7


def test_verify_writes_the_certificate_and_the_study_uses_it(tmp_path):
    example = REPO_ROOT / "examples" / "dubins4d.toml"
    text = example.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    text = text.replace("duration = 6.0", "duration = 0.3")
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(text)
    value = tmp_path / "v.npz"

    def svmpc(*args):
        return svmpc_in_process(*args, cwd=tmp_path)

    assert svmpc("value", "--scenario", str(scenario), "--out", str(value)).returncode == 0
    done = svmpc("verify", "--scenario", str(scenario), "--value", str(value), "--eps", "0.1", "--beta", "0.01",
                 "--levels", "0,0.1,0.2,0.4,0.8")
    assert done.returncode == 0, done.stderr
    assert "certified level" in done.stdout
    from svmpc.safety.scenario_value import load_value
    from svmpc.scenarios import load_scenario

    vf = load_value(value, load_scenario(scenario))  # still loads: checksums rewritten, hash unchanged
    certificate = certificate_of(vf)
    assert certificate is not None and certificate.eps == 0.1 and certificate.samples == required_samples(0.1, 0.01)
    done = svmpc("study", "--scenario", str(scenario), "--value", str(value), "--trials", "2", "--horizons", "10",
                 "--workers", "1", "--out", str(tmp_path / "study"))
    assert done.returncode == 0, done.stderr
    results = json.loads((tmp_path / "study" / "results.json").read_text())
    assert "certified set" in results["initial_states_from"]
    assert min(vf.values_at(np.array(results["initial_states"]))) >= certificate.level
    bad = svmpc("verify", "--scenario", str(scenario), "--value", str(value), "--eps", "2")
    assert bad.returncode == 2 and "eps" in bad.stderr


def test_an_unreadable_certificate_is_ignored_and_said_once(caplog):
    """A certificate stored by another version (an unknown field) or of the wrong type counts as none, with
    one warning each: the study then says the value carries no certificate, and the log says why."""
    import logging
    import types

    from svmpc.safety import grid_certificate

    grid_certificate._WARNED.clear()
    stale = types.SimpleNamespace(metadata={"certificate": {"level": 0.2, "retired_field": 1}})
    wrong = types.SimpleNamespace(metadata={"certificate": [0.2]})
    with caplog.at_level(logging.WARNING, logger="svmpc.safety.grid_certificate"):
        assert certificate_of(stale) is None and certificate_of(stale) is None
        assert certificate_of(wrong) is None
        assert certificate_of(types.SimpleNamespace(metadata={})) is None
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2 and all("svmpc verify" in m for m in messages)
    assert "retired_field" in messages[0] and "list" in messages[1]


def test_the_clis_default_levels_are_the_certificates():
    """svmpc verify's --levels default (a string, so that the CLI imports no solver) and the study's own check
    use the library's DEFAULT_LEVELS."""
    from svmpc.cli.verify_commands import DEFAULT_LEVELS as CLI_LEVELS
    from svmpc.safety.grid_certificate import DEFAULT_LEVELS

    assert tuple(float(v) for v in CLI_LEVELS.split(",")) == DEFAULT_LEVELS
