"""The arm's reach task: bring the end effector to a goal position and stop there, or time out.

The study (:mod:`svmpc.studies.arm_study`) runs the paper's fixed 1 s; a reach
task runs until it is done -- the end effector within ``arrival_radius`` of
the goal with every joint slower than ``arrival_speed`` -- or its ``timeout``.
To arrive at rest, the joint-velocity weight of the arm's goal cost is raised
near the goal by ``stop_weight`` exp(-d^2 / (2 stop_radius^2)), d the measured
end-effector distance, set between MPC steps (far away it is the study's
weight, so the approach is unchanged).  Outcomes are
:class:`~svmpc.tasks.task_run.TaskOutcome` lines: arrived (time), timed out
(distance left), or failed (a collision or a joint limit left).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Callable

import numpy as np

from svmpc.config.kuka_scenario import KukaScenario
from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.control.settings import MpcSettings
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.studies.arm_study import ArmPlant, TrialResult, initial_states
from svmpc.studies.arm_values import make_value_function
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa
from svmpc.tasks.task_run import ARRIVED, FAILED, TIMED_OUT, TaskOutcome, timeout_steps


@dataclass(frozen=True)
class ReachTask:
    """Where the end effector should stop (m), how close and how still counts as arrived, and the timeout."""

    goal: tuple[float, float, float]
    timeout: float = 10.0  # s
    arrival_radius: float = 0.05  # m (with the study's solver budget the arm creeps in over the last ~3 cm)
    arrival_speed: float = 0.05  # rad/s, every joint
    stop_weight: float = 0.5
    stop_radius: float = 0.1  # m
    terminal_weight: float = 1.0  # of the goal distance at the plan's last node (the study's: 1)

    def __post_init__(self) -> None:
        if len(self.goal) != 3 or not all(math.isfinite(g) for g in self.goal):
            raise ConfigError(f"reach goal: expected 3 finite numbers (m), got {self.goal!r}")
        timeout_steps(self.timeout, 0.01)  # validates the timeout
        for name in ("arrival_radius", "arrival_speed", "stop_radius"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"reach {name}: must be finite and > 0, got {value}")
        if not (math.isfinite(self.stop_weight) and self.stop_weight >= 0.0):
            raise ConfigError(f"reach stop_weight: must be finite and >= 0, got {self.stop_weight}")

    def velocity_weight(self, base: float, distance: float) -> float:
        """The joint-velocity weight at end-effector distance ``distance`` from the goal."""
        return base + self.stop_weight * math.exp(-distance * distance / (2.0 * self.stop_radius ** 2))


def run_reach(method: str, trial: int, x0: np.ndarray, scenario: KukaScenario, robot: KukaIiwa,
              value_function: SafetyValueFunction | None, settings: MpcSettings, reach: ReachTask,
              ) -> tuple[TrialResult, TaskOutcome]:
    """One method on the reach task from ``x0`` until arrived, failed or timed out."""
    controller = make_arm_controller(scenario, value_function, settings, robot)
    goal = np.array(reach.goal)
    base = ArmGoalTask(goal=reach.goal, terminal_weight=reach.terminal_weight)
    plant = ArmPlant(scenario, robot)
    dt = scenario.task.time_step
    q, v = x0[:NQ].copy(), x0[NQ:].copy()
    p = robot.ee_position(q)
    path = [tuple(float(c) for c in p)]
    cost, arrival = 0.0, None
    for k in range(timeout_steps(reach.timeout, dt)):
        distance = float(np.linalg.norm(p - goal))
        controller.set_task(replace(base, velocity_weight=reach.velocity_weight(base.velocity_weight, distance)))
        u, _ = controller.step(np.concatenate([q, v]))
        q, v = plant.step(q, v, u)
        p = robot.ee_position(q)
        path.append(tuple(float(c) for c in p))
        cost += dt * float(np.linalg.norm(p - goal))
        if plant.entered or plant.limits_bad:
            break
        if np.linalg.norm(p - goal) <= reach.arrival_radius and float(np.max(np.abs(v))) <= reach.arrival_speed:
            arrival = k + 1
            break
    final = float(np.linalg.norm(p - goal))
    result = plant.trial_result(method, trial, cost + final, final, controller, path)
    steps = len(path) - 1
    status = FAILED if not result.success else ARRIVED if arrival is not None else TIMED_OUT
    outcome = TaskOutcome(status=status, elapsed=steps * dt, arrival_time=None if arrival is None else arrival * dt,
                          remaining_distance=final, final_speed=None,
                          failure_step=steps if status == FAILED else None)
    return result, outcome


def run_reach_study(scenario: KukaScenario, reach: ReachTask, trials: int | None = None, value: str = "braking",
                    progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """The baseline and SV-MPC (``value``) on the reach task from the study's initial states."""
    robot = KukaIiwa(scenario.arm.tool_offset)
    settings = arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking_value_function(scenario, robot), trials)
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None}
    if value != "none":
        methods[f"sv-mpc-{value}"] = make_value_function(value, scenario, robot)
    rows: dict[str, list[dict[str, Any]]] = {}
    for method, vf in methods.items():
        rows[method] = []
        for i, x0 in enumerate(x0s):
            result, outcome = run_reach(method, i, x0, scenario, robot, vf, settings, reach)
            rows[method].append({"trial": i, "summary": outcome.summary(), **outcome.to_dict(),
                                 "collided": result.collided,
                                 "joint_limits_violated": result.joint_limits_violated,
                                 "min_distance": result.min_distance, "fallbacks": result.fallbacks})
            if progress is not None:
                progress(method, i + 1, len(x0s))
    totals = {m: {"trials": len(r), "arrived": sum(x["status"] == ARRIVED for x in r),
                  "timed_out": sum(x["status"] == TIMED_OUT for x in r),
                  "failed": sum(x["status"] == FAILED for x in r)} for m, r in rows.items()}
    return {"reach": asdict(reach), "scenario": scenario.to_dict(), "initial_states": x0s.tolist(),
            "totals": totals, "rollouts": rows}
