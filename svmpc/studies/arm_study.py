"""The arm study: baseline MPC vs SV-MPC on any arm scenario (the paper's Figure 2 is the iiwa's).

Initial states are drawn (seeded) from the scenario's ``[initial_states]`` table
and kept only if they lie in the braking safe set {V_b >= 0}, no collision
sphere is in an obstacle and (``blocked_path``) the straight segment from the
end effector to the goal passes through an obstacle.  Each method runs the task
in closed loop on the plant: pinocchio ABA integrated with ``plant_substeps``
semi-implicit Euler substeps per MPC step (finer than the MPC's Euler model).

Value functions are looked up by name in :mod:`svmpc.studies.arm_values`.
The figures are drawn by :mod:`svmpc.plots.arm_figures` (plots import studies,
not the other way round).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin

from svmpc.atomic_files import write_text_atomic
from svmpc.config.kuka_scenario import KukaScenario, load_kuka_scenario
from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.mpc_controller import MpcController
from svmpc.control.settings import MpcSettings
from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision, as_arm_scenario, build_arm
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.studies.arm_values import make_value_function

@dataclass(frozen=True)
class TrialResult:
    """One closed-loop rollout of one method from one initial state."""

    method: str
    trial: int
    success: bool
    collided: bool
    joint_limits_violated: bool
    min_distance: float
    cost: float
    final_distance: float
    acceleration_violation_steps: int
    max_acceleration_excess: float
    fallbacks: int
    solve_times: tuple[float, ...] = field(repr=False)
    ee_path: tuple[tuple[float, float, float], ...] = field(repr=False)
    closest_distances: tuple[float, ...] = field(repr=False, default=())  # per control step, m
    friction_acceleration_bound: float = 0.0  # rad/s^2: what unmodelled plant friction can add (0 without)
    joint_path: tuple[tuple[float, ...], ...] = field(repr=False, default=())  # q per step (replays only)
    plan_paths: tuple[tuple[tuple[float, float, float], ...], ...] = field(repr=False, default=())  # EE plans


def segment_hits_obstacle(p0: np.ndarray, p1: np.ndarray, collision: ArmCollision, samples: int = 200) -> bool:
    """True when the straight segment p0 -> p1 passes through an obstacle."""
    points = p0 + np.linspace(0.0, 1.0, samples)[:, None] * (p1 - p0)
    return any(bool(np.any(shape.signed_distance(points) < 0.0)) for shape in collision.obstacles)


def initial_states(
    scenario: ArmScenario | KukaScenario, robot: FixedBaseArm, braking: SafetyValueFunction, count: int | None = None
) -> np.ndarray:
    """Seeded initial states from {V_b >= 0}, collision free, whose straight way to the goal is blocked."""
    scenario = as_arm_scenario(scenario)
    cfg = scenario.initial_states
    count = cfg.count if count is None else count
    rng = np.random.default_rng(cfg.seed)
    collision = arm_collision(scenario, robot)
    goal = np.array(scenario.task.goal)
    posture, posture_jitter = np.array(cfg.posture), np.array(cfg.posture_jitter)
    velocity, velocity_jitter = np.array(cfg.velocity), np.array(cfg.velocity_jitter)
    states: list[np.ndarray] = []
    rejected = {"in collision": 0, "straight way to the goal not blocked": 0, "outside the braking set": 0}
    for _ in range(2000 * count):
        q = posture + rng.uniform(-posture_jitter, posture_jitter)
        v = velocity + rng.uniform(-velocity_jitter, velocity_jitter)
        x = np.concatenate([q, v])
        if float(collision.pair_distances(q).min()) < 0.0:
            rejected["in collision"] += 1
            continue
        if cfg.blocked_path and not segment_hits_obstacle(robot.ee_position(q), goal, collision):
            rejected["straight way to the goal not blocked"] += 1
            continue
        if braking.value(x) < 0.0:
            rejected["outside the braking set"] += 1
            continue
        states.append(x)
        if len(states) == count:
            return np.array(states)
    reasons = ", ".join(f"{n} {why}" for why, n in rejected.items() if n)
    raise ConfigError(f"{scenario.name}: could draw only {len(states)} of {count} initial states in "
                      f"{2000 * count} draws (rejected: {reasons}); widen [initial_states] or check the limits")


def run_trial(
    method: str,
    trial: int,
    x0: np.ndarray,
    scenario: ArmScenario,
    robot: FixedBaseArm,
    value_function: SafetyValueFunction | None,
    settings: MpcSettings,
    observe: Callable[[MpcController], None] | None = None,
    record: bool = False,
    friction: "PlantFriction | None" = None,
) -> TrialResult:
    """Roll one controller out on the plant for the task horizon (``observe(controller)`` after every step).

    ``record`` keeps the joint path and the end-effector path of every plan (for a replay)."""
    controller = make_arm_controller(scenario, value_function, settings, robot)
    task = scenario.task
    goal = np.array(task.goal)
    plant = ArmPlant(scenario, robot, friction)
    n = robot.nq
    q, v = x0[:n].copy(), x0[n:].copy()
    path = [tuple(robot.ee_position(q))]
    joints: list[tuple[float, ...]] = [tuple(q)] if record else []
    plans: list[tuple[tuple[float, float, float], ...]] = []
    cost = 0.0
    for _ in range(task.steps):
        u, _ = controller.step(np.concatenate([q, v]))
        if observe is not None:
            observe(controller)
        if record:
            planned = controller.planned_states
            points = [robot.ee_position(x[:n]) for x in planned] if planned is not None else [path[-1]]
            plans.append(tuple(tuple(float(c) for c in p) for p in points))
        q, v = plant.step(q, v, u)
        p = robot.ee_position(q)
        path.append(tuple(float(c) for c in p))
        if record:
            joints.append(tuple(float(c) for c in q))
        cost += task.time_step * float(np.linalg.norm(p - goal))
    final = float(np.linalg.norm(np.array(path[-1]) - goal))
    cost += final
    result = plant.trial_result(method, trial, cost, final, controller, path)
    if record:
        result = replace(result, joint_path=tuple(joints), plan_paths=tuple(plans))
    return result


@dataclass(frozen=True)
class PlantFriction:
    """Joint friction the MPC's model does not have: tau_f = -damping v - coulomb tanh(v / 0.01) (per joint)."""

    damping: float = 0.0  # N·m·s/rad
    coulomb: float = 0.0  # N·m

    def __post_init__(self) -> None:
        for name in ("damping", "coulomb"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"plant {name} must be finite and >= 0, got {value}")

    @property
    def is_zero(self) -> bool:
        """True when the plant has no unmodelled friction."""
        return self.damping == 0.0 and self.coulomb == 0.0

    def torque(self, v: np.ndarray) -> np.ndarray:
        """The friction torque at joint speeds v."""
        return -self.damping * v - self.coulomb * np.tanh(v / 0.01)


class ArmPlant:
    """The study's plant: ABA integrated with ``plant_substeps`` semi-implicit Euler substeps per MPC step.

    It records what the study judges: the closest sphere-obstacle approach (a collision if < 0), joint range
    and speed violations, and the steps whose accelerations leave the box by more than 1 %.
    """

    def __init__(self, scenario: ArmScenario | KukaScenario, robot: FixedBaseArm,
                 friction: PlantFriction | None = None):
        scenario = as_arm_scenario(scenario)
        self.robot = robot
        self.friction = None if friction is None or friction.is_zero else friction
        self.collision = arm_collision(scenario, robot)
        self.a_lo = np.array(scenario.acceleration_lower)
        self.a_hi = np.array(scenario.acceleration_upper)
        self.substeps = scenario.task.plant_substeps
        self.h = scenario.task.time_step / self.substeps
        self.data = robot.model.createData()
        self.min_distance, self.entered, self.limits_bad = math.inf, False, False
        self.acceleration_steps, self.acceleration_excess = 0, 0.0
        self.closest: list[float] = []
        self.friction_bound = 0.0  # sup over visited states of max_i sum_j |M^-1(q)_ij| (damping |v_j| + coulomb)

    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPC period under the torques ``u``: the new (q, v)."""
        robot, model, data, h = self.robot, self.robot.model, self.data, self.h
        a_lo, a_hi = self.a_lo, self.a_hi
        step_bad = False
        step_closest = math.inf
        for _ in range(self.substeps):
            a = pin.aba(model, data, q, v, u if self.friction is None else u + self.friction.torque(v))
            if self.friction is not None:
                inverse = pin.computeMinverse(model, data, q)
                inverse = np.triu(inverse) + np.triu(inverse, 1).T
                bound = np.abs(inverse) @ (self.friction.damping * np.abs(v) + self.friction.coulomb)
                self.friction_bound = max(self.friction_bound, float(np.max(bound)))
            excess = float(np.max(np.maximum(a_lo - a, a - a_hi)))
            if excess > 1e-2 * float(np.min(a_hi)):
                step_bad = True
            self.acceleration_excess = max(self.acceleration_excess, excess)
            v = v + h * a
            q = q + h * v
            d = float(self.collision.pair_distances(q).min())
            step_closest = min(step_closest, d)
            self.min_distance = min(self.min_distance, d)
            self.entered |= d < 0.0
            self.limits_bad |= bool(np.any(q < robot.q_lower) or np.any(q > robot.q_upper))
            self.limits_bad |= bool(np.any(np.abs(v) > robot.v_max * (1.0 + 1e-3)))
        self.acceleration_steps += int(step_bad)
        self.closest.append(step_closest)
        return q, v

    def trial_result(self, method: str, trial: int, cost: float, final: float, controller: MpcController,
                     path: list) -> TrialResult:
        return TrialResult(
            method=method,
            trial=trial,
            success=not self.entered and not self.limits_bad,
            collided=self.entered,
            joint_limits_violated=self.limits_bad,
            min_distance=float(self.min_distance),
            cost=cost,
            final_distance=final,
            acceleration_violation_steps=self.acceleration_steps,
            max_acceleration_excess=max(self.acceleration_excess, 0.0),
            friction_acceleration_bound=self.friction_bound,
            fallbacks=controller.fallback_count,
            solve_times=tuple(r.solve_time for r in controller.records),
            ee_path=tuple(path),
            closest_distances=tuple(self.closest),
        )


@dataclass(frozen=True)
class MethodSummary:
    """Aggregates of one method over all trials."""

    method: str
    trials: int
    successes: int
    success_rate: float
    mean_cost: float
    collisions: int
    joint_limit_violations: int
    acceleration_violation_steps: int
    max_acceleration_excess: float
    fallbacks: int
    solve_time_median_ms: float
    solve_time_p95_ms: float


def summarise(method: str, results: list[TrialResult]) -> MethodSummary:
    times = np.concatenate([np.array(r.solve_times) for r in results]) * 1e3
    n = len(results)
    successes = sum(r.success for r in results)
    return MethodSummary(
        method=method,
        trials=n,
        successes=successes,
        success_rate=successes / n,
        mean_cost=float(np.mean([r.cost for r in results])),
        collisions=sum(r.collided for r in results),
        joint_limit_violations=sum(r.joint_limits_violated for r in results),
        acceleration_violation_steps=sum(r.acceleration_violation_steps for r in results),
        max_acceleration_excess=max(r.max_acceleration_excess for r in results),
        fallbacks=sum(r.fallbacks for r in results),
        solve_time_median_ms=float(np.median(times)),
        solve_time_p95_ms=float(np.percentile(times, 95)),
    )


@dataclass(frozen=True)
class StudyResult:
    """Everything the study produced."""

    scenario: ArmScenario
    initial_states: np.ndarray
    trials: dict[str, list[TrialResult]]
    summaries: dict[str, MethodSummary]
    braking_torque_margin_min: float
    braking_box_margin_min: float = math.inf
    value_notes: dict[str, str] = field(default_factory=dict)

    def paired_cost(self, method: str, reference: str = "sv-mpc-braking") -> dict[str, float] | None:
        """Trial-by-trial cost of ``method`` against ``reference`` over the trials both succeed in."""
        if method not in self.trials or reference not in self.trials or method == reference:
            return None
        pairs = [(a.cost, b.cost) for a, b in zip(self.trials[method], self.trials[reference]) if a.success and b.success]
        if not pairs:
            return None
        diff = np.array([a - b for a, b in pairs])
        return {"pairs": len(pairs), "lower_cost_share": float(np.mean(diff < -1e-6)),
                "mean_cost_difference": float(diff.mean()), "median_cost_difference": float(np.median(diff))}


def run_study(
    scenario: ArmScenario | KukaScenario | None = None,
    trials: int | None = None,
    value: str = "braking",
    settings: MpcSettings | None = None,
    steps: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    record_replay: bool = False,
    friction: PlantFriction | None = None,
    workers: int = 1,
) -> StudyResult:
    """Run the baseline and (unless ``value == "none"``) SV-MPC from the same initial states.

    Any value other than braking runs beside SV-MPC with the braking set, so the
    table compares the two on the same states (``progress(method, done, total)``).
    ``workers`` > 1 runs the trials in a local process pool (the same results:
    each trial is a pure function of its initial state).
    """
    scenario = as_arm_scenario(scenario or load_kuka_scenario())
    if steps is not None:
        task = scenario.task
        scenario = scenario.with_task(
            type(task)(task.goal, steps * task.time_step, task.time_step, task.planning_horizon, task.plant_substeps))
    robot = build_arm(scenario)
    settings = settings or arm_settings(scenario)
    braking = braking_value_function(scenario, robot)
    x0s = initial_states(scenario, robot, braking, trials)
    torque_margin = min(braking.torque_margin(x) for x in x0s)
    box_margin = min(braking.box_margin(x, np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper))
                     for x in x0s)
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None}
    if value != "none":
        if value != "braking":
            methods["sv-mpc-braking"] = braking
        methods[f"sv-mpc-{value}"] = make_value_function(value, scenario, robot)
    results: dict[str, list[TrialResult]] = {}
    if workers > 1 and len(x0s) * len(methods) > 1:
        from svmpc.studies.job_pool import run_jobs

        jobs = [(method, i, x0) for method in methods for i, x0 in enumerate(x0s)]
        setup = (scenario, value, settings, friction, record_replay)
        done = run_jobs(_run_job, jobs, workers, _set_up_worker, setup, lambda: _set_up_worker(*setup),
                        label="arm trials", progress=progress is not None)
        for method in methods:
            results[method] = sorted((r for r in done if r.method == method), key=lambda r: r.trial)
    else:
        for method, vf in methods.items():
            results[method] = []
            for i, x0 in enumerate(x0s):
                results[method].append(run_trial(method, i, x0, scenario, robot, vf, settings,
                                                 record=record_replay and i == 0, friction=friction))
                if progress is not None:
                    progress(method, i + 1, len(x0s))
    summaries = {m: summarise(m, r) for m, r in results.items()}
    notes = {m: vf.describe() for m, vf in methods.items() if vf is not None and hasattr(vf, "describe")}
    return StudyResult(scenario, x0s, results, summaries, torque_margin, box_margin, notes)


_WORKER: dict[str, object] = {}


def _set_up_worker(scenario: ArmScenario, value: str, settings: MpcSettings, friction: PlantFriction | None,
                   record: bool) -> None:
    """Build the arm and the methods' value functions once per worker process."""
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None}
    if value != "none":
        if value != "braking":
            methods["sv-mpc-braking"] = braking
        methods[f"sv-mpc-{value}"] = make_value_function(value, scenario, robot)
    _WORKER.update(scenario=scenario, robot=robot, methods=methods, settings=settings, friction=friction,
                   record=record)


def _run_job(job: tuple[str, int, np.ndarray]) -> TrialResult:
    method, i, x0 = job
    w = _WORKER
    return run_trial(method, i, x0, w["scenario"], w["robot"], w["methods"][method], w["settings"],  # type: ignore[arg-type,index]
                     record=bool(w["record"]) and i == 0, friction=w["friction"])  # type: ignore[arg-type]


def write_outputs(result: StudyResult, out: Path) -> list[Path]:
    """results.json and table.md in ``out`` (the figures: :func:`svmpc.plots.arm_figures.write_figures`)."""
    out.mkdir(parents=True, exist_ok=True)
    payload = {
        "scenario": result.scenario.to_dict(),
        "initial_states": result.initial_states.tolist(),
        "braking_torque_margin_min_Nm": result.braking_torque_margin_min,
        "braking_box_margin_min_rad_s2": result.braking_box_margin_min,
        "summaries": {m: asdict(s) for m, s in result.summaries.items()},
        "value_notes": result.value_notes,
        "paired_cost_vs_braking": {m: p for m in result.summaries if (p := result.paired_cost(m))},
        "trials": {
            m: [{k: v for k, v in asdict(r).items() if k not in ("solve_times", "joint_path", "plan_paths")}
                for r in rs]
            for m, rs in result.trials.items()
        },
    }
    paths = [out / "results.json", out / "table.md"]
    write_text_atomic(paths[0], json.dumps(payload, indent=1) + "\n")
    write_text_atomic(paths[1], format_table(result))
    return paths


def format_table(result: StudyResult) -> str:
    """The summary table as Markdown."""
    lines = [
        "| method | success | mean cost | collisions | joint-limit viol. | accel-viol. steps (max excess, rad/s^2) "
        "| fallbacks | solve median / p95 (ms) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in result.summaries.values():
        lines.append(
            f"| {s.method} | {s.successes}/{s.trials} ({100 * s.success_rate:.0f}%) | {s.mean_cost:.3f} | "
            f"{s.collisions} | {s.joint_limit_violations} | {s.acceleration_violation_steps} "
            f"({s.max_acceleration_excess:.2f}) | "
            f"{s.fallbacks} | {s.solve_time_median_ms:.2f} / {s.solve_time_p95_ms:.2f} |"
        )
    lines.append("")
    bounds = [r.friction_acceleration_bound for rs in result.trials.values() for r in rs]
    if max(bounds, default=0.0) > 0.0:
        lines.append(f"Unmodelled plant friction can change an acceleration by at most {max(bounds):.2f} rad/s^2 "
                     f"(sup over the visited states of max_i sum_j |M^-1_ij| (damping |v_j| + coulomb)); the MPC's model has "
                     f"no friction, so the plant's excess over the box is bounded by this less the rows' back-off.")
    for method in result.summaries:
        paired = result.paired_cost(method)
        if paired:
            lines.append(f"{method} vs sv-mpc-braking, over the {paired['pairs']} trials both succeed in: lower cost in "
                         f"{100 * paired['lower_cost_share']:.0f}%, mean cost difference {paired['mean_cost_difference']:+.4f} "
                         f"(median {paired['median_cost_difference']:+.4f}).")
    for method, note in result.value_notes.items():
        lines.append(f"{method}: {note}")
    lines.append(f"Braking soundness: min torque margin over the initial states' braking trajectories "
                 f"{result.braking_torque_margin_min:.1f} N·m (>= 0 means the torque limits realise braking); "
                 f"min acceleration-box margin of the braking rollouts {result.braking_box_margin_min:.2f} rad/s^2 "
                 f"(braking at {result.scenario.braking_fraction:g} of the box; >= 0 means braking keeps the coffee).")
    return "\n".join(lines) + "\n"
