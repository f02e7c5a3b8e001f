"""The controller-side holder of the active task: validation gate, waypoints, rejections.

The holder is the only path from a planner to the MPC.  It accepts a new task
only if it is a valid :class:`TaskSpec` (a planner's exception or malformed
reply is counted as a rejection and the last valid task stays active), and it
swaps the MPC's cost with :meth:`MpcController.set_task` between two steps.
It advances through the route's waypoints when the car gets within
``waypoint_radius`` of the active one.  It never touches the constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from svmpc.tasks.planner import TaskPlanner
from svmpc.tasks.task_cost_mapping import task_cost
from svmpc.tasks.task_spec import TaskSpec


class TaskSettable(Protocol):
    """What the holder needs from a controller (e.g. :class:`svmpc.control.MpcController`)."""

    def set_task(self, task: Any) -> None: ...


@dataclass(frozen=True)
class TaskEvent:
    """One offer to the holder: accepted or rejected, and why."""

    step: int
    accepted: bool
    detail: str


class RouteTaskHolder:
    """The part every task holder shares: the last valid task, its active target, the offer gate, and the
    offers it has seen (accepted and rejected counts, rejections decided elsewhere).

    A subclass names its task type (``spec_type``, ``spec_name`` for messages) and defines
    :meth:`_probe` (the controller-side cost must accept an offered task) and :meth:`_apply`
    (push the active target's cost to the controller).
    """

    spec_type: type = object
    spec_name = "a task"

    def __init__(self, controller: TaskSettable, initial: Any, cost_of: Callable[..., Any]):
        self.controller = controller
        self._cost_of = cost_of
        self.events: list[TaskEvent] = []
        self._spec = initial
        self._index = 0
        self._step = 0
        self._apply()

    @property
    def accepted_count(self) -> int:
        return sum(1 for e in self.events if e.accepted)

    @property
    def rejected_count(self) -> int:
        return sum(1 for e in self.events if not e.accepted)

    def reject(self, reason: str, step: int | None = None) -> bool:
        """Count a rejection decided elsewhere (a planner request that timed out, a bad reply); False."""
        self._step = self._step if step is None else step
        return self._reject(str(reason))

    def _reject(self, detail: str) -> bool:
        self.events.append(TaskEvent(self._step, False, " ".join(detail.split())[:300]))
        return False

    @property
    def spec(self) -> Any:
        """The task in force (the last valid one offered)."""
        return self._spec

    @property
    def active_target(self) -> Any:
        return self._spec.route[self._index]

    @property
    def on_final_target(self) -> bool:
        """True once every waypoint is passed and the goal is the active target."""
        return self._index == len(self._spec.route) - 1

    def offer(self, spec: Any, step: int | None = None) -> bool:
        """Make ``spec`` the task if it is of this holder's type and the cost accepts it (True), else
        count a rejection (False)."""
        self._step = self._step if step is None else step
        if not isinstance(spec, self.spec_type):
            return self._reject(f"not {self.spec_name}: {type(spec).__name__}")
        try:
            self._probe(spec)  # the controller-side cost must accept it too
        except Exception as exc:  # noqa: BLE001 - any refusal keeps the last valid task
            return self._reject(f"{type(exc).__name__}: {exc}")
        self._spec, self._index = spec, 0
        self._accepted()
        self._apply()
        self.events.append(TaskEvent(self._step, True, spec.describe()))
        return True

    def _probe(self, spec: Any) -> None:
        """Raise if the controller-side cost refuses ``spec``."""

    def _accepted(self) -> None:
        """Reset what depends on the previous task (called when an offer is accepted)."""

    def _apply(self) -> None:
        raise NotImplementedError


class TaskHolder(RouteTaskHolder):
    """Keeps the last valid task, pushes its active target's cost to the controller."""

    spec_type = TaskSpec
    spec_name = "a TaskSpec"

    def __init__(self, controller: TaskSettable, initial: TaskSpec,
                 in_sight: Callable[[tuple[float, float], tuple[float, float]], bool] | None = None,
                 position_axes: tuple[int, int] = (0, 1)):
        """``in_sight(position, point)`` (e.g. :meth:`RoutePlanner.in_sight`) lets the holder pass a planned
        route point as soon as the next target is in sight; :func:`~svmpc.tasks.task_cost` maps the active
        target to the controller's cost."""
        self._in_sight = in_sight
        self._axes = tuple(position_axes)
        super().__init__(controller, initial, task_cost)

    def _probe(self, spec: TaskSpec) -> None:
        self._cost_of(spec, spec.route[0])

    def offer_command(self, planner: TaskPlanner, command: str, step: int | None = None) -> bool:
        """Ask ``planner`` for the task of ``command``; any failure is a counted rejection."""
        self._step = self._step if step is None else step
        try:
            spec = planner.plan(command)
        except Exception as exc:  # noqa: BLE001 - the planner is untrusted
            return self._reject(f"{type(exc).__name__}: {exc}")
        return self.offer(spec)

    # -- per step ------------------------------------------------------------------------
    def update(self, step: int, state: np.ndarray) -> None:
        """Advance past reached waypoints (call before each MPC step)."""
        self._step = step
        route = self._spec.route
        start = self._index
        here = (float(state[self._axes[0]]), float(state[self._axes[1]]))
        while self._index < len(route) - 1:
            target = route[self._index]
            reached = math.dist(here, target.position) <= self._spec.waypoint_radius
            passed = (target.planned and self._in_sight is not None
                      and self._in_sight(here, route[self._index + 1].position))
            if not (reached or passed):
                break
            self._index += 1
        if self._index != start:
            self._apply()

    def before_step(self, step: int, state: np.ndarray, controller: Any = None) -> None:
        """Hook for :func:`svmpc.simulation.closed_loop.run_closed_loop` (``before_step=holder.before_step``)."""
        self.update(step, state)

    def remaining_task(self) -> TaskSpec:
        """The task still to do: the named targets from the active one on (planned route points dropped)."""
        ahead = self._spec.route[self._index:]
        waypoints = tuple(t for t in ahead[:-1] if not t.planned)
        return self._spec.with_route(waypoints, ahead[-1])

    def follow(self, spec: TaskSpec) -> None:
        """Pursue ``spec`` from its first target: the same task re-routed (not an offer; no event)."""
        if not isinstance(spec, TaskSpec):
            raise TypeError(f"follow() needs a TaskSpec, got {type(spec).__name__}")
        self._spec, self._index = spec, 0
        self._apply()

    # -- internals -----------------------------------------------------------------------
    def _apply(self) -> None:
        self.controller.set_task(self._cost_of(self._spec, self.active_target, final=self.on_final_target))

