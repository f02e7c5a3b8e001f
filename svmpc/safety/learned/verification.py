"""Scenario-based verification of the learned value (Lin & Bansal style) and the level search.

With N i.i.d. states drawn uniformly from {V >= delta} and k of them failing
(the learned safe policy, run on the true arm dynamics for the task horizon,
enters the cylinder, leaves a joint range or exceeds a speed limit), then with
confidence 1 - beta the probability that a state of {V >= delta} fails is at
most eps = 1 - BetaInv(beta; N - k, k + 1).  With k = 0 this needs
N >= (2/eps)(ln(1/beta) + 1) samples.

The level is searched in two phases: a *calibration* set from {V >= 0} picks the
smallest delta whose calibration failure rate is at most eps / 10, then a *fresh*
test set from {V >= delta} gives the stated guarantee (the test samples never
influence the level they test).  If the test misses the target, delta is raised
to the largest failing value and tested again with fresh samples; with r test
rounds the union bound gives confidence 1 - r beta, which the record states.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.config.kuka_scenario import KukaScenario
from svmpc.errors import ConfigError
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, cylinder_distance
from svmpc.safety.learned.checkpoint import VERIFICATION_FILE, atomic_write_json
from svmpc.safety.learned.kinematics import ee_position
from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.scenario_approach import check_eps_beta, epsilon_bound, required_samples  # noqa: F401
from svmpc.safety.superlevel_sampling import sample_box_where
from svmpc.systems.kuka_iiwa import NQ, ZOH_CORRECTIONS, KukaIiwa

if TYPE_CHECKING:
    from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class RolloutOutcome:
    """Per state: failed?, the step of the first failure (-1 if none), the minimum cylinder distance
    and (when asked) the first step in a certified set (-1 if never)."""

    failed: np.ndarray
    failure_step: np.ndarray
    min_distance: np.ndarray
    certified_step: np.ndarray | None = None


BatchPolicy = Callable[[np.ndarray], np.ndarray]
CertifiedTest = Callable[[np.ndarray], np.ndarray]


def rollout_learned_policy(vf: LearnedValueFunction, states: np.ndarray, scenario: KukaScenario,
                           progress: Progress | None = None) -> RolloutOutcome:
    """Roll every state out with the learned safe policy (see :func:`rollout_policy`)."""
    return rollout_policy(vf.robot, vf.spec, vf.batch_policy_acceleration, states, scenario, progress=progress,
                          alive_only=False)


def rollout_policy(robot: KukaIiwa, spec: ArmSafetySpec, policy: BatchPolicy, states: np.ndarray,
                   scenario: KukaScenario, certified: CertifiedTest | None = None,
                   progress: Progress | None = None, alive_only: bool = True,
                   zoh_corrections: int = ZOH_CORRECTIONS) -> RolloutOutcome:
    """Roll every state out with a batch policy (states -> accelerations) on the true dynamics.

    Zero-order hold of the torque realising a_policy as the step's mean acceleration
    (:meth:`KukaIiwa.zoh_torque`, clipped) over each control
    step, integrated like the study's plant (``plant_substeps`` semi-implicit Euler
    ABA substeps, pinocchio, per state), for the task horizon.  The policy runs on
    all states at once, and every substep's configuration is checked (cylinder via
    the batched JAX FK, which matches pinocchio to ~1e-7 m; joint ranges; speeds).
    With ``certified`` (states -> bool), ``certified_step`` records the first
    control step at which a state was in that set (-1 if never).  The policy sees
    only the states still alive unless ``alive_only`` is False (then all rows, a
    fixed shape for policies that recompile per batch size).  ``zoh_corrections=0``
    holds plain RNEA torques instead (for comparison only).
    """
    task = scenario.task
    sub = task.plant_substeps
    distance = jax.jit(jax.vmap(lambda q: cylinder_distance(spec, ee_position(spec.chain, q))))
    x = np.array(states, dtype=float)
    n = x.shape[0]
    failed = np.zeros(n, bool)
    first = np.full(n, -1)
    reached = np.full(n, -1)
    min_d = np.full(n, np.inf)
    tau_max = robot.torque_limits
    v_limit = robot.v_max * (1.0 + 1e-3)
    for step in range(task.steps):
        alive = np.flatnonzero(~failed)
        if alive.size == 0:
            break
        if certified is not None:
            inside = np.asarray(certified(x), bool) & (reached < 0) & ~failed
            reached[inside] = step
        if alive_only:
            accels = np.zeros((n, NQ))
            accels[alive] = policy(x[alive])
        else:  # fixed shapes for jitted policies (no recompilation as states fail): all n rows
            accels = policy(x)
        qs = np.repeat(x[:, None, :NQ], sub, axis=1)
        vs = np.zeros((n, sub, NQ))
        for i in alive:
            q, v = x[i, :NQ], x[i, NQ:]
            tau = np.clip(robot.zoh_torque(q, v, accels[i], task.time_step, sub, zoh_corrections), -tau_max, tau_max)
            qs[i], vs[i] = robot.flow(q, v, tau, task.time_step, sub)
            x[i, :NQ], x[i, NQ:] = qs[i, -1], vs[i, -1]
        d = np.asarray(distance(jnp.asarray(qs.reshape(-1, NQ), jnp.float32)), float).reshape(n, sub)[alive]
        qa, va = qs[alive], vs[alive]
        min_d[alive] = np.minimum(min_d[alive], d.min(axis=1))
        bad = (d < 0.0).any(axis=1)
        bad |= ((qa < robot.q_lower) | (qa > robot.q_upper)).any(axis=(1, 2))
        bad |= (np.abs(va) > v_limit).any(axis=(1, 2))
        failed[alive[bad]] = True
        first[alive[bad]] = step
        if progress is not None:
            progress("rollouts", step + 1, task.steps)
    if certified is not None:
        inside = np.asarray(certified(x), bool) & (reached < 0) & ~failed
        reached[inside] = task.steps
    return RolloutOutcome(failed, first, min_d, reached)


def sample_superlevel(vf: LearnedValueFunction, level: float, count: int, rng: np.random.Generator,
                      chunk: int = 8192, max_draws: int = 5_000_000) -> tuple[np.ndarray, np.ndarray, int]:
    """``count`` states uniform over {V >= level} within the state box, their values, and the draws used."""

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v, _ = vf.batch_value_and_gradient(x)
        return v, v >= level

    lo, hi = vf.spec.state_box()
    return sample_box_where(score, lo, hi, count, rng, chunk, max_draws, f"{{V >= {level:.4g}}}")


def calibrate_level(values: np.ndarray, failed: np.ndarray, eps: float, rate_fraction: float = 0.1) -> float:
    """Smallest delta >= 0 whose calibration failure rate above it is <= rate_fraction * eps.

    The fresh test then sees about rate_fraction * eps * N failures, well below
    what its bound allows (e.g. ~3 of 2,964 against ~8 allowed for eps = 0.01).
    """
    order = np.argsort(-values)
    v_sorted, f_sorted = values[order], failed[order]
    n = np.arange(1, v_sorted.size + 1)
    rate = np.cumsum(f_sorted) / n
    ok = np.flatnonzero(rate <= rate_fraction * eps)
    if ok.size == 0:
        return float(max(0.0, values[failed].max() + 1e-6))
    idx = int(ok[-1])  # the largest set (smallest level) meeting the rate
    if idx == v_sorted.size - 1:
        return 0.0
    # the level sits just above the first excluded state
    return float(max(0.0, 0.5 * (v_sorted[idx] + v_sorted[idx + 1])))


@dataclass(frozen=True)
class TestRounds:
    """The outcome of the test rounds: the last level tested, the counts of its round, the log."""

    level: float
    rounds: int
    violations: int
    eps_achieved: float
    log: tuple[dict[str, float], ...]
    note: str = ""


def run_test_rounds(level: float, sample: Callable[[float], tuple[np.ndarray, np.ndarray]],
                    failures: Callable[[np.ndarray], np.ndarray],
                    next_level: Callable[[np.ndarray, np.ndarray], float], samples: int, eps: float, beta: float,
                    max_rounds: int, key: str = "delta", catch_sampling: bool = True) -> TestRounds:
    """Test fresh samples of the set at ``level``; while the bound misses eps, move the level and test again.

    ``sample(level)`` draws ``samples`` states of the set and a score per state,
    ``failures(states)`` rolls them out, and ``next_level(scores, failed)`` is the
    level that excludes the failing states.  A set too small to sample ends the
    rounds with a note (or raises, without ``catch_sampling``).
    """
    rounds, k, eps_hat, note = 0, 0, 1.0, ""
    log: list[dict[str, float]] = []
    while rounds < max_rounds:
        rounds += 1
        try:
            states, scores = sample(level)
        except ConfigError as err:
            if not catch_sampling:
                raise
            note = f"round {rounds}: {err}"
            break
        failed = failures(states)
        k = int(failed.sum())
        eps_hat = float(epsilon_bound(samples, k, beta))
        log.append({key: level, "violations": k, "eps": eps_hat})
        if eps_hat <= eps:
            break
        if rounds < max_rounds:
            level = next_level(scores, failed)
    return TestRounds(level, rounds, k, eps_hat, tuple(log), note)


@dataclass(frozen=True)
class VerificationResult:
    """The verified level and the counts behind it."""

    delta: float
    eps: float
    beta: float
    samples: int
    violations: int
    eps_achieved: float
    passed: bool
    rounds: int
    confidence: float
    calibration_samples: int
    calibration_violations_at_zero: int
    horizon_steps: int
    volume: dict[str, Any]
    seed: int
    seconds: float
    range_guard: float = 0.0
    round_log: tuple[dict[str, float], ...] = ()

    def to_record(self, vf: LearnedValueFunction, scenario: KukaScenario, command: str) -> dict[str, Any]:
        record = asdict(self)
        record.update(params_sha256=vf.checkpoint.params_sha256, safety_hash=scenario.safety_hash(), command=command)
        return record


def safe_set_volume(vf: LearnedValueFunction, delta: float, samples: int, seed: int) -> dict[str, Any]:
    """Monte Carlo fractions of the state box in {V >= delta} and in the braking set {V_b >= 0}."""
    rng = np.random.default_rng(seed + 1)
    lo, hi = vf.spec.state_box()
    x = rng.uniform(lo, hi, size=(samples, lo.size))
    v, _ = vf.batch_value_and_gradient(x)
    spec = vf.spec
    braking = jax.jit(jax.vmap(lambda s: braking_value(spec, s)))
    vb = np.concatenate([np.asarray(braking(jnp.asarray(x[i:i + 8192], jnp.float32))) for i in range(0, samples, 8192)])
    learned, brake = v >= delta, vb >= 0.0
    p_l, p_b = float(learned.mean()), float(brake.mean())
    return {
        "samples": samples,
        "learned_fraction": p_l,
        "braking_fraction": p_b,
        "ratio_learned_to_braking": p_l / p_b if p_b > 0 else math.inf,
        "braking_states_in_learned_set": float(learned[brake].mean()) if brake.any() else math.nan,
        "learned_fraction_stderr": math.sqrt(p_l * (1 - p_l) / samples),
        "braking_fraction_stderr": math.sqrt(p_b * (1 - p_b) / samples),
    }


def verify(vf: LearnedValueFunction, scenario: KukaScenario, eps: float = 0.01, beta: float = 1e-6,
           seed: int = 0, max_rounds: int = 3, volume_samples: int = 50_000,
           progress: Progress | None = None) -> VerificationResult:
    """Find and test the level delta (see the module docstring)."""
    _check(eps, beta)
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    n = required_samples(eps, beta)
    cal_x, cal_v, _ = sample_superlevel(vf, 0.0, n, rng)
    cal = rollout_learned_policy(vf, cal_x, scenario, progress)
    delta = calibrate_level(cal_v, cal.failed, eps)

    def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
        states, values, _ = sample_superlevel(vf, level, n, rng)
        return states, values

    tests = run_test_rounds(delta, sample, lambda x: rollout_learned_policy(vf, x, scenario, progress).failed,
                            lambda values, failed: float(values[failed].max() + 1e-6), n, eps, beta, max_rounds,
                            catch_sampling=False)
    delta, rounds, k, eps_hat, log = tests.level, tests.rounds, tests.violations, tests.eps_achieved, tests.log
    volume = safe_set_volume(vf, delta, volume_samples, seed)
    return VerificationResult(
        delta=delta, eps=eps, beta=beta, samples=n, violations=k, eps_achieved=eps_hat, passed=eps_hat <= eps,
        rounds=rounds, confidence=1.0 - rounds * beta, calibration_samples=n,
        calibration_violations_at_zero=int(cal.failed.sum()), horizon_steps=scenario.task.steps,
        volume=volume, seed=seed, seconds=round(time.perf_counter() - start, 1), range_guard=vf.range_guard,
        round_log=tuple(log),
    )


def save_verification(result: VerificationResult, vf: LearnedValueFunction, scenario: KukaScenario, command: str) -> Path:
    """Write ``verification.json`` beside the checkpoint's weights (atomic)."""
    path = vf.checkpoint.path / VERIFICATION_FILE
    atomic_write_json(path, result.to_record(vf, scenario, command))
    return path


def _check(eps: float, beta: float) -> None:
    check_eps_beta(eps, beta)


# -- the union of the braking set and the verified learned extension ------------------------------


def sample_extension(union: "BrakingUnionValueFunction", level: float, count: int, rng: np.random.Generator,
                     chunk: int = 16_384, max_draws: int = 2_000_000) -> tuple[np.ndarray, np.ndarray, int]:
    """``count`` states uniform over {V(., T) >= level, V_b < 0} (the extension beyond the braking set)."""

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vb, vl = union.batch_branches(x)
        return vl, (vl >= level) & (vb < 0.0)

    lo, hi = union.learned.spec.state_box()
    return sample_box_where(score, lo, hi, count, rng, chunk, max_draws,
                            f"the extension {{V >= {level:.4g}, V_b < 0}}")


def rollout_union_policy(union: "BrakingUnionValueFunction", states: np.ndarray, scenario: KukaScenario,
                         progress: Progress | None = None) -> tuple[RolloutOutcome, np.ndarray]:
    """Roll the lookahead policy out; a state *fails* if it fails or never reaches the braking set."""
    policy = union.policy
    outcome = rollout_policy(union.robot, union.learned.spec, policy, states, scenario,
                             certified=lambda x: policy.braking_values(x) >= 0.0, progress=progress)
    return outcome, outcome.failed | (outcome.certified_step < 0)


def union_volume(union: "BrakingUnionValueFunction", delta: float, samples: int, seed: int) -> dict[str, Any]:
    """Monte Carlo fractions of the state box: braking set, extension, union."""
    rng = verification_rng(seed, VOLUME_STREAM)
    lo, hi = union.learned.spec.state_box()
    x = rng.uniform(lo, hi, size=(samples, lo.size))
    vb, vl = union.batch_branches(x)
    brake = vb >= 0.0
    extension = (vl >= delta) & ~brake if math.isfinite(delta) else np.zeros(samples, bool)
    p_b, p_e = float(brake.mean()), float(extension.mean())
    return {
        "samples": samples,
        "braking_fraction": p_b,
        "extension_fraction": p_e,
        "union_fraction": p_b + p_e,
        "ratio_union_to_braking": (p_b + p_e) / p_b if p_b > 0 else math.inf,
        "extension_fraction_stderr": math.sqrt(p_e * (1 - p_e) / samples),
        "learned_alone_fraction": float((vl >= delta).mean()) if math.isfinite(delta) else 0.0,
    }


@dataclass(frozen=True)
class UnionVerificationResult:
    """The verified level of the extension, the counts behind it and the braking-set check."""

    mode: str
    policy: str
    delta: float | None
    eps: float
    beta: float
    samples: int
    violations: int
    eps_achieved: float
    passed: bool
    rounds: int
    confidence: float
    calibration_samples: int
    calibration_violations: int
    braking_check_samples: int
    braking_check_violations: int
    horizon_steps: int
    volume: dict[str, Any]
    seed: int
    seconds: float
    round_log: tuple[dict[str, float], ...] = ()
    note: str = ""

    def to_record(self, union: "BrakingUnionValueFunction", scenario: KukaScenario, command: str) -> dict[str, Any]:
        record = asdict(self)
        record.update(params_sha256=union.learned.checkpoint.params_sha256, safety_hash=scenario.safety_hash(),
                      command=command, range_guard=0.0)
        return record


VERIFICATION_STREAM = 0x5AFE  # verification draws: never the stream the fine-tuning's label pool drew from
VOLUME_STREAM = 0xB0C5


def describe_extension_record(record: dict[str, Any], level_key: str, what: str) -> str:
    """One line on a verification record of an extension of the braking set (``what``: the extension, named)."""
    if record.get(level_key) is None:
        return ("braking set only: no extension verified "
                f"(eps {record['eps']:g}, beta {record['beta']:g}); {record.get('note', '')}")
    vol = record.get("volume", {})
    return (f"braking set + verified {what}: {record['violations']} failures "
            f"in N = {record['samples']}, eps = {record['eps_achieved']:.4f} at confidence {record['confidence']:.6f}; "
            f"extension {100 * vol.get('extension_fraction', float('nan')):.2f}% of the state box, "
            f"union / braking volume {vol.get('ratio_union_to_braking', float('nan')):.4f}")


def verification_rng(seed: int, stream: int = VERIFICATION_STREAM) -> np.random.Generator:
    """A generator independent of ``np.random.default_rng(seed)`` (which the fine-tuning's label pool uses).

    Verification samples must be independent of the training data: with the same
    stream the test states *are* training states (the fine-tuned value fits them
    better than fresh ones -- measured: the extension is 0.56% of the box on the
    pool's states against 0.89% on fresh ones).
    """
    return np.random.default_rng([int(seed), int(stream)])


def verify_union(union: "BrakingUnionValueFunction", scenario: KukaScenario, eps: float = 0.01, beta: float = 1e-6,
                 seed: int = 0, max_rounds: int = 3, volume_samples: int = 50_000, braking_check_samples: int = 500,
                 progress: Progress | None = None) -> UnionVerificationResult:
    """Level search for the extension (calibrate on {V >= 0, V_b < 0}, test fresh samples of {V >= delta, V_b < 0}).

    The guarantee is stated for the extension alone (the braking set is certified
    analytically); a state counts as failing if it fails or does not reach the
    braking set within the task horizon.  ``braking_check_samples`` states of the
    braking set are rolled out too, as a simulation check of the certified part.
    """
    from svmpc.safety.learned.union_value_function import UNION_MODE

    _check(eps, beta)
    start = time.perf_counter()
    rng = verification_rng(seed)
    n = required_samples(eps, beta)
    rounds, k, eps_hat, note = 0, 0, 1.0, ""
    log: list[dict[str, float]] = []
    delta: float | None = None
    cal_failed = np.zeros(0, bool)
    try:
        cal_x, cal_v, _ = sample_extension(union, 0.0, n, rng)
    except ConfigError as err:  # the learned value adds nothing to the braking set: no round to run
        note = f"calibration: {err}"
    else:
        _, cal_failed = rollout_union_policy(union, cal_x, scenario, progress)
        delta = calibrate_level(cal_v, cal_failed, eps)
    if delta is not None:
        def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
            states, values, _ = sample_extension(union, level, n, rng)
            return states, values

        tests = run_test_rounds(delta, sample, lambda x: rollout_union_policy(union, x, scenario, progress)[1],
                                lambda values, failed: float(values[failed].max() + 1e-6), n, eps, beta, max_rounds)
        delta, rounds, k, eps_hat, log = tests.level, tests.rounds, tests.violations, tests.eps_achieved, list(tests.log)
        if tests.note:
            note = f"{tests.note}; no extension verified (the union is the braking set)"
    passed = eps_hat <= eps
    if not passed:
        delta = None
    inside = _sample_braking_set(union, braking_check_samples, rng)
    _, inside_failed = rollout_union_policy(union, inside, scenario, progress)
    volume = union_volume(union, delta if delta is not None else math.inf, volume_samples, seed)
    return UnionVerificationResult(
        mode=UNION_MODE, policy="braking-lookahead", delta=delta, eps=eps, beta=beta, samples=n, violations=k,
        eps_achieved=eps_hat, passed=passed, rounds=rounds, confidence=1.0 - rounds * beta,
        calibration_samples=n, calibration_violations=int(cal_failed.sum()),
        braking_check_samples=int(inside.shape[0]), braking_check_violations=int(inside_failed.sum()),
        horizon_steps=scenario.task.steps, volume=volume, seed=seed, seconds=round(time.perf_counter() - start, 1),
        round_log=tuple(log), note=note,
    )


def save_union_verification(result: UnionVerificationResult, union: "BrakingUnionValueFunction",
                            scenario: KukaScenario, command: str) -> Path:
    """Write ``verification.json`` beside the checkpoint's weights (atomic)."""
    path = union.learned.checkpoint.path / VERIFICATION_FILE
    atomic_write_json(path, result.to_record(union, scenario, command))
    return path


def _sample_braking_set(union: "BrakingUnionValueFunction", count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` states uniform over the braking set {V_b >= 0} (float32 JAX port, the policy's switch)."""

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vb = union.policy.braking_values(x)
        return vb, vb >= 0.0

    lo, hi = union.learned.spec.state_box()
    batch = 4 * count + 64
    states, _, _ = sample_box_where(score, lo, hi, count, rng, batch, 1000 * batch, "the braking set {V_b >= 0}")
    return states
