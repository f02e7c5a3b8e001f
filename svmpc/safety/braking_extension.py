"""A verified extension of the arm's braking set: V_b with its cylinder clearance relaxed by c.

V_b certifies the states from which braking alone is safe.  Just outside that set,
a short optimised plan (:mod:`~svmpc.safety.plan_policy`) still reaches it
safely from almost every state whose braking path misses the cylinder by a little,
and how little is measured by V_b's own cylinder term (of 800 states of the
learned value's extension, none with V_b >= -1 cm fails under the plan, and the
plan's margin correlates 0.73 with V_b against 0.22 with the learned value;
docs/learned_value.md).  So the extension relaxes that one term,

    V_c(x) = min( cylinder term of V_b + c,  d(FK(q)) now,  V_b's range and speed terms ),

whose safe set is the braking set plus E_c = {V_b < 0 <= V_c}: states outside the
cylinder, every joint able to stop in range, the braking path short of clearing
the cylinder by at most c.  c is found by the scenario approach of the learned
value's delta: a calibration set uniform over E_cmax picks c, and fresh test sets
uniform over E_c (the extension alone) give the guarantee: with confidence
1 - r beta, a state drawn from E_c reaches the braking set without failing on the
true arm (plan-then-brake, zero-order-hold torques, task horizon) with probability
>= 1 - eps; braking keeps it safe from there.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, clearance_relaxation_needed
from svmpc.safety.arm_rollouts import rollout_policy, sample_where
from svmpc.safety.learned.lookahead_policy import padded_map, step_model
from svmpc.safety.plan_policy import PlanConfig, PlanThenBrakePolicy, PlanValues
from svmpc.safety.learned.verification import (
    VerificationRecord, load_record, make_record, required_samples, save_record, search_level, verification_rng,
    volume_fractions,
)
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm

EXTENSION_MODE = "braking-extension"
RECORD_PATH = Path(__file__).parent / "learned" / "checkpoints" / "kuka_braking_extension.json"
RECORD_FILE = "extension.json"  # an arm's record in a value folder (svmpc verify --scenario F --mode extended)
MAX_LEVEL = 0.03  # m: the calibration's widest candidate relaxation (E_0.03)
RERUN = "svmpc verify --scenario F --mode extended --value DIR"
Progress = Callable[[str, int, int], None]


class BatchBrakingValue:
    """V_b and the cylinder relaxation each state needs, for many states (float32 JAX ports)."""

    def __init__(self, spec: ArmSafetySpec) -> None:
        self.state_dim = 2 * spec.nq
        self._value = jax.jit(jax.vmap(lambda x: braking_value(spec, x)))
        self._needed = jax.jit(jax.vmap(lambda x: clearance_relaxation_needed(spec, x)))

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """V_b (k,)."""
        return padded_map(self._value, np.asarray(states, np.float32).reshape(-1, self.state_dim))

    def relaxation_needed(self, states: np.ndarray) -> np.ndarray:
        """The smallest c putting each state in {V_c >= 0} (0 in the braking set, inf where none does)."""
        return padded_map(self._needed, np.asarray(states, np.float32).reshape(-1, self.state_dim))


def sample_extension(braking: BatchBrakingValue, spec: ArmSafetySpec, level: float, count: int,
                     rng: np.random.Generator, max_draws: int = 5_000_000) -> tuple[np.ndarray, np.ndarray]:
    """``count`` states uniform over E_level = {0 < r(x) <= level} in the state box, and r(x) of each."""

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        needed = braking.relaxation_needed(x)
        return needed, (needed > 0.0) & (needed <= level)

    return sample_where(spec, score, count, rng, f"the extension E_{level:.4g} of the braking set",
                        max_draws=max_draws)


def rollout_plan_then_brake(robot: FixedBaseArm, spec: ArmSafetySpec, states: np.ndarray, scenario: ArmScenario,
                            plans: PlanValues, braking: BatchBrakingValue,
                            progress: Progress | None = None) -> np.ndarray:
    """Per state: failed on the plant, or never reached the braking set within the task horizon."""
    outcome = rollout_policy(robot, spec, PlanThenBrakePolicy(plans, braking), states, scenario,
                             certified=lambda x: braking(x) >= 0.0, progress=progress, alive_only=False)
    return outcome.failed | (outcome.certified_step < 0)


def verify_braking_extension(scenario: ArmScenario, command: str, robot: FixedBaseArm | None = None,
                             eps: float = 0.01, beta: float = 1e-6, seed: int = 0, plan: PlanConfig = PlanConfig(),
                             volume_samples: int = 50_000, progress: Progress | None = None) -> VerificationRecord:
    """Calibrate c on E_MAX_LEVEL, then test fresh samples of E_c (module docstring); score = -r(x)."""
    from svmpc.scenarios.arm_setup import build_arm

    robot = robot or build_arm(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    braking = BatchBrakingValue(spec)
    plans = PlanValues(spec, scenario.task.time_step, plan)
    rng = verification_rng(seed)
    n = required_samples(eps, beta)

    def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
        states, needed = sample_extension(braking, spec, -level, n, rng)
        return states, -needed

    search = search_level(sample, lambda x: rollout_plan_then_brake(robot, spec, x, scenario, plans, braking,
                                                                    progress), -MAX_LEVEL, eps, beta, highest=0.0)
    c = -search.tests.level if search.passed else 0.0

    def extension(x: np.ndarray) -> np.ndarray:
        needed = braking.relaxation_needed(x)
        return (needed > 0.0) & (needed <= c)

    volume = volume_fractions(extension, spec.state_box(), volume_samples, seed,
                              braking=lambda x: braking.relaxation_needed(x) <= 0.0)
    volume["extension_fraction"] = volume["verified_fraction"]
    volume["ratio_union_to_braking"] = 1.0 + volume["extension_fraction"] / volume["braking_fraction"]
    return make_record(search, EXTENSION_MODE, "plan-then-brake", scenario, scenario.task.steps, volume, seed,
                       command, beta, lambda level: -level, settings={"plan": asdict(plan)})


def extension_record_path(folder: Path | None) -> Path:
    """Where an extension record lives: ``folder``/extension.json (a file path is taken as it is), or the
    shipped record (the paper's iiwa) when no folder is named."""
    if folder is None:
        return RECORD_PATH
    folder = Path(folder)
    return folder if folder.suffix == ".json" else folder / RECORD_FILE


def load_extension_record(scenario: ArmScenario, path: Path | None = None) -> VerificationRecord:
    """The shipped (or given) record for this scenario, or ArtifactError with what to run."""
    target = extension_record_path(path)
    if path is None and not _shipped_for(scenario):
        raise ArtifactError(f"no verified extension shipped for scenario '{scenario.name}' (the shipped one is "
                            f"kuka-paper's); run '{RERUN}' and use --value extended:DIR")
    return load_record(target, scenario, EXTENSION_MODE, rerun=RERUN)


def _shipped_for(scenario: ArmScenario) -> bool:
    """Whether the shipped record was made for this scenario's safety hash (read without validation)."""
    import json

    try:
        return json.loads(RECORD_PATH.read_text()).get("safety_hash") == scenario.safety_hash()
    except (OSError, ValueError):
        return False


def save_extension_record(record: VerificationRecord, path: Path | None = None) -> Path:
    """Write the record (default: the shipped one)."""
    target = extension_record_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    return save_record(record, target)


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


class BrakingExtensionValueFunction:
    """V_b with its cylinder term relaxed by a verified constant c, with the plan-then-brake safe policy;
    a SafetyValueFunction."""

    def __init__(self, braking: BrakingValueFunction, level: float, plan: PlanConfig = PlanConfig(),
                 record: VerificationRecord | None = None) -> None:
        self.braking = braking
        self.state_dim = braking.state_dim
        self.level = float(level)
        self.relaxed = braking.relaxed(self.level)
        self.record = record
        self.plan_config = plan
        self.follower: PlanFollower | None = None

    @classmethod
    def load(cls, scenario: ArmScenario, robot: FixedBaseArm | None = None,
             path: Path | None = None) -> "BrakingExtensionValueFunction":
        """From the verification record (refused for another scenario; c = 0 when nothing was verified)."""
        braking = BrakingValueFunction.from_scenario(scenario, robot)
        record = load_extension_record(scenario, path)
        vf = cls(braking, record.level or 0.0, PlanConfig(**record.settings.get("plan", {})), record)
        vf.attach_plans(PlanValues(ArmSafetySpec.from_scenario(scenario, braking.robot), scenario.task.time_step,
                                   vf.plan_config))
        return vf

    def attach_plans(self, plans: PlanValues) -> None:
        """The planner the safe policy uses outside the braking set."""
        self.follower = PlanFollower(plans)

    def describe(self) -> str:
        """One line: what is verified."""
        if self.record is None:
            return f"braking set with its cylinder clearance relaxed by {self.level:.4g} m (not from a verification record)"
        what = f"extension E_c, c = {self.level:.4f} m (plan-then-brake)"
        return "braking set + " + self.record.describe(what) if self.record.level is not None else (
            "braking set only: " + self.record.describe())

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
        if self.follower is None or x.shape != (self.state_dim,) or not np.all(np.isfinite(x)):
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
        n = b.n
        tau = b.robot.zoh_torque(x[:n], x[n:], a, b.control_dt, b.plant_substeps)
        return np.clip(tau, -b.tau_max, b.tau_max)


def braking_extension_factory(scenario: ArmScenario, robot: FixedBaseArm,
                              folder: Path | None = None) -> BrakingExtensionValueFunction:
    """The study's factory for ``--value extended[:DIR]``: the verified record of this scenario (DIR's, or the
    shipped one)."""
    return BrakingExtensionValueFunction.load(scenario, robot, folder)
