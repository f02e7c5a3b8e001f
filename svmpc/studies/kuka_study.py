"""The arm study (the paper's Figure 2): baseline MPC vs SV-MPC on the iiwa with a cylinder.

Initial states are drawn (seeded) from the scenario's ``[initial_states]``
table and kept only if they lie in the braking safe set {V_b >= 0}, the end
effector is outside the cylinder and the straight segment from the end effector
to the goal passes through the cylinder.  Each method runs the 1 s task in
closed loop on the plant: pinocchio ABA integrated with ``plant_substeps``
semi-implicit Euler substeps per MPC step (finer than the MPC's Euler model).

Value functions are looked up by name in :data:`VALUE_FACTORIES`; ``"braking"``
and ``"none"`` ship here, and a learned value function registers itself with
:func:`register_value_factory` (the seam for ``--value learned``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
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
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.systems.cylinder_failure_set import CylinderFailureSet
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa

ValueFactory = Callable[[KukaScenario, KukaIiwa], SafetyValueFunction]

VALUE_FACTORIES: dict[str, ValueFactory] = {"braking": braking_value_function}


def register_value_factory(name: str, factory: ValueFactory) -> None:
    """Make ``--value NAME`` available (e.g. the learned value function of a later issue)."""
    VALUE_FACTORIES[name] = factory


def make_value_function(name: str, scenario: KukaScenario, robot: KukaIiwa) -> SafetyValueFunction | None:
    """The named value function, or None for ``"none"`` (baseline only)."""
    if name == "none":
        return None
    if name not in VALUE_FACTORIES:
        raise ConfigError(f"unknown value function '{name}'; available: none, {', '.join(sorted(VALUE_FACTORIES))}")
    return VALUE_FACTORIES[name](scenario, robot)


@dataclass(frozen=True)
class TrialResult:
    """One closed-loop rollout of one method from one initial state."""

    method: str
    trial: int
    success: bool
    entered_cylinder: bool
    joint_limits_violated: bool
    min_distance: float
    cost: float
    final_distance: float
    acceleration_violation_steps: int
    max_acceleration_excess: float
    fallbacks: int
    solve_times: tuple[float, ...] = field(repr=False)
    ee_path: tuple[tuple[float, float, float], ...] = field(repr=False)


def segment_hits_cylinder(p0: np.ndarray, p1: np.ndarray, failure: CylinderFailureSet, samples: int = 200) -> bool:
    """True when the straight segment p0 -> p1 passes through the cylinder."""
    return any(failure.contains(p0 + t * (p1 - p0)) for t in np.linspace(0.0, 1.0, samples))


def initial_states(
    scenario: KukaScenario, robot: KukaIiwa, braking: SafetyValueFunction, count: int | None = None
) -> np.ndarray:
    """Seeded initial states from {V_b >= 0} whose straight way to the goal crosses the cylinder."""
    cfg = scenario.initial_states
    count = cfg.count if count is None else count
    rng = np.random.default_rng(cfg.seed)
    failure = CylinderFailureSet(scenario.cylinder)
    goal = np.array(scenario.task.goal)
    states: list[np.ndarray] = []
    for _ in range(2000 * count):
        q = np.empty(NQ)
        v = np.empty(NQ)
        q[0] = rng.uniform(*cfg.start_angle)
        q[1:] = np.array(cfg.posture) + rng.uniform(-cfg.posture_jitter, cfg.posture_jitter, NQ - 1)
        v[0] = rng.uniform(*cfg.base_speed)
        v[1:] = rng.uniform(-cfg.velocity_jitter, cfg.velocity_jitter, NQ - 1)
        x = np.concatenate([q, v])
        p = robot.ee_position(q)
        if failure.contains(p) or not segment_hits_cylinder(p, goal, failure):
            continue
        if braking.value(x) < 0.0:
            continue
        states.append(x)
        if len(states) == count:
            return np.array(states)
    raise ConfigError(f"could draw only {len(states)} of {count} initial states; widen [initial_states]")


def run_trial(
    method: str,
    trial: int,
    x0: np.ndarray,
    scenario: KukaScenario,
    robot: KukaIiwa,
    value_function: SafetyValueFunction | None,
    settings: MpcSettings,
    observe: Callable[[MpcController], None] | None = None,
) -> TrialResult:
    """Roll one controller out on the plant for the task horizon (``observe(controller)`` after every step)."""
    controller = make_arm_controller(scenario, value_function, settings, robot)
    task = scenario.task
    goal = np.array(task.goal)
    plant = ArmPlant(scenario, robot)
    q, v = x0[:NQ].copy(), x0[NQ:].copy()
    path = [tuple(robot.ee_position(q))]
    cost = 0.0
    for _ in range(task.steps):
        u, _ = controller.step(np.concatenate([q, v]))
        if observe is not None:
            observe(controller)
        q, v = plant.step(q, v, u)
        p = robot.ee_position(q)
        path.append(tuple(float(c) for c in p))
        cost += task.time_step * float(np.linalg.norm(p - goal))
    final = float(np.linalg.norm(np.array(path[-1]) - goal))
    cost += final
    return plant.trial_result(method, trial, cost, final, controller, path)


class ArmPlant:
    """The study's plant: ABA integrated with ``plant_substeps`` semi-implicit Euler substeps per MPC step.

    It records what the study judges: the closest approach to the cylinder (entered if < 0), joint range
    and speed violations, and the steps whose accelerations leave the box by more than 1 %.
    """

    def __init__(self, scenario: KukaScenario, robot: KukaIiwa):
        self.robot = robot
        self.failure = CylinderFailureSet(scenario.cylinder)
        self.a_lo = np.array(scenario.arm.acceleration_lower)
        self.a_hi = np.array(scenario.arm.acceleration_upper)
        self.substeps = scenario.task.plant_substeps
        self.h = scenario.task.time_step / self.substeps
        self.data = robot.model.createData()
        self.min_distance, self.entered, self.limits_bad = math.inf, False, False
        self.acceleration_steps, self.acceleration_excess = 0, 0.0

    def step(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One MPC period under the torques ``u``: the new (q, v)."""
        robot, model, data, h = self.robot, self.robot.model, self.data, self.h
        a_lo, a_hi = self.a_lo, self.a_hi
        step_bad = False
        for _ in range(self.substeps):
            a = pin.aba(model, data, q, v, u)
            excess = float(np.max(np.maximum(a_lo - a, a - a_hi)))
            if excess > 1e-2 * float(np.min(a_hi)):
                step_bad = True
            self.acceleration_excess = max(self.acceleration_excess, excess)
            v = v + h * a
            q = q + h * v
            pin.forwardKinematics(model, data, q)
            p = pin.updateFramePlacement(model, data, robot.ee_frame_id).translation
            d = self.failure.signed_distance(p)
            self.min_distance = min(self.min_distance, d)
            self.entered |= d < 0.0
            self.limits_bad |= bool(np.any(q < robot.q_lower) or np.any(q > robot.q_upper))
            self.limits_bad |= bool(np.any(np.abs(v) > robot.v_max * (1.0 + 1e-3)))
        self.acceleration_steps += int(step_bad)
        return q, v

    def trial_result(self, method: str, trial: int, cost: float, final: float, controller: MpcController,
                     path: list) -> TrialResult:
        return TrialResult(
            method=method,
            trial=trial,
            success=not self.entered and not self.limits_bad,
            entered_cylinder=self.entered,
            joint_limits_violated=self.limits_bad,
            min_distance=float(self.min_distance),
            cost=cost,
            final_distance=final,
            acceleration_violation_steps=self.acceleration_steps,
            max_acceleration_excess=max(self.acceleration_excess, 0.0),
            fallbacks=controller.fallback_count,
            solve_times=tuple(r.solve_time for r in controller.records),
            ee_path=tuple(path),
        )


@dataclass(frozen=True)
class MethodSummary:
    """Aggregates of one method over all trials."""

    method: str
    trials: int
    successes: int
    success_rate: float
    mean_cost: float
    entered_cylinder: int
    joint_limit_violations: int
    acceleration_violation_steps: int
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
        entered_cylinder=sum(r.entered_cylinder for r in results),
        joint_limit_violations=sum(r.joint_limits_violated for r in results),
        acceleration_violation_steps=sum(r.acceleration_violation_steps for r in results),
        fallbacks=sum(r.fallbacks for r in results),
        solve_time_median_ms=float(np.median(times)),
        solve_time_p95_ms=float(np.percentile(times, 95)),
    )


@dataclass(frozen=True)
class StudyResult:
    """Everything the study produced."""

    scenario: KukaScenario
    initial_states: np.ndarray
    trials: dict[str, list[TrialResult]]
    summaries: dict[str, MethodSummary]
    braking_torque_margin_min: float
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
    scenario: KukaScenario | None = None,
    trials: int | None = None,
    value: str = "braking",
    settings: MpcSettings | None = None,
    steps: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> StudyResult:
    """Run the baseline and (unless ``value == "none"``) SV-MPC from the same initial states.

    Any value other than braking runs beside SV-MPC with the braking set, so the
    table compares the two on the same states (``progress(method, done, total)``).
    """
    scenario = scenario or load_kuka_scenario()
    if steps is not None:
        task = scenario.task
        scenario = KukaScenario(
            scenario.name, scenario.arm, scenario.cylinder,
            type(task)(task.goal, steps * task.time_step, task.time_step, task.planning_horizon, task.plant_substeps),
            scenario.initial_states, scenario.source,
        )
    robot = KukaIiwa(scenario.arm.tool_offset)
    settings = settings or arm_settings(scenario)
    braking = braking_value_function(scenario, robot)
    x0s = initial_states(scenario, robot, braking, trials)
    torque_margin = min(braking.torque_margin(x) for x in x0s)
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None}
    if value != "none":
        if value != "braking":
            methods["sv-mpc-braking"] = braking
        methods[f"sv-mpc-{value}"] = make_value_function(value, scenario, robot)
    results: dict[str, list[TrialResult]] = {}
    for method, vf in methods.items():
        results[method] = []
        for i, x0 in enumerate(x0s):
            results[method].append(run_trial(method, i, x0, scenario, robot, vf, settings))
            if progress is not None:
                progress(method, i + 1, len(x0s))
    summaries = {m: summarise(m, r) for m, r in results.items()}
    notes = {m: vf.describe() for m, vf in methods.items() if vf is not None and hasattr(vf, "describe")}
    return StudyResult(scenario, x0s, results, summaries, torque_margin, notes)


def write_outputs(result: StudyResult, out: Path) -> list[Path]:
    """results.json, table.md and ee_trajectories.png in ``out``."""
    from svmpc.plots.kuka_figures import plot_ee_trajectories

    out.mkdir(parents=True, exist_ok=True)
    payload = {
        "scenario": result.scenario.to_dict(),
        "initial_states": result.initial_states.tolist(),
        "braking_torque_margin_min_Nm": result.braking_torque_margin_min,
        "summaries": {m: asdict(s) for m, s in result.summaries.items()},
        "value_notes": result.value_notes,
        "paired_cost_vs_braking": {m: p for m in result.summaries if (p := result.paired_cost(m))},
        "trials": {
            m: [{k: v for k, v in asdict(r).items() if k not in ("solve_times",)} for r in rs]
            for m, rs in result.trials.items()
        },
    }
    paths = [out / "results.json", out / "table.md", out / "ee_trajectories.png"]
    write_text_atomic(paths[0], json.dumps(payload, indent=1) + "\n")
    write_text_atomic(paths[1], format_table(result))
    plot_ee_trajectories(result, paths[2])
    return paths


def format_table(result: StudyResult) -> str:
    """The summary table as Markdown."""
    lines = [
        "| method | success | mean cost | entered cylinder | joint-limit viol. | accel-viol. steps | fallbacks | solve median / p95 (ms) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in result.summaries.values():
        lines.append(
            f"| {s.method} | {s.successes}/{s.trials} ({100 * s.success_rate:.0f}%) | {s.mean_cost:.3f} | "
            f"{s.entered_cylinder} | {s.joint_limit_violations} | {s.acceleration_violation_steps} | "
            f"{s.fallbacks} | {s.solve_time_median_ms:.2f} / {s.solve_time_p95_ms:.2f} |"
        )
    lines.append("")
    for method in result.summaries:
        paired = result.paired_cost(method)
        if paired:
            lines.append(f"{method} vs sv-mpc-braking, over the {paired['pairs']} trials both succeed in: lower cost in "
                         f"{100 * paired['lower_cost_share']:.0f}%, mean cost difference {paired['mean_cost_difference']:+.4f} "
                         f"(median {paired['median_cost_difference']:+.4f}).")
    for method, note in result.value_notes.items():
        lines.append(f"{method}: {note}")
    lines.append(f"Braking soundness: min torque margin over the initial states' braking trajectories "
                 f"{result.braking_torque_margin_min:.1f} N·m (>= 0 means the torque limits realise braking).")
    return "\n".join(lines) + "\n"
