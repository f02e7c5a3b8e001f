"""Scenario-verification formulas and the level search."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom

from svmpc.errors import ConfigError
from svmpc.safety.learned.verification import calibrate_level, epsilon_bound, required_samples, run_test_rounds


def test_required_samples_default() -> None:
    # (2 / 0.01) (ln 1e6 + 1) = 200 * 14.8155 = 2963.1
    assert required_samples(0.01, 1e-6) == 2964
    assert required_samples(0.1, 1e-3) == math.ceil(20 * (math.log(1e3) + 1))


def test_epsilon_zero_violations_closed_form() -> None:
    # k = 0: BetaInv(beta; N, 1) = beta^(1/N)
    assert epsilon_bound(2964, 0, 1e-6) == pytest.approx(1 - 1e-6 ** (1 / 2964), rel=1e-9)
    assert epsilon_bound(2964, 0, 1e-6) == pytest.approx(0.0046503, abs=1e-6)
    assert epsilon_bound(2964, 0, 1e-6) <= 0.01


@pytest.mark.parametrize("n,k", [(2964, 1), (2964, 5), (5000, 20)])
def test_epsilon_with_violations_is_the_binomial_tail(n: int, k: int) -> None:
    eps = epsilon_bound(n, k, 1e-6)
    # eps solves P(Binomial(N, eps) <= k) = beta
    assert binom.cdf(k, n, eps) == pytest.approx(1e-6, rel=1e-4)
    assert eps > epsilon_bound(n, k - 1, 1e-6)


def test_epsilon_rejects_bad_counts() -> None:
    with pytest.raises(ConfigError):
        epsilon_bound(10, 11, 1e-6)
    with pytest.raises(ConfigError):
        required_samples(0.0, 1e-6)


def test_calibration_picks_level_above_low_value_failures() -> None:
    rng = np.random.default_rng(0)
    values = rng.uniform(0.0, 1.0, 3000)
    failed = values < 0.1  # every failure sits below 0.1
    level = calibrate_level(values, failed, 0.01)
    # at most 0.1% of the states above the level may fail: 3 of ~2700 lie just below 0.1
    assert 0.098 <= level <= 0.1 + 1e-6
    assert calibrate_level(values, np.zeros(3000, bool), 0.01) == 0.0
    assert calibrate_level(values, np.ones(3000, bool), 0.01) == pytest.approx(values.max() + 1e-6)


def _fake_set(threshold: float):
    """States are scores uniform on [level, 1]; a state fails when its score is below ``threshold``."""
    rng = np.random.default_rng(0)

    def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
        scores = rng.uniform(level, 1.0, 500)
        return scores, scores

    return sample, (lambda scores: scores < threshold)


def test_test_rounds_raise_the_level_past_the_failures() -> None:
    sample, failures = _fake_set(0.3)
    tests = run_test_rounds(0.1, sample, failures, 500, 0.05, 1e-3, 3)
    # round 1 at 0.1 fails ~22% of its states; round 2 starts just above round 1's largest failing score
    assert tests.rounds == 2 and tests.log[0]["level"] == 0.1 and tests.log[0]["violations"] > 50
    assert 0.28 < tests.level < 0.3 and tests.violations < 10
    assert tests.eps_achieved == pytest.approx(epsilon_bound(500, tests.violations, 1e-3)) and tests.eps_achieved <= 0.05


def test_test_rounds_stop_on_a_set_too_small_to_sample() -> None:
    def empty(level: float):
        raise ConfigError("too small")

    tests = run_test_rounds(0.5, empty, lambda s: s < 0, 10, 0.1, 1e-3, 3)
    assert tests.rounds == 1 and tests.note == "round 1: too small" and tests.eps_achieved == 1.0
