"""The controller-side holder of the arm's task: the gate, the waypoints, the cost pushed between steps.

The arm counterpart of :class:`~svmpc.tasks.TaskHolder`.  It accepts only an
:class:`~svmpc.tasks.arm_task_spec.ArmTaskSpec` that the controller-side cost
accepts too (anything else is a counted rejection and the last valid task
stays); before every step (:meth:`ArmTaskHolder.update`) it passes reached
waypoints and pushes ``cost_of(spec, target, distance, final)`` to the
controller -- the distance lets the cost brake near the goal.  It never
touches the constraints.  Its ``offer``/``reject``/``events`` are what
:class:`~svmpc.tasks.BackgroundPlanner` needs.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from svmpc.tasks.arm_task_spec import ArmTarget, ArmTaskSpec
from svmpc.tasks.task_holder import RouteTaskHolder, TaskSettable

ArmCost = Callable[[ArmTaskSpec, ArmTarget, float, bool], Any]


class ArmTaskHolder(RouteTaskHolder):
    """Keeps the last valid arm task and pushes its active target's cost to the controller."""

    spec_type = ArmTaskSpec
    spec_name = "an ArmTaskSpec"

    def __init__(self, controller: TaskSettable, initial: ArmTaskSpec, cost_of: ArmCost):
        """``cost_of(spec, target, distance, final)``: the controller's task for the active target at
        end-effector distance ``distance`` (m); ``final`` when the target is the goal."""
        self._distance = math.inf
        super().__init__(controller, initial, cost_of)

    def _probe(self, spec: ArmTaskSpec) -> None:
        self._cost_of(spec, spec.route[0], math.inf, len(spec.route) == 1)

    def _accepted(self) -> None:
        self._distance = math.inf

    def update(self, step: int, position: Sequence[float]) -> float:
        """Pass reached waypoints and push the cost for the end effector at ``position``; its distance (m)."""
        self._step = step
        here = tuple(float(c) for c in position)
        while not self.on_final_target and math.dist(here, self.active_target.position) <= self._spec.waypoint_radius:
            self._index += 1
        self._distance = math.dist(here, self.active_target.position)
        self._apply()
        return self._distance

    def _apply(self) -> None:
        self.controller.set_task(self._cost_of(self._spec, self.active_target, self._distance, self.on_final_target))

