"""Arrival of an arm at its goal: the stop weight that brings it to rest there, and the check.

A trial of the arm study (and an arm task, :mod:`svmpc.studies.arm_task_run`) ends when the arm
*arrives*: the end effector within the scenario's ``arrival_radius`` of the goal with every joint
slower than ``arrival_speed`` (:meth:`~svmpc.config.arm_task.ArmTaskConfig.arrived`), measured at a
control instant; or when its timeout (the task's ``duration``) has passed.  To arrive at rest the
joint-velocity weight of the goal cost rises near the goal by ``stop`` exp(-d^2 / (2 STOP_RADIUS^2)),
d the measured end-effector distance, set between MPC steps; far away it is the study's weight, so
the approach is unchanged.

The way there (:func:`trial_route`): the goal cost alone presses an arm whose straight way is
blocked against the obstacle, a local minimum of the end-effector distance (docs/arms.md, "Where
SV-MPC stalled").  So each trial first finds a witness of the goal, a rest configuration q* at it in
the braking set (:func:`~svmpc.safety.arm_goal_reach.goal_witness`), and a joint route from the
start to q* that keeps the spheres clear of the obstacles
(:func:`~svmpc.tasks.arm_joint_route.plan_joint_route`); the cost then pulls the arm along that
route -- the end-effector goal is the carrot configuration's end effector and ``ROUTE_WEIGHT``
||q - carrot||^2 pulls the joints -- until the carrot is q*, then at the goal.  Only the cost
changes: the rows and the braking certificate are the same, for every method of the study.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from svmpc.config.arm_task import ArmTaskConfig
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.safety.arm_goal_reach import GoalReach, goal_witness
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.tasks.arm_joint_route import DEFAULT_CLEARANCE, JointRoutePursuit, plan_joint_route
from svmpc.tasks.arm_task_spec import DEFAULT_STOP_WEIGHT

STOP_RADIUS = 0.1  # m: the width of the stop weight's bump about the goal
# The joint pull towards the route's carrot, per rad^2 (the goal cost is 1 per m).  At 10 the pull asked for
# accelerations on the box's bound, CSQP's 50 QP iterations left plans over it by more than the 5e-3
# tolerance, and SV-MPC fell back at rest until the timeout in 2 of 20 Panda trials (docs/arms.md, "Where
# SV-MPC stalled"); at 3 the same trials arrive.
ROUTE_WEIGHT = 3.0
# rad: the route keeps this far inside the joint ranges.  A rest near a joint limit has a small braking value
# (its stop margin), and SV-MPC's terminal row V_b >= margin can leave no plan there: the arm then brakes
# and holds on the safe policy.
ROUTE_JOINT_MARGIN = 0.1
# CSQP's QP iterations on the step after a rejected plan (the study's budget is 50).  With 50, a plan from a
# state at rest could miss a light wrist joint's acceleration rows by ~0.03 rad/s^2 (the rows are scaled by
# diag M(q), the check is not), be rejected, and the next warm start be that plan again: SV-MPC held still on
# its safe policy until the timeout in 3 of 20 whole-arm iiwa trials (docs/arms.md, "Where SV-MPC stalled").
RETRY_QP_ITERATIONS = 200


def stop_velocity_weight(base: float, stop: float, distance: float) -> float:
    """The joint-velocity weight at end-effector distance ``distance`` (m) from the goal."""
    return base + stop * math.exp(-distance * distance / (2.0 * STOP_RADIUS ** 2))


class ArrivalWatch:
    """Drives a study trial to arrival: the stop weight before each step, the arrival check after it.

    ``before_step(k, x, controller)`` and ``stop_when(k, x)`` are the closed loop's hooks
    (:func:`~svmpc.simulation.closed_loop.run_closed_loop`); ``arrival_step`` is the step count at
    arrival (None: not arrived)."""

    def __init__(self, task: ArmTaskConfig, ee_position, nq: int, stop: float = DEFAULT_STOP_WEIGHT,
                 goal_task: ArmGoalTask | None = None, route: JointRoutePursuit | None = None,
                 route_weight: float = ROUTE_WEIGHT):
        self.task, self.ee_position, self.nq, self.stop = task, ee_position, nq, float(stop)
        self.goal = np.array(task.goal, dtype=float)
        self.base = goal_task if goal_task is not None else ArmGoalTask(goal=task.goal)
        self.route, self.route_weight = route, float(route_weight)
        self.arrival_step: int | None = None

    def distance(self, x: np.ndarray) -> float:
        """The end effector's distance to the goal at state ``x`` (m)."""
        return float(np.linalg.norm(self.ee_position(np.asarray(x[: self.nq], dtype=float)) - self.goal))

    def before_step(self, _k: int, x: np.ndarray, controller) -> None:
        """Set the goal cost's joint-velocity weight for the measured distance, and the QP budget: a retry's
        (``RETRY_QP_ITERATIONS``) after a rejected plan, else the settings'."""
        solver, records = getattr(controller, "solver", None), getattr(controller, "records", None)
        if solver is not None and records is not None:
            retry = bool(records) and records[-1].used_fallback
            solver.max_qp_iters = (max(RETRY_QP_ITERATIONS, controller.settings.max_qp_iterations) if retry
                                   else controller.settings.max_qp_iterations)
        weight = stop_velocity_weight(self.base.velocity_weight, self.stop, self.distance(x))
        task = replace(self.base, velocity_weight=weight)
        if self.route is not None:
            q = np.asarray(x[: self.nq], dtype=float)
            carrot = self.route.carrot(q)
            goal = self.base.goal if self.route.at_end(q) else tuple(float(c) for c in self.ee_position(carrot))
            task = replace(task, goal=goal, posture=tuple(float(c) for c in carrot), posture_weight=self.route_weight)
        controller.set_task(task)

    def stop_when(self, k: int, x: np.ndarray) -> bool:
        """After step ``k``: True (and ``arrival_step = k``) when the arm has arrived."""
        if self.task.arrived(self.distance(x), np.asarray(x[self.nq:], dtype=float)):
            self.arrival_step = k
            return True
        return False


def trial_route(task: ArmTaskConfig, robot: FixedBaseArm, collision: ArmCollision, braking: SafetyValueFunction,
                start: np.ndarray, level: float, clearance: float = DEFAULT_CLEARANCE,
                seed: int = 0) -> tuple[GoalReach, JointRoutePursuit | None]:
    """The goal's witness from ``start`` (a configuration) and the joint route to it (None: no witness,
    or no route found; the cost is then the plain goal distance)."""
    reach = goal_witness(robot, braking, task.goal, task.arrival_radius, level, start, seed=seed,
                         preferred_level=clearance)
    if not reach.reachable or reach.configuration is None:
        return reach, None

    lower, upper = robot.q_lower + ROUTE_JOINT_MARGIN, robot.q_upper - ROUTE_JOINT_MARGIN

    def free(configurations: np.ndarray) -> np.ndarray:
        inside = np.all((configurations >= lower) & (configurations <= upper), axis=1)
        return inside & (collision.pair_distances_along(configurations).min(axis=(1, 2)) >= clearance)

    def collision_free(configurations: np.ndarray) -> np.ndarray:  # the segment from an end inside the clearance
        inside = np.all((configurations >= robot.q_lower) & (configurations <= robot.q_upper), axis=1)
        return inside & (collision.pair_distances_along(configurations).min(axis=(1, 2)) >= 0.0)

    route = plan_joint_route(free, np.asarray(start, dtype=float), np.array(reach.configuration), lower, upper,
                             seed=seed, end_free=collision_free)
    return reach, None if route is None else JointRoutePursuit(route)
