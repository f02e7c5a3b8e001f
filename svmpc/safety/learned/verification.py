"""Scenario-based verification of a candidate safe set (Lin & Bansal style): the level search and its record.

With N i.i.d. states drawn uniformly from a candidate set and k of them failing (the
set's safe policy, run on the plant for the task horizon, fails), with confidence
1 - beta the probability that a state of the set fails is at most
eps = 1 - BetaInv(beta; N - k, k + 1); k = 0 needs N >= (2/eps)(ln(1/beta) + 1).

The candidate sets are nested, {score >= level}: the learned value V alone, the
learned extension of the braking set {V >= delta, V_b < 0}, or the braking set's
relaxed extension (score = minus the relaxation a state needs).  A *calibration*
set at the widest level picks the smallest level whose calibration failure rate is
at most eps / 10, then *fresh* test sets give the guarantee (the test never
influences the level it tests); if a test misses eps, the level is raised past the
failing scores and tested again, and with r rounds the union bound gives confidence
1 - r beta.  Every mode writes one :class:`VerificationRecord`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.atomic_files import write_json_atomic
from svmpc.config.input_files import read_json_record
from svmpc.config.limits import MAX_RECORD_FILE_BYTES
from svmpc.errors import ArtifactError, ConfigError
from svmpc.safety.scenario_approach import check_eps_beta, epsilon_bound, required_samples  # noqa: F401

RECORD_FORMAT = "svmpc-verification-record"
VERIFICATION_STREAM = 0x5AFE  # verification draws: never the streams training data came from
VOLUME_STREAM = 0xB0C5
Sampler = Callable[[float], tuple[np.ndarray, np.ndarray]]  # level -> (states of {score >= level}, scores)
Failures = Callable[[np.ndarray], np.ndarray]  # states -> failed (bool)


@dataclass(frozen=True)
class VerificationRecord:
    """What was verified, how, and for what: one record type for every mode.

    ``level`` is the verified level in the mode's own units (delta of V, or the
    relaxation c), None when nothing was verified.  ``params_sha256`` ties the record
    to learned weights (None: no weights), ``safety_hash`` to the scenario.
    """

    mode: str
    policy: str
    level: float | None
    eps: float
    beta: float
    samples: int
    violations: int
    eps_achieved: float
    passed: bool
    rounds: int
    confidence: float
    calibration_level: float | None
    calibration_samples: int
    calibration_violations: int
    horizon_steps: int
    volume: dict[str, Any]
    seed: int
    seconds: float
    safety_hash: str
    scenario_name: str
    command: str
    params_sha256: str | None = None
    round_log: tuple[dict[str, float], ...] = ()
    settings: dict[str, Any] = field(default_factory=dict)  # the policy's settings, extra checks
    note: str = ""
    format: str = RECORD_FORMAT

    def describe(self, what: str = "") -> str:
        """One line: what is verified (``what`` names the verified set)."""
        if self.level is None:
            return f"nothing verified (eps {self.eps:g}, beta {self.beta:g}); {self.note}"
        vol = self.volume
        share = vol.get("extension_fraction", vol.get("verified_fraction", math.nan))
        return (f"verified {what or self.mode}: {self.violations} failures in N = {self.samples}, "
                f"eps = {self.eps_achieved:.4f} at confidence {self.confidence:.6f}; "
                f"{100 * share:.2f}% of the state box")


def save_record(record: VerificationRecord, path: Path) -> Path:
    """Write the record as JSON (temporary file + rename)."""
    write_json_atomic(Path(path), dataclasses.asdict(record))
    return Path(path)


def load_record(path: Path, scenario: Any, mode: str, params_sha256: str | None = None,
                rerun: str = "") -> VerificationRecord:
    """The record at ``path`` for this scenario, mode (and weights); ArtifactError saying what to run otherwise."""
    path = Path(path)
    hint = f"; run '{rerun}'" if rerun else ""
    if not path.is_file():
        raise ArtifactError(f"{path}: no {mode} verification{hint}")
    data = read_json_record(path, "verification record", MAX_RECORD_FILE_BYTES, ArtifactError)
    names = {f.name for f in dataclasses.fields(VerificationRecord)}
    if data.get("format") != RECORD_FORMAT or not names >= set(data):
        raise ArtifactError(f"{path}: not a {RECORD_FORMAT}")
    try:
        record = VerificationRecord(**{**data, "round_log": tuple(data.get("round_log", ()))})
    except TypeError as exc:
        raise ArtifactError(f"{path}: malformed verification record ({exc})") from None
    if record.mode != mode:
        raise ArtifactError(f"{path}: a '{record.mode}' record, not '{mode}'")
    if record.safety_hash != scenario.safety_hash():
        raise ArtifactError(f"{path}: made for another scenario (safety hash differs){hint}")
    if record.params_sha256 != params_sha256:
        raise ArtifactError(f"{path}: made for other weights (their SHA-256 differs){hint}")
    return record


def verification_rng(seed: int, stream: int = VERIFICATION_STREAM) -> np.random.Generator:
    """A generator independent of ``np.random.default_rng(seed)``, which training data may come from.

    Verification samples must be independent of the training data: with the same
    stream the test states *are* training states (measured on a label-fitted value:
    its extension was 0.56% of the box on the pool's states against 0.89% on fresh ones).
    """
    return np.random.default_rng([int(seed), int(stream)])


def calibrate_level(values: np.ndarray, failed: np.ndarray, eps: float, rate_fraction: float = 0.1) -> float:
    """Smallest level >= 0 whose calibration failure rate above it is <= rate_fraction * eps.

    The fresh test then sees about rate_fraction * eps * N failures, well below what
    its bound allows (e.g. ~3 of 2,964 against ~8 allowed for eps = 0.01).
    """
    order = np.argsort(-values)
    v_sorted, f_sorted = values[order], failed[order]
    rate = np.cumsum(f_sorted) / np.arange(1, v_sorted.size + 1)
    ok = np.flatnonzero(rate <= rate_fraction * eps)
    if ok.size == 0:
        return float(max(0.0, values[failed].max() + 1e-6))
    idx = int(ok[-1])  # the largest set (smallest level) meeting the rate
    if idx == v_sorted.size - 1:
        return 0.0
    return float(max(0.0, 0.5 * (v_sorted[idx] + v_sorted[idx + 1])))  # just above the first excluded state


@dataclass(frozen=True)
class TestRounds:
    """The outcome of the test rounds: the last level tested, the counts of its round, the log."""

    level: float
    rounds: int
    violations: int
    eps_achieved: float
    log: tuple[dict[str, float], ...]
    note: str = ""


def run_test_rounds(level: float, sample: Sampler, failures: Failures, samples: int, eps: float, beta: float,
                    max_rounds: int) -> TestRounds:
    """Test fresh samples of {score >= level}; while the bound misses eps, raise the level past the failures.

    A set too small to sample ends the rounds with a note.
    """
    rounds, k, eps_hat, note = 0, 0, 1.0, ""
    log: list[dict[str, float]] = []
    while rounds < max_rounds:
        rounds += 1
        try:
            states, scores = sample(level)
        except ConfigError as err:
            note = f"round {rounds}: {err}"
            break
        failed = failures(states)
        k = int(failed.sum())
        eps_hat = float(epsilon_bound(samples, k, beta))
        log.append({"level": level, "violations": k, "eps": eps_hat})
        if eps_hat <= eps or rounds == max_rounds:
            break
        level = float(scores[failed].max() + 1e-6)
    return TestRounds(level, rounds, k, eps_hat, tuple(log), note)


@dataclass(frozen=True)
class LevelSearch:
    """Calibration and test rounds of one verification (levels in score units)."""

    eps: float
    calibration_level: float | None
    calibration_violations: int
    tests: TestRounds | None
    note: str
    seconds: float

    @property
    def passed(self) -> bool:
        return self.tests is not None and self.tests.eps_achieved <= self.eps


def search_level(sample: Sampler, failures: Failures, widest: float, eps: float, beta: float,
                 max_rounds: int = 3, highest: float = math.inf) -> LevelSearch:
    """Calibrate on {score >= widest}, then test fresh sets (the module docstring).

    A calibration set too small to sample, or a calibrated level at or above ``highest``
    (an empty candidate set), verifies nothing.
    """
    check_eps_beta(eps, beta)
    start = time.perf_counter()
    n = required_samples(eps, beta)
    try:
        states, scores = sample(widest)
    except ConfigError as err:
        return LevelSearch(eps, None, 0, None, f"calibration: {err}", time.perf_counter() - start)
    failed = failures(states)
    level = widest + calibrate_level(scores - widest, failed, eps)
    if level >= highest:
        return LevelSearch(eps, level, int(failed.sum()), None, "the calibrated set is empty",
                           time.perf_counter() - start)
    tests = run_test_rounds(level, sample, failures, n, eps, beta, max_rounds)
    note = f"{tests.note}; nothing verified" if tests.note else ""
    return LevelSearch(eps, level, int(failed.sum()), tests, note, time.perf_counter() - start)


def make_record(search: LevelSearch, mode: str, policy: str, scenario: Any, horizon_steps: int,
                volume: dict[str, Any], seed: int, command: str, beta: float, to_level: Callable[[float], float],
                params_sha256: str | None = None, settings: dict[str, Any] | None = None) -> VerificationRecord:
    """The record of a search; ``to_level`` maps a score level to the mode's level (identity, or minus)."""
    tests = search.tests
    passed = search.passed
    cal = search.calibration_level
    return VerificationRecord(
        mode=mode, policy=policy, level=to_level(tests.level) if passed else None, eps=search.eps, beta=beta,
        samples=required_samples(search.eps, beta), violations=tests.violations if tests else 0,
        eps_achieved=tests.eps_achieved if tests else 1.0, passed=passed, rounds=tests.rounds if tests else 0,
        confidence=1.0 - (tests.rounds if tests else 0) * beta,
        calibration_level=None if cal is None else to_level(cal), calibration_samples=required_samples(search.eps, beta),
        calibration_violations=search.calibration_violations, horizon_steps=horizon_steps, volume=volume, seed=seed,
        seconds=round(search.seconds, 1), safety_hash=scenario.safety_hash(), scenario_name=scenario.name,
        command=command, params_sha256=params_sha256,
        round_log=tuple({**r, "level": to_level(r["level"])} for r in (tests.log if tests else ())),
        settings=settings or {}, note=search.note,
    )


def volume_fractions(member: Callable[[np.ndarray], np.ndarray], box: tuple[np.ndarray, np.ndarray],
                     samples: int, seed: int, **extra: Callable[[np.ndarray], np.ndarray]) -> dict[str, Any]:
    """Monte Carlo share of the state box in the verified set (and in each ``extra`` set)."""
    lo, hi = box
    x = verification_rng(seed, VOLUME_STREAM).uniform(lo, hi, size=(samples, lo.size))
    inside = np.asarray(member(x), bool)
    p = float(inside.mean())
    out = {"samples": samples, "verified_fraction": p, "verified_fraction_stderr": math.sqrt(p * (1 - p) / samples)}
    out.update({f"{name}_fraction": float(np.asarray(fn(x), bool).mean()) for name, fn in extra.items()})
    return out


def rollout_failures(system: Any, policy: Callable[[np.ndarray], np.ndarray], margin: Callable[[np.ndarray], np.ndarray],
                     states: np.ndarray, steps: int, time_step: float, substeps: int = 4) -> np.ndarray:
    """Which states a batch policy lets fail on a control-affine plant (RK4, zero-order hold), checked every step."""
    x = np.array(states, dtype=float)
    failed = margin(x) < 0.0
    for _ in range(steps):
        x = system.rk4_step(x, policy(x), time_step, substeps)
        failed |= margin(x) < 0.0
    return failed


def verify_alone(vf: Any, system: Any, margin: Callable[[np.ndarray], np.ndarray], scenario: Any, steps: int,
                 time_step: float, command: str, eps: float = 0.01, beta: float = 1e-6, seed: int = 0,
                 volume_samples: int = 50_000, substeps: int = 4) -> VerificationRecord:
    """The level delta of a learned value alone on a control-affine plant: {V >= delta} under its own policy.

    ``vf``: a LearnedValueFunction with delta 0; ``margin``: l(x) for many states (numpy).
    """
    from svmpc.safety.superlevel_sampling import sample_box_where

    rng = verification_rng(seed)
    box = vf.problem.state_box()
    n = required_samples(eps, beta)

    def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
        def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            v = vf.batch_values(x)
            return v, v >= level

        states, values, _ = sample_box_where(score, *box, n, rng, 16_384, 5_000_000, f"{{V >= {level:.4g}}}")
        return states, values

    search = search_level(sample, lambda x: rollout_failures(system, vf.batch_policy, margin, x, steps, time_step,
                                                             substeps), 0.0, eps, beta)
    delta = search.tests.level if search.passed else math.inf
    volume = volume_fractions(lambda x: vf.batch_values(x) >= delta, box, volume_samples, seed,
                              unverified=lambda x: vf.batch_values(x) >= 0.0)
    params = vf.checkpoint.params_sha256 if vf.checkpoint is not None else None
    return make_record(search, "alone", "hamiltonian-maximiser", scenario, steps, volume, seed, command, beta,
                       float, params, {"substeps": substeps, "time_step": time_step})
