"""An arm task on any arm scenario: the end effector through its waypoints to the goal, stopping there.

The study (:mod:`svmpc.studies.arm_study`) runs a fixed horizon; a task runs
until it is done -- the goal the active target, the end effector within
``arrival_radius`` of it with every joint slower than ``arrival_speed`` --, its
``timeout`` has passed since the task was applied, or the arm fails (a sphere
in an obstacle, a joint range or speed limit left).  To arrive at rest the
joint-velocity weight of the goal cost rises near the goal by ``stop``
exp(-d^2 / (2 STOP_RADIUS^2)), d the measured end-effector distance, set
between MPC steps (far away it is the study's weight, so the approach is
unchanged).  The plant is the study's :class:`~svmpc.studies.arm_trial.ArmPlant`.

The task is given (``svmpc run --scenario ARM --goal``/``--task``: applied at
step 0) or comes from a planner in the background
(:mod:`svmpc.studies.arm_planner_run`: a *hold* task until its first valid
reply).  Targets are checked against :func:`arm_workspace`: outside every
obstacle and within the arm's reach ball (:meth:`FixedBaseArm.reach_sphere`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from svmpc.config.limits import MAX_SIMULATION_STEPS
from svmpc.control.arm_controllers import make_arm_controller
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.control.settings import MpcSettings
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.arm_arrival import STOP_RADIUS, stop_velocity_weight  # noqa: F401 (STOP_RADIUS: re-exported)
from svmpc.studies.arm_trial import ArmPlant, TrialResult
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.tasks.arm_task_holder import ArmTaskHolder
from svmpc.tasks.arm_task_spec import ArmTarget, ArmTaskSpec, ArmWorkspace, hold_arm_task
from svmpc.tasks.background_planner import ACCEPTED, BackgroundPlanner
from svmpc.tasks.loop_clock import LoopClock
from svmpc.tasks.task_run import ARRIVED, FAILED, NO_TASK, TIMED_OUT, TaskOutcome, timeout_steps



def arm_goal_cost(spec: ArmTaskSpec, target: ArmTarget, distance: float, final: bool) -> ArmGoalTask:
    """The arm MPC's task for ``target``: the study's cost, braking near the goal (the task's stop weight)."""
    base = ArmGoalTask(goal=target.position, terminal_weight=spec.weights.terminal)
    if not final or not math.isfinite(distance):
        return base
    return replace(base, velocity_weight=stop_velocity_weight(base.velocity_weight, spec.weights.stop, distance))


def inside_obstacle(scenario: ArmScenario, point: tuple[float, float, float]) -> bool:
    """Whether ``point`` lies in (or on) one of the scenario's obstacles."""
    row = np.asarray(point, dtype=float).reshape(1, 3)
    return any(float(shape.signed_distance(row)[0]) <= 0.0 for shape in scenario.obstacles)


def arm_workspace(scenario: ArmScenario, robot: FixedBaseArm) -> ArmWorkspace:
    """Where the scenario's arm tasks may point: outside every obstacle, within the arm's reach ball."""
    center, radius = robot.reach_sphere()
    return ArmWorkspace(lambda p: inside_obstacle(scenario, p), center, radius)


@dataclass(frozen=True)
class ArmTaskRollout:
    """One method on a task: the rollout, its outcome, the planner's requests (none for a given task) and
    each step's wall time (s)."""

    result: TrialResult
    outcome: TaskOutcome
    requests: tuple[dict, ...] = ()
    step_wall_s: tuple[float, ...] = ()
    extras: dict = field(default_factory=dict)


def run_arm_task(method: str, scenario: ArmScenario, robot: FixedBaseArm,
                 value_function: SafetyValueFunction | None, settings: MpcSettings, initial_state: np.ndarray,
                 task: ArmTaskSpec | None = None, background: BackgroundPlanner | None = None,
                 command: str = "", timeout: float | None = None, realtime: bool = False,
                 max_steps: int = MAX_SIMULATION_STEPS, trial: int = 0) -> ArmTaskRollout:
    """One method on ``task`` (applied at step 0) or on the task ``background`` plans for ``command``.

    ``timeout`` (s) overrides the task's; ``realtime`` paces the loop at the MPC period (a planner
    thinks in wall time)."""
    if (task is None) == (background is None):
        raise ValueError("give either a task or a background planner")
    n = robot.nq
    dt = scenario.task.time_step
    controller = make_arm_controller(scenario, value_function, settings, robot)
    plant = ArmPlant(scenario, robot)
    p = robot.ee_position(initial_state[:n])
    holder = ArmTaskHolder(controller, task if task is not None else hold_arm_task(p), arm_goal_cost)
    clock = LoopClock(dt, realtime)
    path = [tuple(float(c) for c in p)]
    run = {"applied": 0 if task is not None else None, "status": None, "arrival": None, "cost": 0.0,
           "x": np.array(initial_state, dtype=float),
           "limit": timeout_steps(holder.spec.timeout if timeout is None else timeout, dt) if task is not None else 0}

    def before_step(k: int, x: np.ndarray, _controller: Any) -> None:
        clock.tick(k)
        if background is not None:
            if k == 0:
                background.submit(command, 0)
            for request in background.apply(holder, k):
                if request.status == ACCEPTED:
                    run["applied"] = k
                    run["limit"] = timeout_steps(holder.spec.timeout if timeout is None else timeout, dt)
        holder.update(k, robot.ee_position(x[:n]))

    def after_step(done: int, x: np.ndarray, _controller: Any) -> None:
        run["x"] = x
        p_now = robot.ee_position(x[:n])
        path.append(tuple(float(c) for c in p_now))
        distance = float(np.linalg.norm(p_now - np.array(holder.spec.goal.position)))
        run["cost"] += dt * distance
        applied = run["applied"]
        if plant.entered or plant.limits_bad:
            run["status"] = FAILED
        elif applied is not None:
            spec = holder.spec
            if (holder.on_final_target and distance <= spec.arrival_radius
                    and float(np.max(np.abs(x[n:]))) <= spec.arrival_speed):
                run["status"], run["arrival"] = ARRIVED, done
            elif done - applied >= run["limit"]:
                run["status"] = TIMED_OUT
        elif background is not None and background.pending == 0 and background.requests:
            run["status"] = NO_TASK

    try:
        run_closed_loop(controller, plant.closed_loop_plant(), initial_state, max_steps, stop_on_failure=False,
                        before_step=before_step, after_step=after_step,
                        stop_when=lambda _k, _x: run["status"] is not None)
    finally:
        if background is not None:
            background.close()
    status, arrival, cost, applied, v = run["status"], run["arrival"], run["cost"], run["applied"], run["x"][n:]
    steps = len(path) - 1
    goal = np.array(holder.spec.goal.position)
    final = float(np.linalg.norm(np.array(path[-1]) - goal))
    result = plant.trial_result(method, trial, cost + final, final, controller, path)
    status = status or TIMED_OUT
    outcome = TaskOutcome(status=status, elapsed=steps * dt, arrival_time=None if arrival is None else arrival * dt,
                          remaining_distance=final, final_speed=None,
                          failure_step=steps if status == FAILED else None)
    extras: dict[str, Any] = {"task_applied_step": applied, "task": holder.spec.to_dict(),
                              "final_joint_speed_rad_s": float(np.max(np.abs(v))),
                              "targets": [list(t.position) for t in holder.spec.route]}
    requests: tuple[dict, ...] = ()
    if background is not None:
        requests = tuple(r.to_dict() for r in background.requests)
        extras.update(accepted=background.accepted_count, rejected=background.rejected_count)
    return ArmTaskRollout(result, outcome, requests, tuple(clock.walls), extras)
