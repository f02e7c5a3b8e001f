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
from svmpc.tasks.task_holder import TaskEvent, TaskEventLog, TaskSettable

ArmCost = Callable[[ArmTaskSpec, ArmTarget, float, bool], Any]


class ArmTaskHolder(TaskEventLog):
    """Keeps the last valid arm task and pushes its active target's cost to the controller."""

    def __init__(self, controller: TaskSettable, initial: ArmTaskSpec, cost_of: ArmCost):
        """``cost_of(spec, target, distance, final)``: the controller's task for the active target at
        end-effector distance ``distance`` (m); ``final`` when the target is the goal."""
        self.controller = controller
        self._cost_of = cost_of
        self.events: list[TaskEvent] = []
        self._spec = initial
        self._index = 0
        self._step = 0
        self._distance = math.inf
        self._apply()

    @property
    def spec(self) -> ArmTaskSpec:
        """The task in force."""
        return self._spec

    @property
    def active_target(self) -> ArmTarget:
        return self._spec.route[self._index]

    @property
    def on_final_target(self) -> bool:
        """True once every waypoint is passed."""
        return self._index == len(self._spec.route) - 1

    def offer(self, spec: Any, step: int | None = None) -> bool:
        """Make ``spec`` the task if it is an ArmTaskSpec the cost accepts (True), else count a rejection."""
        self._step = self._step if step is None else step
        if not isinstance(spec, ArmTaskSpec):
            return self._reject(f"not an ArmTaskSpec: {type(spec).__name__}")
        try:
            self._cost_of(spec, spec.route[0], math.inf, len(spec.route) == 1)
        except Exception as exc:  # noqa: BLE001 - any refusal keeps the last valid task
            return self._reject(f"{type(exc).__name__}: {exc}")
        self._spec, self._index, self._distance = spec, 0, math.inf
        self._apply()
        self.events.append(TaskEvent(self._step, True, spec.describe()))
        return True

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

