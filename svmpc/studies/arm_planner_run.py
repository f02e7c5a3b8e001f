"""A command through a language-model planner on the arm, SV-MPC and the baseline, while the arm moves.

The arm starts at once with a *hold* task (bring the end effector to rest where
it is: the study's initial states move fast towards the cylinder); the
command goes to the planner at step 0 in a background thread
(:class:`~svmpc.tasks.BackgroundPlanner`), and the model's
:class:`~svmpc.tasks.arm_task_spec.ArmTaskSpec` replaces the hold task at the
first step after its reply (:class:`~svmpc.tasks.arm_task_holder.ArmTaskHolder`).
Near the goal the joint-velocity weight rises by the task's ``stop`` weight
(the reach task's profile, :class:`~svmpc.studies.kuka_reach.ReachTask`), so
the arm arrives at rest.  The rollout ends when the task is done (the goal
the active target, within ``arrival_radius``, every joint slower than
``arrival_speed``), when the task's timeout has passed since it was
applied, on a failure (the cylinder entered or a joint limit left), or --
no request having produced a valid task -- with status ``no task``.  As on
the planar path (:mod:`svmpc.studies.planner_rollouts`) the first method
asks the live client and the others get its replies replayed with the same
latency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from svmpc.config.kuka_scenario import ARM_SHOULDER, KukaScenario
from svmpc.config.limits import MAX_SIMULATION_STEPS
from svmpc.control.arm_controllers import make_arm_controller
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.control.settings import MpcSettings
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.studies.kuka_reach import ReachTask
from svmpc.studies.arm_study import ArmPlant, TrialResult
from svmpc.studies.planner_rollouts import RecordingClient, ReplayClient
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa
from svmpc.tasks.arm_language_model_planner import ArmLanguageModelPlanner
from svmpc.tasks.arm_task_holder import ArmTaskHolder
from svmpc.tasks.arm_task_spec import ArmTarget, ArmTaskSpec, ArmWorkspace, hold_arm_task
from svmpc.tasks.background_planner import ACCEPTED, BackgroundPlanner
from svmpc.tasks.loop_clock import LoopClock
from svmpc.tasks.task_run import ARRIVED, FAILED, NO_TASK, TIMED_OUT, TaskOutcome, timeout_steps


@dataclass(frozen=True)
class ArmLiveRollout:
    """The arm rollout, its outcome, every planner request and each step's wall time (s)."""

    result: TrialResult
    outcome: TaskOutcome
    requests: tuple[dict, ...]
    step_wall_s: tuple[float, ...]
    extras: dict = field(default_factory=dict)


def arm_workspace(scenario: KukaScenario) -> ArmWorkspace:
    """Where the scenario's arm tasks may point: outside the cylinder, within the reach sphere."""
    return ArmWorkspace(scenario.inside_cylinder, ARM_SHOULDER, scenario.reach_radius())


def obstacle_words(scenario: KukaScenario) -> str:
    """The scenario's obstacle in one sentence of the prompt."""
    c = scenario.cylinder
    return (f"A vertical cylinder (a post) stands at x = {c.center[0]:g} m, y = {c.center[1]:g} m, radius "
            f"{c.radius:g} m, from z = {c.z_min:g} to {c.z_max:g} m; the hand never enters it.")


def arm_goal_cost(spec: ArmTaskSpec, target: ArmTarget, distance: float, final: bool) -> ArmGoalTask:
    """The arm MPC's task for ``target``: the study's cost, braking near the goal (stop weight)."""
    base = ArmGoalTask(goal=target.position, terminal_weight=spec.weights.terminal)
    if not final or not math.isfinite(distance):
        return base
    profile = ReachTask(goal=target.position, stop_weight=spec.weights.stop, terminal_weight=spec.weights.terminal)
    return replace(base, velocity_weight=profile.velocity_weight(base.velocity_weight, distance))


def run_arm_live_task(method: str, scenario: KukaScenario, robot: KukaIiwa,
                      value_function: SafetyValueFunction | None, settings: MpcSettings,
                      background: BackgroundPlanner, command: str, initial_state: np.ndarray,
                      timeout: float | None = None, realtime: bool = True,
                      max_steps: int = MAX_SIMULATION_STEPS) -> ArmLiveRollout:
    """One method with its task from ``background`` (module docstring); ``timeout`` overrides the task's."""
    dt = scenario.task.time_step
    controller = make_arm_controller(scenario, value_function, settings, robot)
    plant = ArmPlant(scenario, robot)
    q, v = initial_state[:NQ].copy(), initial_state[NQ:].copy()
    p = robot.ee_position(q)
    holder = ArmTaskHolder(controller, hold_arm_task(p), arm_goal_cost)
    clock = LoopClock(dt, realtime)
    path = [tuple(float(c) for c in p)]
    applied: int | None = None
    limit = 0
    status, arrival, cost = None, None, 0.0
    try:
        for k in range(max_steps):
            clock.tick(k)
            if k == 0:
                background.submit(command, 0)
            for request in background.apply(holder, k):
                if request.status == ACCEPTED:
                    applied = k
                    limit = timeout_steps(holder.spec.timeout if timeout is None else timeout, dt)
            holder.update(k, p)
            u, _ = controller.step(np.concatenate([q, v]))
            q, v = plant.step(q, v, u)
            p = robot.ee_position(q)
            path.append(tuple(float(c) for c in p))
            distance = float(np.linalg.norm(p - np.array(holder.spec.goal.position)))
            cost += dt * distance
            if plant.entered or plant.limits_bad:
                status = FAILED
                break
            if applied is not None:
                spec = holder.spec
                if (holder.on_final_target and distance <= spec.arrival_radius
                        and float(np.max(np.abs(v))) <= spec.arrival_speed):
                    status, arrival = ARRIVED, k + 1
                    break
                if k + 1 - applied >= limit:
                    status = TIMED_OUT
                    break
            elif background.pending == 0 and background.requests:
                status = NO_TASK
                break
    finally:
        background.close()
    steps = len(path) - 1
    goal = np.array(holder.spec.goal.position)
    final = float(np.linalg.norm(np.array(path[-1]) - goal))
    result = plant.trial_result(method, 0, cost + final, final, controller, path)
    status = status or TIMED_OUT
    outcome = TaskOutcome(status=status, elapsed=steps * dt, arrival_time=None if arrival is None else arrival * dt,
                          remaining_distance=final, final_speed=None,
                          failure_step=steps if status == FAILED else None)
    return ArmLiveRollout(result, outcome, tuple(r.to_dict() for r in background.requests), tuple(clock.walls),
                          {"accepted": background.accepted_count, "rejected": background.rejected_count,
                           "task_applied_step": applied, "task": holder.spec.to_dict(),
                           "targets": [list(t.position) for t in holder.spec.route]})


def run_arm_planner_rollouts(scenario: KukaScenario, robot: KukaIiwa,
                             methods: dict[str, SafetyValueFunction | None], settings: MpcSettings,
                             client: Callable[[str], str], command: str, initial_state: np.ndarray,
                             deadline: float, timeout: float | None = None, notes: str = "",
                             realtime: bool = True) -> dict[str, ArmLiveRollout]:
    """Each method (name -> value function, None: the baseline) on the command; the first asks ``client``."""
    recording = RecordingClient(client)
    places, workspace = scenario.place_positions(), arm_workspace(scenario)
    runs: dict[str, ArmLiveRollout] = {}
    for index, (name, value_function) in enumerate(methods.items()):
        source: Any = recording if index == 0 else ReplayClient(recording.log, 2.0 * deadline)
        planner = ArmLanguageModelPlanner(source, places, workspace, notes)
        runs[name] = run_arm_live_task(name, scenario, robot, value_function, settings,
                                       BackgroundPlanner(planner, deadline), command, initial_state, timeout,
                                       realtime)
    return runs
