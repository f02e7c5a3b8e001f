"""One rollout on an arm scenario (``svmpc run --scenario ARM.toml``): SV-MPC and the baseline from one state.

The start is given (checked: 2n finite numbers, positions within the joint ranges, speeds
within the limits) or drawn as the study draws its initial states (:func:`initial_states`:
seeded, in {V_b >= 0}, collision free, the straight way to the goal blocked).  Each method is
one :func:`run_trial` on the study's plant, so a rollout is the study's trial on that state;
the result is a one-state :class:`StudyResult`, which the study's figure and replays draw.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from svmpc.atomic_files import write_text_atomic
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision
from svmpc.studies.arm_study import StudyResult, summarise
from svmpc.studies.arm_trial import TrialResult, initial_states, run_trial
from svmpc.systems.fixed_base_arm import FixedBaseArm

ROLLOUT_VALUES = ("braking", "none")  # --value: SV-MPC with the braking set, or the baseline alone


def check_value_name(value: str) -> str:
    """``--value``: braking (SV-MPC with the braking set beside the baseline) or none (the baseline alone)."""
    if value not in ROLLOUT_VALUES:
        raise ConfigError(f"--value: expected {' or '.join(ROLLOUT_VALUES)}, got {value!r}")
    return value


def parse_start(text: str, robot: FixedBaseArm) -> np.ndarray:
    """``--start q1,...,qn,v1,...,vn``: 2n finite numbers, q in the joint ranges, |v| within the speed limits."""
    n = robot.nq
    try:
        values = [float(part) for part in text.split(",")]
    except ValueError:
        raise ConfigError(f"--start: expected {2 * n} comma-separated numbers (q1..q{n}, v1..v{n}), "
                          f"got {text!r}") from None
    if len(values) != 2 * n:
        raise ConfigError(f"--start: expected {2 * n} numbers (q1..q{n}, v1..v{n}) for this {n}-joint arm, "
                          f"got {len(values)}")
    for i, x in enumerate(values):
        if not math.isfinite(x):
            raise ConfigError(f"--start: {_entry(i, n)} = {x} is not finite")
    x0 = np.array(values)
    q, v = x0[:n], x0[n:]
    for i in range(n):
        if not robot.q_lower[i] <= q[i] <= robot.q_upper[i]:
            raise ConfigError(f"--start: {_entry(i, n)} = {q[i]:g} rad is outside joint {i + 1}'s range "
                              f"[{robot.q_lower[i]:g}, {robot.q_upper[i]:g}]")
        if abs(v[i]) > robot.v_max[i]:
            raise ConfigError(f"--start: {_entry(n + i, n)} = {v[i]:g} rad/s is over joint {i + 1}'s speed "
                              f"limit {robot.v_max[i]:g}")
    return x0


def _entry(i: int, n: int) -> str:
    return f"q{i + 1}" if i < n else f"v{i - n + 1}"


def with_steps(scenario: ArmScenario, steps: int | None) -> ArmScenario:
    """The scenario with its task shortened (or lengthened) to ``steps`` MPC steps (None: as it is)."""
    if steps is None:
        return scenario
    task = scenario.task
    return scenario.with_task(
        task.with_steps(steps))


def draw_start(scenario: ArmScenario, robot: FixedBaseArm, braking: SafetyValueFunction,
               seed: int | None = None) -> np.ndarray:
    """The first initial state the study draws, with the scenario's ``[initial_states]`` seed or ``seed``."""
    if seed is not None:
        scenario = replace(scenario, initial_states=replace(scenario.initial_states, seed=seed))
    return initial_states(scenario, robot, braking, 1)[0]


def describe_start(scenario: ArmScenario, robot: FixedBaseArm, braking: SafetyValueFunction,
                   x0: np.ndarray) -> tuple[float, float, str]:
    """V_b at the start, its closest sphere-obstacle distance (m), and the line that says both."""
    level = float(braking.value(x0))
    clearance = float(arm_collision(scenario, robot).pair_distances(x0[: robot.nq]).min())
    note = "" if level >= 0.0 else " (outside the braking set: no safety guarantee)"
    note += "" if clearance >= 0.0 else " (a sphere is in an obstacle)"
    return level, clearance, f"start {np.round(x0, 3).tolist()}, V_b = {level:.3f}, clearance {clearance:.3f} m{note}"


@dataclass(frozen=True)
class ArmRollout:
    """One rollout per method from one start (``study``: the one-state study the figures draw)."""

    study: StudyResult
    value: str
    seed: int | None  # the seed the start was drawn with; None for a given start
    start_value: float  # V_b at the start (< 0: outside the braking set, no guarantee)
    start_clearance: float  # closest sphere-obstacle distance at the start (m)

    @property
    def start(self) -> np.ndarray:
        return self.study.initial_states[0]

    @property
    def results(self) -> dict[str, TrialResult]:
        return {method: trials[0] for method, trials in self.study.trials.items()}


def run_rollout(scenario: ArmScenario, robot: FixedBaseArm, start: np.ndarray | None = None,
                seed: int | None = None, value: str = "braking", record: bool = False,
                announce: Callable[[str], None] | None = None, plant: str = "svmpc") -> ArmRollout:
    """The baseline and (unless ``value == "none"``) SV-MPC with the braking set, from ``start`` or a drawn one.

    ``announce(line)`` is told the start before the rollouts; ``record`` keeps what the replays need;
    ``plant`` is the study's (:data:`~svmpc.studies.arm_trial.PLANTS`: "mujoco" steps the loop in MuJoCo)."""
    from svmpc.studies.arm_plants import describe_plant, plant_factory

    check_value_name(value)
    factory = plant_factory(plant, scenario, robot)  # checks the name (and MuJoCo's model) first
    braking = braking_value_function(scenario, robot)
    x0 = np.array(start, dtype=float) if start is not None else draw_start(scenario, robot, braking, seed)
    level, clearance, line = describe_start(scenario, robot, braking, x0)
    if announce is not None:
        announce(line)
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None}
    if value == "braking":
        methods["sv-mpc-braking"] = braking
    settings = arm_settings(scenario)
    trials = {method: [run_trial(method, 0, x0, scenario, robot, vf, settings, record=record, plant_factory=factory)]
              for method, vf in methods.items()}
    lo, hi = np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper)
    study = StudyResult(scenario, x0[None, :], trials, {m: summarise(m, r) for m, r in trials.items()},
                        braking.torque_margin(x0), braking.box_margin(x0, lo, hi), plant=plant,
                        plant_description=describe_plant(plant, scenario, robot))
    return ArmRollout(study, value, None if start is not None else seed, level, clearance)


def solve_ms(result: TrialResult) -> dict[str, float]:
    """Median, 95th percentile and largest solve time of a rollout (ms)."""
    times = np.array(result.solve_times) * 1e3
    if not times.size:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    return {"median": float(np.median(times)), "p95": float(np.percentile(times, 95)), "max": float(times.max())}


def method_line(method: str, result: TrialResult) -> str:
    """One line: failed or safe, arrived (when) or not, min clearance, cost, fallback steps, final distance,
    median solve time."""
    why = [what for what, bad in (("collision", result.collided), ("joint limits", result.joint_limits_violated))
           if bad]
    box = (f", {result.acceleration_violation_steps} steps over the acceleration box"
           if result.acceleration_violation_steps else "")
    arrival = (f"arrived in {result.arrival_time:.2f} s" if result.arrived and result.arrival_time is not None
               else "not arrived")
    if result.contact_collided is not None and result.contact_min_distance is not None:
        box += (f", MuJoCo contacts: {'IN CONTACT' if result.contact_collided else 'none'} "
                f"(closest {result.contact_min_distance:+.3f} m)")
    return (f"{method}: {'FAILED (' + ', '.join(why) + ')' if why else 'safe'}, {arrival}, "
            f"min clearance {result.min_distance:.3f} m, cost {result.cost:.3f}, "
            f"{result.fallbacks} fallback steps, final distance {result.final_distance:.3f} m, "
            f"median solve {solve_ms(result)['median']:.2f} ms{box}")


def rollout_record(rollout: ArmRollout) -> dict:
    """rollout.json's content: the scenario, the start, and per method what the rollout did."""
    scenario = rollout.study.scenario
    methods = {}
    for method, r in rollout.results.items():
        methods[method] = {
            "success": r.success, "collided": r.collided, "joint_limits_violated": r.joint_limits_violated,
            "min_clearance_m": r.min_distance, "cost": r.cost, "final_distance_m": r.final_distance,
            "arrived": r.arrived, "reached": r.reached, "arrival_time_s": r.arrival_time,
            "fallback_steps": r.fallbacks, "acceleration_violation_steps": r.acceleration_violation_steps,
            "max_acceleration_excess_rad_s2": r.max_acceleration_excess, "solve_ms": solve_ms(r),
            "ee_path": [list(p) for p in r.ee_path], "closest_distances_m": list(r.closest_distances),
            "contact_collided": r.contact_collided, "contact_min_distance_m": r.contact_min_distance,
        }
    return {"scenario": scenario.to_dict(), "start": rollout.start.tolist(), "seed": rollout.seed,
            "start_braking_value": rollout.start_value, "start_clearance_m": rollout.start_clearance,
            "steps": scenario.task.steps, "time_step": scenario.task.time_step, "value": rollout.value,
            "plant": {"name": rollout.study.plant, "description": rollout.study.plant_description},
            "methods": methods}


def write_rollout(rollout: ArmRollout, out: Path) -> Path:
    """``out/rollout.json``, written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(out / "rollout.json", json.dumps(rollout_record(rollout), indent=1) + "\n")
