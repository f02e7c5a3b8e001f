"""Run a task until it is done or times out, and say how it ended.

A task rollout is not the paper study's fixed 2 s: it runs until the task is
*done* (every target reached, and the robot at rest at the goal when the task
stops there) or until its ``timeout``.  :func:`run_until_done` is that loop for
any controller, plant and done-predicate (the arm uses it too);
:func:`run_planar_task` is the planar task of a :class:`TaskSpec` through a
:class:`TaskHolder`, and :class:`TaskOutcome` its one-line summary: arrived
(after how long), timed out (how far from the goal), or failed (entered the
failure set).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from svmpc.errors import ConfigError
from svmpc.simulation.closed_loop import Plant, RolloutResult, run_closed_loop
from svmpc.tasks.task_holder import TaskHolder
from svmpc.tasks.task_spec import TaskSpec

ARRIVED, TIMED_OUT, FAILED, NO_TASK = "arrived", "timed out", "failed", "no task"
STALL_WINDOW = 1.0  # s
STALL_PROGRESS = 0.05  # m


@dataclass(frozen=True)
class TaskOutcome:
    """How a task rollout ended: status, times (s), the distance still to go, the speed at the end."""

    status: str
    elapsed: float
    arrival_time: float | None
    remaining_distance: float
    final_speed: float | None
    notes: tuple[str, ...] = ()
    targets_pursued: tuple[tuple[float, ...], ...] = ()
    failure_step: int | None = None

    def summary(self, with_notes: bool = True) -> str:
        """One line: ``arrived in 4.31 s (0.12 m from the goal, 0.04 m/s)``, ``timed out after 30 s, ...``."""
        speed = "" if self.final_speed is None else f", {self.final_speed:.2f} m/s"
        if self.status == ARRIVED:
            line = f"arrived in {self.arrival_time:.2f} s ({self.remaining_distance:.2f} m from the goal{speed})"
        elif self.status == TIMED_OUT:
            line = (f"timed out after {self.elapsed:.1f} s, {self.remaining_distance:.2f} m from the goal"
                    f"{speed}")
        elif self.status == NO_TASK:
            line = f"no task from the planner after {self.elapsed:.2f} s (held {self.remaining_distance:.2f} m from the start)"
        else:
            line = (f"FAILED (entered the failure set) at {self.elapsed:.2f} s, "
                    f"{self.remaining_distance:.2f} m from the goal")
        return line + ("".join(f"; note: {note}" for note in self.notes) if with_notes else "")

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "elapsed_s": self.elapsed, "arrival_time_s": self.arrival_time,
                "remaining_distance": self.remaining_distance, "final_speed": self.final_speed,
                "notes": list(self.notes), "targets_pursued": [list(t) for t in self.targets_pursued],
                "failure_step": self.failure_step}


@dataclass(frozen=True)
class TaskRollout:
    """A finished task rollout: the closed-loop result and its outcome."""

    result: RolloutResult
    outcome: TaskOutcome
    extras: dict = field(default_factory=dict)


class StallWatch:
    """Re-routes a holder's remaining task when the robot *stalls*: over :data:`STALL_WINDOW` seconds with
    the same active target, it got less than :data:`STALL_PROGRESS` m closer to it (e.g. it stopped against
    an obstacle that stands between it and its target)."""

    def __init__(self, holder: TaskHolder, position_axes: Sequence[int], time_step: float):
        self.holder = holder
        self.axes = tuple(position_axes)
        self.window = max(1, int(round(STALL_WINDOW / time_step)))
        self.reroutes = 0
        self.reset()

    def reset(self) -> None:
        """Watch afresh from the next check (a new task)."""
        self._since, self._target, self._distance = 0, None, math.inf

    def check(self, k: int, x: np.ndarray, reroute: Callable[[TaskSpec, tuple[float, float]], TaskSpec]) -> None:
        """Before step ``k`` at state ``x``: ``reroute(task, position)`` the remaining task if the robot stalled."""
        holder = self.holder
        here = (float(x[self.axes[0]]), float(x[self.axes[1]]))
        if holder.active_target == self._target:
            if k - self._since < self.window:
                return
            if self._distance - math.dist(here, self._target.position) < STALL_PROGRESS:
                holder.follow(reroute(holder.remaining_task(), here))
                self.reroutes += 1
        self._since, self._target = k, holder.active_target
        self._distance = math.dist(here, self._target.position)


def timeout_steps(timeout: float, time_step: float) -> int:
    """Control steps within ``timeout`` seconds (at least one)."""
    if not (math.isfinite(timeout) and timeout > 0.0):
        raise ConfigError(f"timeout must be a finite number of seconds > 0, got {timeout}")
    if not (math.isfinite(time_step) and time_step > 0.0):
        raise ConfigError(f"time step must be > 0, got {time_step}")
    return max(1, int(math.ceil(timeout / time_step - 1e-9)))


def run_until_done(controller: Any, plant: Plant, initial_state: np.ndarray, time_step: float, timeout: float,
                   done: Callable[[np.ndarray], bool],
                   before_step: Callable[[int, np.ndarray, Any], None] | None = None,
                   ) -> tuple[RolloutResult, int | None]:
    """Roll out until ``done(x)`` holds after a step (that step returned) or ``timeout`` s; stops on failure."""
    arrival: list[int] = []

    def stop_when(k: int, x: np.ndarray) -> bool:
        if done(x):
            arrival.append(k)
            return True
        return False

    x0 = np.asarray(initial_state, dtype=float)
    if done(x0):
        arrival.append(0)
        steps = 0
    else:
        steps = timeout_steps(timeout, time_step)
    result = run_closed_loop(controller, plant, x0, steps, stop_on_failure=True, before_step=before_step,
                             stop_when=stop_when)
    return result, (arrival[0] if arrival else None)


def run_planar_task(controller: Any, plant: Plant, spec: TaskSpec, initial_state: np.ndarray, time_step: float,
                    position_axes: Sequence[int], speed: Callable[[np.ndarray], float] | None = None,
                    notes: Sequence[str] = (), timeout: float | None = None,
                    in_sight: Callable[[tuple[float, float], tuple[float, float]], bool] | None = None,
                    reroute: Callable[[TaskSpec, tuple[float, float]], TaskSpec] | None = None,
                    ) -> TaskRollout:
    """Pursue ``spec``'s route with a :class:`TaskHolder` until done or ``timeout`` (default: the spec's).

    Done: the goal is the active target, the position is within ``waypoint_radius`` of it and, when the
    task stops at its goal and the system has a speed, the speed is at most ``arrival_speed``.
    ``in_sight`` lets the holder pass planned route points early; ``reroute(task, position)`` is asked
    for a new route of the task still to do when the robot *stalls* (:class:`StallWatch`).
    """
    a0, a1 = position_axes
    holder = TaskHolder(controller, spec, in_sight=in_sight, position_axes=(a0, a1))
    targets: list[tuple[float, float]] = []
    goal = spec.goal.position

    def distance_to_goal(x: np.ndarray) -> float:
        return math.hypot(float(x[a0]) - goal[0], float(x[a1]) - goal[1])

    watch = StallWatch(holder, (a0, a1), time_step)

    def before_step(k: int, x: np.ndarray, _controller: Any) -> None:
        holder.update(k, x)
        if reroute is not None:
            watch.check(k, x, reroute)
        if not targets or targets[-1] != holder.active_target.position:
            targets.append(holder.active_target.position)

    def done(x: np.ndarray) -> bool:  # the holder advances past waypoints before each step
        if not holder.on_final_target or distance_to_goal(x) > spec.waypoint_radius:
            return False
        return not spec.stop_at_goal or speed is None or speed(x) <= spec.arrival_speed

    result, arrival = run_until_done(controller, plant, initial_state, time_step,
                                     spec.timeout if timeout is None else timeout, done, before_step)
    final = result.states[-1]
    elapsed = (len(result.states) - 1) * time_step
    status = FAILED if result.failed else ARRIVED if arrival is not None else TIMED_OUT
    outcome = TaskOutcome(status=status, elapsed=elapsed,
                          arrival_time=None if arrival is None else arrival * time_step,
                          remaining_distance=distance_to_goal(final),
                          final_speed=None if speed is None else float(speed(final)), notes=tuple(notes),
                          targets_pursued=tuple(targets), failure_step=result.failure_step)
    return TaskRollout(result, outcome, {"accepted": holder.accepted_count, "rejected": holder.rejected_count,
                                         "reroutes": watch.reroutes})
