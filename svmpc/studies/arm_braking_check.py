"""The arm's braking set {V_b >= delta} checked on the study's plant (``svmpc verify`` / ``svmpc value`` for arms).

SV-MPC's terminal set for an arm is the analytic braking set of
:mod:`svmpc.safety.braking_value`: V_b(x) is the sphere-obstacle clearance along
the braking path *in the model* (every joint decelerating at its bound, sampled
every 10 ms).  That is sound only as far as the model, the sampling and the torque
limits go.  :func:`certify_braking_level` checks it by the scenario approach on
the plant the study judges (:class:`~svmpc.studies.arm_trial.ArmPlant`: ABA with
``plant_substeps`` semi-implicit Euler substeps per control period): for each
candidate level delta in increasing order, N = required_samples(eps, beta) states
are drawn uniformly from the study's ``[initial_states]`` box and kept if
V_b >= delta; the braking policy (the value's ``safe_control``, held for each
control period, torques clipped to the limits) drives each on the plant until
every joint rests, and a state fails if its path ever brings a sphere into an
obstacle, leaves a joint range or speed limit, turns non-finite or does not come
to rest in time.  The first level with no failure is certified: a state drawn the
same way fails with probability at most eps, at confidence 1 - beta.

What it covers: the collision spheres (not the URDF's meshes) against the
scenario's obstacles, at every plant substep (not between substeps), on the
nominal plant (no unmodelled friction or payload).

:func:`braking_set_report` is the set's soundness report without certification:
the share of the box inside {V_b >= 0}, the longest braking time and the smallest
torque margin over the samples in the set.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from svmpc.config.limits import MAX_CHECK_SAMPLES
from svmpc.errors import ConfigError, StateError
from svmpc.safety.scenario_approach import check_eps_beta, epsilon_bound, required_samples
from svmpc.scenarios.arm_scenario import ArmScenario, braking_time
from svmpc.studies.arm_trial import ArmPlant
from svmpc.systems.fixed_base_arm import FixedBaseArm

Progress = Callable[[str, int, int], None]  # (name, done, total), as svmpc.progress_report.named_progress

# A joint is at rest below this speed: the braking policy's last step aims at v = 0 exactly, and on the
# shipped arms the plant ends it within 1e-12 rad/s; 1e-5 rad/s is 0.01 mrad of drift a second.
REST_SPEED = 1e-5  # rad/s
# The plant may brake a little longer than the model's double integrator (the zero-order hold's last
# partial step): the rollout is allowed this beyond the model's braking time before "did not stop".
STOP_MARGIN_S = 0.2  # s
# Control periods the arm must then hold still (the held gravity torque within the limits, no drift).
HOLD_STEPS = 5
# Draws of the box per state kept: a level whose set is under 1/20 of the box is refused rather than
# sampled for minutes (its states would hardly be the study's).
DRAWS_PER_STATE = 20

COVERS = ("the collision spheres (not the URDF's meshes) against the scenario's obstacles, the joint ranges and "
          "speed limits, checked at every plant substep (not between substeps), on the nominal ABA plant with the "
          "scenario's plant_substeps and torques clipped to the robot's limits (no unmodelled friction or payload), "
          "from states drawn uniformly from the [initial_states] box with V_b >= level")


class BrakingPolicy(Protocol):
    """What the check needs of a value: V(x) to draw states and the safe policy to roll them out."""

    def value(self, state: np.ndarray) -> float: ...

    def safe_control(self, state: np.ndarray) -> np.ndarray: ...


def sampling_box(scenario: ArmScenario) -> tuple[np.ndarray, np.ndarray]:
    """The box the study draws its initial states from: posture +- jitter, velocity +- jitter."""
    cfg = scenario.initial_states
    posture, velocity = np.array(cfg.posture), np.array(cfg.velocity)
    pj, vj = np.array(cfg.posture_jitter), np.array(cfg.velocity_jitter)
    return np.concatenate([posture - pj, velocity - vj]), np.concatenate([posture + pj, velocity + vj])


def model_braking_time(scenario: ArmScenario, v: np.ndarray) -> float:
    """Seconds the braking path in the model takes to rest from speeds v (the slowest joint's stop)."""
    times = [braking_time(float(s), lo if s > 0.0 else hi, scenario.braking_fraction)
             for s, lo, hi in zip(v, scenario.acceleration_lower, scenario.acceleration_upper) if s != 0.0]
    return max(times, default=0.0)


def box_braking_time(scenario: ArmScenario) -> float:
    """The longest model braking time from any speed of the sampling box (its worst corner)."""
    lower, upper = sampling_box(scenario)
    n = len(scenario.initial_states.posture)
    return max(model_braking_time(scenario, lower[n:]), model_braking_time(scenario, upper[n:]))


@dataclass(frozen=True)
class BrakingOutcome:
    """One braking rollout on the plant."""

    min_clearance: float  # m, the closest sphere-obstacle (and, with [collision] self, sphere-pair) approach
    collided: bool
    limits_violated: bool  # a joint range or speed limit left
    stopped: bool  # every joint at rest, held for HOLD_STEPS periods, in time
    finite: bool  # False: the policy or the plant gave NaN/inf (or the policy refused the state)
    saturated: bool  # the policy asked for a torque at or beyond a limit (clipped)
    left_box: bool  # an acceleration left the scenario's box by more than 1 % (the coffee; not a failure)
    steps: int

    @property
    def failed(self) -> bool:
        """A failure of the braking set's promise: collision, a limit, no rest, or a diverged rollout."""
        return self.collided or self.limits_violated or not self.stopped or not self.finite


def brake_on_plant(scenario: ArmScenario, robot: FixedBaseArm, policy: BrakingPolicy, x0: np.ndarray) -> BrakingOutcome:
    """Roll ``policy.safe_control`` (held each control period, clipped to the torque limits) on the plant from x0."""
    plant = ArmPlant(scenario, robot)
    n, dt = robot.nq, scenario.task.time_step
    tau_max = np.asarray(robot.torque_limits, dtype=float)
    q, v = np.array(x0[:n], dtype=float), np.array(x0[n:], dtype=float)
    clearance = float(plant.collision.pair_distances(q).min())
    if plant.self_pairs is not None:  # [collision] self = true: the arm's own sphere pairs are part of the promise
        clearance = min(clearance, plant.self_pairs.min_distance(q))
    budget = math.ceil((model_braking_time(scenario, v) + STOP_MARGIN_S) / dt) + HOLD_STEPS
    saturated, finite, resting, steps = False, True, 0, 0
    while steps < budget and resting < HOLD_STEPS:
        try:
            u = np.asarray(policy.safe_control(np.concatenate([q, v])), dtype=float).reshape(-1)
        except StateError:
            finite = False
            break
        if u.shape != (n,) or not np.all(np.isfinite(u)):
            finite = False
            break
        saturated |= bool(np.any(np.abs(u) >= tau_max))
        q, v = plant.step(q, v, np.clip(u, -tau_max, tau_max))
        steps += 1
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            finite = False
            break
        resting = resting + 1 if float(np.max(np.abs(v), initial=0.0)) <= REST_SPEED else 0
    clearance = min(clearance, float(plant.min_distance), float(plant.self_min_distance))
    return BrakingOutcome(min_clearance=clearance, collided=clearance < 0.0 or plant.entered or plant.self_entered,
                          limits_violated=plant.limits_bad, stopped=finite and resting >= HOLD_STEPS,
                          finite=finite, saturated=saturated, left_box=plant.acceleration_steps > 0, steps=steps)


def draw_level_states(policy: BrakingPolicy, box: tuple[np.ndarray, np.ndarray], count: int, level: float,
                      rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """``count`` states uniform in ``box`` with V >= level, and the draws it took (ConfigError past the cap)."""
    lower, upper = box
    states: list[np.ndarray] = []
    draws = 0
    while len(states) < count:
        if draws >= DRAWS_PER_STATE * count:
            raise ConfigError(f"level {level:g}: only {len(states)} of {draws:,} states drawn from the "
                              f"[initial_states] box have V_b >= {level:g} (need {count}); the set is under "
                              f"1/{DRAWS_PER_STATE} of the box: try lower levels")
        x = rng.uniform(lower, upper)
        draws += 1
        if policy.value(x) >= level:
            states.append(x)
    return np.array(states), draws


@dataclass
class LevelCount:
    """What one candidate level's N rollouts gave."""

    level: float
    samples: int
    draws: int = 0
    failures: int = 0
    collisions: int = 0
    joint_limit_violations: int = 0
    not_at_rest: int = 0
    diverged: int = 0
    torque_saturated: int = 0
    left_acceleration_box: int = 0
    min_clearance_m: float = math.inf
    longest_rollout_s: float = 0.0
    eps_bound: float = 1.0
    refused: str = ""  # why the level could not be sampled (then it has no counts)

    def add(self, outcome: BrakingOutcome, time_step: float) -> None:
        self.failures += int(outcome.failed)
        self.collisions += int(outcome.collided)
        self.joint_limit_violations += int(outcome.limits_violated)
        self.not_at_rest += int(outcome.finite and not outcome.stopped)
        self.diverged += int(not outcome.finite)
        self.torque_saturated += int(outcome.saturated)
        self.left_acceleration_box += int(outcome.left_box)
        self.min_clearance_m = min(self.min_clearance_m, outcome.min_clearance)
        self.longest_rollout_s = max(self.longest_rollout_s, outcome.steps * time_step)

    def line(self, beta: float) -> str:
        """One printed line, as the planar verify prints."""
        if self.refused:
            return f"level {self.level:g}: not checked: {self.refused}"
        return (f"level {self.level:g}: {self.failures} of {self.samples} states failed under the braking policy on "
                f"the plant ({self.collisions} collisions, {self.joint_limit_violations} joint limits, "
                f"{self.not_at_rest} not at rest, {self.diverged} diverged); {self.torque_saturated} needed torques "
                f"beyond the limits; closest approach {self.min_clearance_m:.4g} m (eps bound {self.eps_bound:.4f} "
                f"at confidence 1 - {beta:g})")


@dataclass
class BrakingCheck:
    """The scenario approach on the braking set: every level tried and the certified one (None: none passed)."""

    scenario: str
    eps: float
    beta: float
    seed: int
    samples: int
    candidates: tuple[float, ...] = ()
    levels: list[LevelCount] = field(default_factory=list)
    certified_level: float | None = None
    eps_achieved: float | None = None
    wall_time_s: float = 0.0

    def to_dict(self, settings: dict[str, Any] | None = None) -> dict[str, Any]:
        """The verification record (``verification.json``)."""
        return {
            "kind": "arm braking set",
            "scenario": self.scenario,
            "settings": {"eps": self.eps, "beta": self.beta, "seed": self.seed,
                         "levels": list(self.candidates), **(settings or {})},
            "samples_per_level": self.samples,
            "levels_tried": [_finite_or_none(asdict(c)) for c in self.levels],
            "certified_level": self.certified_level,
            "eps_achieved": self.eps_achieved,
            "confidence": 1.0 - self.beta,
            "method": ("scenario approach: N states uniform in the [initial_states] box with V_b >= level, the braking "
                       "policy (safe_control, zero-order hold over each control period) on the ABA plant until every "
                       "joint rests; zero failures allowed"),
            "covers": COVERS,
            "rest": {"speed_rad_s": REST_SPEED, "hold_steps": HOLD_STEPS, "stop_margin_s": STOP_MARGIN_S},
            "wall_time_s": self.wall_time_s,
        }

    def summary(self) -> str:
        if self.certified_level is None:
            return "no level certified"
        return (f"certified level delta = {self.certified_level:g}: 0 of {self.samples} sampled states of "
                f"{{V_b >= delta}} failed under the braking policy on the plant (eps = {self.eps_achieved:.4g} at "
                f"confidence 1 - {self.beta:g})")


def _finite_or_none(record: dict[str, Any]) -> dict[str, Any]:
    """The record with its infinite floats (an empty minimum) as None: JSON has no infinity."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in record.items()}


def check_samples(eps: float, beta: float) -> int:
    """N for (eps, beta), refused in one line beyond MAX_CHECK_SAMPLES rollouts a level."""
    check_eps_beta(eps, beta)
    n = required_samples(eps, beta)
    if n > MAX_CHECK_SAMPLES:
        raise ConfigError(f"--eps {eps:g} --beta {beta:g} need {n:,} braking rollouts a level, more than "
                          f"{MAX_CHECK_SAMPLES:,} (~0.1 s each): raise --eps or --beta")
    return n


def certify_braking_level(scenario: ArmScenario, robot: FixedBaseArm, policy: BrakingPolicy, eps: float = 0.01,
                          beta: float = 1e-6, seed: int = 0, levels: Sequence[float] = (0.0, 0.005, 0.01, 0.02),
                          log: Callable[[str], None] = print, progress: Progress | None = None) -> BrakingCheck:
    """Try ``levels`` in increasing order; the first with no failing rollout is certified (None if none)."""
    n = check_samples(eps, beta)
    candidates = tuple(sorted(set(float(v) for v in levels)))
    check = BrakingCheck(scenario.name, eps, beta, seed, n, candidates)
    box, dt = sampling_box(scenario), scenario.task.time_step
    start = time.perf_counter()
    for index, level in enumerate(candidates):
        count = LevelCount(level, n)
        check.levels.append(count)
        try:
            states, count.draws = draw_level_states(policy, box, n, level, np.random.default_rng([seed, index]))
        except ConfigError as exc:
            count.refused = str(exc)
            log(count.line(beta))
            break  # a higher level's set is smaller still
        for i, x in enumerate(states):
            count.add(brake_on_plant(scenario, robot, policy, x), dt)
            if progress is not None:
                progress(f"level {level:g}", i + 1, n)
        count.eps_bound = float(epsilon_bound(n, count.failures, beta))
        log(count.line(beta))
        if count.failures == 0:
            check.certified_level, check.eps_achieved = level, count.eps_bound
            break
    check.wall_time_s = time.perf_counter() - start
    return check


@dataclass(frozen=True)
class BrakingSetReport:
    """The braking set's soundness figures on seeded samples of the [initial_states] box."""

    scenario: str
    samples: int
    seed: int
    inside: int
    share_inside: float
    longest_braking_time_s: float  # over the samples inside the set (the model's braking path)
    box_longest_braking_time_s: float  # from the box's fastest corner
    min_torque_margin_Nm: float  # over the samples inside (< 0: the torque limits cannot realise the braking)
    torque_margin_negative: int
    min_value: float
    max_value: float
    note: str = ("the arm's safety value is the analytic braking set V_b (svmpc.safety.braking_value): nothing to "
                 "compute, no grid; sound if the torque limits realise the braking (the torque margin) and as far as "
                 "the sphere model and the braking path's sampling go; 'svmpc verify --scenario F' checks a level "
                 "of it on the plant")

    def to_dict(self) -> dict[str, Any]:
        return _finite_or_none(asdict(self))

    def lines(self) -> list[str]:
        return [
            f"{self.inside} of {self.samples} states of the [initial_states] box ({100 * self.share_inside:.1f}%) lie "
            f"in the braking set {{V_b >= 0}} (V_b from {self.min_value:.4g} to {self.max_value:.4g} m)",
            f"longest braking time: {self.longest_braking_time_s:.3g} s over the samples in the set, "
            f"{self.box_longest_braking_time_s:.3g} s from the box's fastest corner",
            f"smallest torque margin over the samples in the set: {self.min_torque_margin_Nm:.4g} N·m "
            f"({self.torque_margin_negative} below 0)",
            f"note: {self.note}",
        ]


def braking_set_report(scenario: ArmScenario, value: Any, samples: int = 2000, seed: int = 0,
                       progress: Progress | None = None) -> BrakingSetReport:
    """Seeded Monte Carlo over the sampling box: the share in {V_b >= 0}, braking times, torque margins.

    ``value`` is a :class:`~svmpc.safety.braking_value.BrakingValueFunction` (``value`` and ``torque_margin``).
    """
    if not 1 <= samples <= MAX_CHECK_SAMPLES:
        raise ConfigError(f"--samples must be an integer in [1, {MAX_CHECK_SAMPLES:,}], got {samples!r}")
    lower, upper = sampling_box(scenario)
    n = len(scenario.initial_states.posture)
    states = np.random.default_rng([seed, 7]).uniform(lower, upper, size=(samples, lower.size))
    values = np.empty(samples)
    longest, margin, negative = 0.0, math.inf, 0
    for i, x in enumerate(states):
        values[i] = value.value(x)
        if values[i] >= 0.0:
            longest = max(longest, model_braking_time(scenario, x[n:]))
            m = float(value.torque_margin(x))
            margin = min(margin, m)
            negative += int(m < 0.0)
        if progress is not None:
            progress("braking set samples", i + 1, samples)
    inside = int(np.count_nonzero(values >= 0.0))
    return BrakingSetReport(scenario.name, samples, seed, inside, inside / samples, longest,
                            box_braking_time(scenario), margin, negative, float(values.min()), float(values.max()))
