"""A verified extension of the arm's braking set: V_b with its cylinder clearance relaxed by c.

V_b certifies the states from which braking alone is safe.  Just outside that set,
a short optimised plan (:mod:`~svmpc.safety.learned.plan_policy`) still reaches it
safely from almost every state whose braking path misses the cylinder by a little,
and how little is measured by V_b's own cylinder term (of 800 states of the
learned value's extension, none with V_b >= -1 cm fails under the plan, and the
plan's margin correlates 0.73 with V_b against 0.22 with the learned value:
``benchmarks/kuka_extension_probe.py --plan-policy``).  So the extension relaxes that one term,

    V_c(x) = min( cylinder term of V_b + c,  d(FK(q)) now,  V_b's range and speed terms ),

whose safe set is the braking set plus E_c = {V_b < 0 <= V_c}: states outside the
cylinder, every joint able to stop in range, the braking path short of clearing
the cylinder by at most c.  c is found by the scenario approach of the learned
value's delta: a calibration set uniform over E_cmax picks c, and fresh test sets
uniform over E_c (the extension alone) give the guarantee: with confidence
1 - r beta, a state drawn from E_c reaches the braking set without failing on the
true arm (plan-then-brake, zero-order-hold torques, task horizon) with probability
>= 1 - eps; braking keeps it safe from there.

The constant c is the zero case of a *relaxation field*: with a learned field c_theta
(:mod:`~svmpc.safety.learned.relaxation_field`) the extension is
E_level = {0 < r(x) <= min(c_theta(x) + level, c_max)}, and the same calibration and tests
verify the offset ``level`` (:class:`ExtensionFamily`; ``--mode learned-extension``).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.config.input_files import read_json_record
from svmpc.config.kuka_scenario import KukaScenario
from svmpc.config.limits import MAX_RECORD_FILE_BYTES
from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, cylinder_relaxation_needed
from svmpc.safety.learned.checkpoint import atomic_write_json
from svmpc.safety.learned.lookahead_policy import padded_map, step_model
from svmpc.safety.learned.plan_policy import PlanConfig, PlanThenBrakePolicy, PlanValues
from svmpc.safety.learned.relaxation_field import FieldEvaluator, RelaxationField, load_field
from svmpc.safety.learned.verification import (
    calibrate_level,
    describe_extension_record,
    required_samples,
    rollout_policy,
    run_test_rounds,
    verification_rng,
)
from svmpc.safety.superlevel_sampling import sample_box_where
from svmpc.systems.kuka_iiwa import NQ, NX, KukaIiwa

EXTENSION_MODE = "braking-extension"
LEARNED_MODE = "learned-extension"
RECORD_PATH = Path(__file__).parent / "checkpoints" / "kuka_braking_extension.json"
LEARNED_RECORD_PATH = Path(__file__).parent / "checkpoints" / "kuka_learned_extension.json"
MAX_LEVEL = 0.03  # m: the calibration's widest candidate relaxation (E_0.03)
LEARNED_CALIBRATION_LEVEL = 0.01  # m: a learned field's widest candidate offset (r <= c_theta + 1 cm)
Progress = Callable[[str, int, int], None]


class BatchBrakingValue:
    """V_b and the cylinder relaxation each state needs, for many states (float32 JAX ports)."""

    def __init__(self, spec: ArmSafetySpec) -> None:
        self._value = jax.jit(jax.vmap(lambda x: braking_value(spec, x)))
        self._needed = jax.jit(jax.vmap(lambda x: cylinder_relaxation_needed(spec, x)))

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """V_b (n,)."""
        return padded_map(self._value, np.asarray(states, np.float32).reshape(-1, NX))

    def relaxation_needed(self, states: np.ndarray) -> np.ndarray:
        """The smallest c putting each state in {V_c >= 0} (0 in the braking set, inf where none does)."""
        return padded_map(self._needed, np.asarray(states, np.float32).reshape(-1, NX))


class ExtensionFamily:
    """The nested extensions E_level = {0 < r(x) <= min(c(x) + level, c_max)} of a relaxation field c.

    r(x) is the relaxation a state needs (:meth:`BatchBrakingValue.relaxation_needed`).  With
    the zero field, E_level is the constant relaxation's E_c (level = c); with a learned
    field, ``level`` is the verified offset of c_theta (usually negative).  A state's
    *margin* m(x) = r(x) - c(x) is the smallest level whose extension holds it.
    """

    def __init__(self, braking: BatchBrakingValue, c_max: float, field: FieldEvaluator | None = None) -> None:
        self.braking, self.c_max, self.field = braking, float(c_max), field

    def needed_and_margin(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r(x) and m(x) = r(x) - c(x) for many states."""
        needed = self.braking.relaxation_needed(states)
        return needed, needed if self.field is None else needed - self.field(states)

    def member(self, needed: np.ndarray, margin: np.ndarray, level: float) -> np.ndarray:
        """In E_level."""
        return (needed > 0.0) & (needed <= self.c_max) & (margin <= level)


def sample_family(family: ExtensionFamily, spec: ArmSafetySpec, level: float, count: int, rng: np.random.Generator,
                  max_draws: int = 5_000_000) -> tuple[np.ndarray, np.ndarray]:
    """``count`` states uniform over E_level in the state box, and each one's margin m(x)."""

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        needed, margin = family.needed_and_margin(x)
        return margin, family.member(needed, margin, level)

    lo, hi = spec.state_box()
    states, margin, _ = sample_box_where(score, lo, hi, count, rng, 16_384, max_draws,
                                         f"the extension E_{level:.4g} of the braking set")
    return states, margin


def sample_extension(braking: BatchBrakingValue, spec: ArmSafetySpec, level: float, count: int,
                     rng: np.random.Generator, max_draws: int = 5_000_000) -> tuple[np.ndarray, np.ndarray]:
    """``count`` states uniform over E_level = {V_b < 0 <= V_level} in the state box, and the relaxation each needs."""
    return sample_family(ExtensionFamily(braking, level), spec, level, count, rng, max_draws)


def rollout_plan_then_brake(robot: KukaIiwa, spec: ArmSafetySpec, states: np.ndarray, scenario: KukaScenario,
                            plans: PlanValues, braking: BatchBrakingValue,
                            progress: Progress | None = None) -> np.ndarray:
    """Per state: failed on the plant, or never reached the braking set within the task horizon."""
    policy = PlanThenBrakePolicy(plans, braking)
    outcome = rollout_policy(robot, spec, policy, states, scenario, certified=lambda x: braking(x) >= 0.0,
                             progress=progress, alive_only=False)
    return outcome.failed | (outcome.certified_step < 0)


@dataclass(frozen=True)
class ExtensionVerification:
    """The verified relaxation c of V_b's cylinder term and the counts behind it."""

    mode: str
    level: float | None
    eps: float
    beta: float
    samples: int
    violations: int
    eps_achieved: float
    passed: bool
    rounds: int
    confidence: float
    calibration_level: float
    calibration_samples: int
    calibration_violations: int
    horizon_steps: int
    plan: dict[str, Any]
    volume: dict[str, Any]
    seed: int
    seconds: float
    round_log: tuple[dict[str, float], ...] = ()
    note: str = ""


def verify_braking_extension(scenario: KukaScenario, robot: KukaIiwa | None = None, eps: float = 0.01,
                             beta: float = 1e-6, seed: int = 0, max_rounds: int = 3,
                             plan: PlanConfig = PlanConfig(), volume_samples: int = 50_000,
                             progress: Progress | None = None,
                             field: RelaxationField | None = None) -> ExtensionVerification:
    """Calibrate the level on the widest extension, then test fresh samples of E_level (module docstring).

    Without ``field``: the constant relaxation c (calibrated on E_MAX_LEVEL).  With a learned
    field: its offset, calibrated on {0 < r <= min(c_theta + LEARNED_CALIBRATION_LEVEL, c_max)}.
    """
    start = time.perf_counter()
    robot = robot or KukaIiwa(scenario.arm.tool_offset)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    braking = BatchBrakingValue(spec)
    if field is None:
        family, widest, mode = ExtensionFamily(braking, MAX_LEVEL), MAX_LEVEL, EXTENSION_MODE
    else:
        family = ExtensionFamily(braking, field.c_max, FieldEvaluator(field, spec))
        widest, mode = LEARNED_CALIBRATION_LEVEL, LEARNED_MODE
    plans = PlanValues(spec, scenario.task.time_step, plan)
    rng = verification_rng(seed)
    n = required_samples(eps, beta)
    cal_x, cal_margin = sample_family(family, spec, widest, n, rng)
    cal_failed = rollout_plan_then_brake(robot, spec, cal_x, scenario, plans, braking, progress)
    level = widest - calibrate_level(widest - cal_margin, cal_failed, eps)
    calibration_level = level
    rounds, k, eps_hat, note, log = 0, 0, 1.0, "", ()
    if level > (0.0 if field is None else -family.c_max):
        tests = run_test_rounds(level, lambda c: sample_family(family, spec, c, n, rng),
                                lambda x: rollout_plan_then_brake(robot, spec, x, scenario, plans, braking, progress),
                                lambda margin, failed: float(margin[failed].min() - 1e-6), n, eps, beta, max_rounds,
                                key="level")
        level, rounds, k, eps_hat, log, note = (tests.level, tests.rounds, tests.violations, tests.eps_achieved,
                                                tests.log, tests.note)
    passed = eps_hat <= eps
    x = verification_rng(seed, 0xB0C5).uniform(*spec.state_box(), size=(volume_samples, NX))
    needed, margin = family.needed_and_margin(x)
    p_b = float((needed <= 0.0).mean())
    p_e = float(family.member(needed, margin, level).mean()) if passed else 0.0
    volume = {"samples": volume_samples, "braking_fraction": p_b, "extension_fraction": p_e,
              "union_fraction": p_b + p_e, "ratio_union_to_braking": (p_b + p_e) / p_b if p_b > 0 else math.inf,
              "extension_fraction_stderr": math.sqrt(p_e * (1 - p_e) / volume_samples)}
    if field is not None and passed:
        p_c = float(((needed > 0.0) & (needed <= constant_level_of_record())).mean())
        volume["constant_extension_fraction"] = p_c
    return ExtensionVerification(
        mode=mode, level=level if passed else None, eps=eps, beta=beta, samples=n, violations=k,
        eps_achieved=eps_hat, passed=passed, rounds=rounds, confidence=1.0 - rounds * beta,
        calibration_level=calibration_level, calibration_samples=n,
        calibration_violations=int(cal_failed.sum()), horizon_steps=scenario.task.steps, plan=asdict(plan),
        volume=volume, seed=seed, seconds=round(time.perf_counter() - start, 1), round_log=tuple(log), note=note,
    )


def constant_level_of_record(path: Path = RECORD_PATH) -> float:
    """The shipped constant relaxation c (0 if none is recorded): the learned extension's comparison."""
    import json

    try:
        level = json.loads(path.read_text()).get("level")
    except (OSError, ValueError):
        return 0.0
    return 0.0 if level is None else float(level)


def save_extension_verification(result: ExtensionVerification, scenario: KukaScenario, command: str,
                                path: Path | None = None, field: RelaxationField | None = None) -> Path:
    """Write the record (atomic), tied to the scenario's safety hash (and the learned field's weights)."""
    path = path or (RECORD_PATH if field is None else LEARNED_RECORD_PATH)
    record = asdict(result)
    record.update(safety_hash=scenario.safety_hash(), scenario_name=scenario.name, command=command)
    if field is not None:
        record["field"] = {"params_sha256": field.params_sha256(), "c_max": field.c_max}
    atomic_write_json(path, record)
    return path


def load_extension_record(scenario: KukaScenario, path: Path | None = None,
                          field: RelaxationField | None = None) -> dict[str, Any]:
    """The verification record for this scenario (and field), or ArtifactError with what to run."""

    mode = EXTENSION_MODE if field is None else LEARNED_MODE
    path = path or (RECORD_PATH if field is None else LEARNED_RECORD_PATH)
    run = f"run 'svmpc verify kuka --mode {mode}'"
    if not path.is_file():
        raise ArtifactError(f"{path}: no {mode} verification; {run}")
    record = read_json_record(path, "verification record", MAX_RECORD_FILE_BYTES, ArtifactError)
    if record.get("mode") != mode:
        raise ArtifactError(f"{path}: not a {mode} record")
    if record.get("safety_hash") != scenario.safety_hash():
        raise ArtifactError(f"{path}: made for another scenario (safety hash differs); {run} for this one")
    recorded_field = record.get("field", {})
    if field is not None and (not isinstance(recorded_field, dict)
                              or recorded_field.get("params_sha256") != field.params_sha256()):
        raise ArtifactError(f"{path}: made for another relaxation field (weights differ); {run} for this one")
    return record


@dataclass
class PlanTiming:
    """How the fallback's plans were obtained: prepared during the MPC plan's tail, or solved on the spot.

    A *prepared* plan is solved in a background thread from the last feasible MPC plan's
    predicted terminal state while that plan's tail is being applied (h - 1 control
    steps), and used when the tail runs out if, replayed from the actual state on the
    model, it still keeps every margin nonnegative; otherwise the plan is solved on the
    spot, which a real controller could not afford within one control step.
    """

    prepared: int = 0  # plans started during a tail
    used_prepared: int = 0  # ... and followed when the tail ran out
    on_the_spot: int = 0  # plans solved when needed (no prepared plan, or it failed its replay)
    solve_seconds: list[float] = field(default_factory=list)  # every plan's solve time
    waits: list[float] = field(default_factory=list)  # time blocked on a prepared plan when it was needed


class PlanFollower:
    """Single-state plan-then-brake for ``safe_control``: follows a plan while the state tracks its prediction."""

    def __init__(self, plans: PlanValues, tolerance: float = 0.05) -> None:
        self.plans, self.tolerance = plans, float(tolerance)
        self.timing = PlanTiming()
        self._plan: np.ndarray | None = None
        self._step = 0
        self._expected: np.ndarray | None = None
        self._prepared: Future | None = None
        self._executor: ThreadPoolExecutor | None = None

    def reset(self) -> None:
        self._plan, self._expected, self._prepared = None, None, None

    def prepare(self, state: np.ndarray) -> None:
        """Start solving the plan from ``state`` (a predicted future state) in the background."""
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="svmpc-plan")
        self._prepared = self._executor.submit(self._solve, np.array(state, float))
        self.timing.prepared += 1

    def drain(self) -> None:
        """Wait until every background plan has finished (before reading :attr:`timing`)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def _solve(self, x: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        _, plans = self.plans(x[None])
        self.timing.solve_seconds.append(time.perf_counter() - start)
        return plans[0]

    def _take_prepared(self, x: np.ndarray) -> np.ndarray | None:
        """The prepared plan if one exists and is still good from x (its replayed y_h >= 0), else None."""
        future, self._prepared = self._prepared, None
        if future is None:
            return None
        start = time.perf_counter()
        plan = future.result()
        self.timing.waits.append(time.perf_counter() - start)
        if self.plans.replay(x, plan) < 0.0:
            return None
        self.timing.used_prepared += 1
        return plan

    def acceleration(self, x: np.ndarray) -> np.ndarray:
        h = self.plans.config.horizon
        tracking = (self._plan is not None and self._step < h and self._expected is not None
                    and float(np.max(np.abs(x - self._expected))) <= self.tolerance)
        if not tracking:
            plan = self._take_prepared(x)
            if plan is None:
                plan = self._solve(np.asarray(x, float))
                self.timing.on_the_spot += 1
            self._plan, self._step = plan, 0
        a = self._plan[self._step]
        self._step += 1
        self._expected = np.asarray(step_model(jnp.asarray(x), jnp.asarray(a), self.plans.control_dt), float)
        return a


class FieldRelaxation:
    """x -> (clip(c_theta(x) + level, 0, c_max), its gradient): a learned field at its verified offset."""

    def __init__(self, evaluator: FieldEvaluator, level: float) -> None:
        self.evaluator, self.level = evaluator, float(level)
        self._zero = np.zeros(NX)

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        c, grad = self.evaluator.value_and_gradient(x)
        value = c + self.level
        c_max = self.evaluator.field.c_max
        if value <= 0.0:
            return 0.0, self._zero
        if value >= c_max:
            return c_max, self._zero
        return value, grad


class BrakingExtensionValueFunction:
    """V_b with its cylinder term relaxed (by a verified constant c, or a learned field at a verified offset),
    with the plan-then-brake safe policy; a SafetyValueFunction."""

    state_dim = NX

    def __init__(self, braking: BrakingValueFunction, level: float, plan: PlanConfig = PlanConfig(),
                 record: dict[str, Any] | None = None, field: FieldEvaluator | None = None) -> None:
        self.braking = braking
        self.level = float(level)
        self.field = field
        self.relaxed = braking.relaxed(self.level if field is None else FieldRelaxation(field, self.level))
        self.record = record or {}
        self.plan_config = plan
        self.follower: PlanFollower | None = None

    @classmethod
    def load(cls, scenario: KukaScenario, robot: KukaIiwa | None = None, path: Path | None = None,
             learned: bool = False) -> "BrakingExtensionValueFunction":
        """From the verification record (refused for another scenario or field; no extension when none was verified).

        ``learned``: the learned relaxation field and its record, else the constant relaxation's.
        """
        braking = BrakingValueFunction.from_scenario(scenario, robot)
        spec = ArmSafetySpec.from_scenario(scenario, braking.robot)
        field = load_field(scenario)[0] if learned else None
        record = load_extension_record(scenario, path, field)
        evaluator = None if field is None else FieldEvaluator(field, spec)
        if record.get("level") is None:
            level = 0.0 if field is None else -field.c_max  # nothing verified: the braking set alone
        else:
            level = float(record["level"])
        vf = cls(braking, level, PlanConfig(**record.get("plan", {})), record, evaluator)
        vf.attach_plans(PlanValues(spec, scenario.task.time_step, vf.plan_config))
        return vf

    def attach_plans(self, plans: PlanValues) -> None:
        """The planner the safe policy uses outside the braking set."""
        self.follower = PlanFollower(plans)

    def describe(self) -> str:
        """One line: what is verified."""
        r = self.record
        if not r:
            return f"braking set with its cylinder clearance relaxed by {self.level:.4g} m (not from a verification record)"
        if r.get("level") is None:
            return describe_extension_record(r, "level", "")
        what = (f"extension E_c, c = {r['level']:.4f} m" if self.field is None else
                f"learned extension (relaxation field c_theta {r['level']:+.4f} m)")
        return describe_extension_record(r, "level", what + " (plan-then-brake)")

    def value(self, state: np.ndarray) -> float:
        """V_c(x)."""
        return self.relaxed.value(state)

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """V_c(x) and the gradient of its active term."""
        return self.relaxed.value_and_gradient(state)

    def prepare_safe_control(self, state: np.ndarray) -> None:
        """The fallback's hint: ``safe_control`` will soon be needed near ``state`` (the MPC plan's end).

        Outside the braking set, the plan from there is solved in the background while
        the MPC plan's tail is applied (:class:`PlanTiming`).
        """
        x = np.asarray(state, float).reshape(-1)
        if self.follower is None or x.shape != (NX,) or not np.all(np.isfinite(x)):
            return
        if self.braking.value(x) < 0.0:
            self.follower.prepare(x)

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Braking inside {V_b >= 0}; outside, the next action of a plan into it (zero-order-hold torque, clipped)."""
        b = self.braking
        x = b.robot.check_state(state)
        if b.value(x) >= 0.0 or self.follower is None:
            if self.follower is not None:
                self.follower.reset()
            return b.safe_control(x)
        a = self.follower.acceleration(x)
        tau = b.robot.zoh_torque(x[:NQ], x[NQ:], a, b.control_dt, b.plant_substeps)
        return np.clip(tau, -b.tau_max, b.tau_max)


def braking_extension_factory(scenario: KukaScenario, robot: KukaIiwa) -> BrakingExtensionValueFunction:
    """The study's factory for ``--value braking-extended``: the verified record of this scenario."""
    return BrakingExtensionValueFunction.load(scenario, robot)


def learned_extension_factory(scenario: KukaScenario, robot: KukaIiwa) -> BrakingExtensionValueFunction:
    """The study's factory for ``--value learned``: the learned relaxation field and its verified offset."""
    return BrakingExtensionValueFunction.load(scenario, robot, learned=True)

