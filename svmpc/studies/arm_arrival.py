"""Arrival of an arm at its goal: the stop weight that brings it to rest there, and the check.

A trial of the arm study (and an arm task, :mod:`svmpc.studies.arm_task_run`) ends when the arm
*arrives*: the end effector within the scenario's ``arrival_radius`` of the goal with every joint
slower than ``arrival_speed`` (:meth:`~svmpc.config.arm_task.ArmTaskConfig.arrived`), measured at a
control instant; or when its timeout (the task's ``duration``) has passed.  To arrive at rest the
joint-velocity weight of the goal cost rises near the goal by ``stop`` exp(-d^2 / (2 STOP_RADIUS^2)),
d the measured end-effector distance, set between MPC steps; far away it is the study's weight, so
the approach is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from svmpc.config.arm_task import ArmTaskConfig
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.tasks.arm_task_spec import DEFAULT_STOP_WEIGHT

STOP_RADIUS = 0.1  # m: the width of the stop weight's bump about the goal


def stop_velocity_weight(base: float, stop: float, distance: float) -> float:
    """The joint-velocity weight at end-effector distance ``distance`` (m) from the goal."""
    return base + stop * math.exp(-distance * distance / (2.0 * STOP_RADIUS ** 2))


class ArrivalWatch:
    """Drives a study trial to arrival: the stop weight before each step, the arrival check after it.

    ``before_step(k, x, controller)`` and ``stop_when(k, x)`` are the closed loop's hooks
    (:func:`~svmpc.simulation.closed_loop.run_closed_loop`); ``arrival_step`` is the step count at
    arrival (None: not arrived)."""

    def __init__(self, task: ArmTaskConfig, ee_position, nq: int, stop: float = DEFAULT_STOP_WEIGHT,
                 goal_task: ArmGoalTask | None = None):
        self.task, self.ee_position, self.nq, self.stop = task, ee_position, nq, float(stop)
        self.goal = np.array(task.goal, dtype=float)
        self.base = goal_task if goal_task is not None else ArmGoalTask(goal=task.goal)
        self.arrival_step: int | None = None

    def distance(self, x: np.ndarray) -> float:
        """The end effector's distance to the goal at state ``x`` (m)."""
        return float(np.linalg.norm(self.ee_position(np.asarray(x[: self.nq], dtype=float)) - self.goal))

    def before_step(self, _k: int, x: np.ndarray, controller) -> None:
        """Set the goal cost's joint-velocity weight for the measured distance."""
        weight = stop_velocity_weight(self.base.velocity_weight, self.stop, self.distance(x))
        controller.set_task(replace(self.base, velocity_weight=weight))

    def stop_when(self, k: int, x: np.ndarray) -> bool:
        """After step ``k``: True (and ``arrival_step = k``) when the arm has arrived."""
        if self.task.arrived(self.distance(x), np.asarray(x[self.nq:], dtype=float)):
            self.arrival_step = k
            return True
        return False
