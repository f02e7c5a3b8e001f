"""A task rollout whose task comes from a background planner while the robot runs.

The loop starts at once with a *hold* task (stop where the robot is) and asks
the planner for the command at step 0 (:class:`BackgroundPlanner`); the
planner's task replaces the hold task at the first step after its reply
arrives (routed from where the robot is then, when a ``route`` is given).
The rollout ends when the planner's task is done, when that task's timeout
has passed since it was applied, when the robot fails, or -- the planner
having refused every request or run out of time -- with status ``no task``.
With ``realtime`` the loop is paced to the simulation's clock (each step
takes at least one time step of wall time), so a planner's latency costs the
simulated robot what it would cost a real one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from svmpc.config.limits import MAX_SIMULATION_STEPS
from svmpc.simulation.closed_loop import Plant, RolloutResult, run_closed_loop
from svmpc.tasks.background_planner import BackgroundPlanner
from svmpc.tasks.loop_clock import LoopClock
from svmpc.tasks.task_holder import TaskHolder
from svmpc.tasks.task_run import ARRIVED, FAILED, NO_TASK, TIMED_OUT, StallWatch, TaskOutcome, timeout_steps
from svmpc.tasks.task_spec import TaskSpec, parse_task_spec


@dataclass(frozen=True)
class LiveTaskRollout:
    """The closed-loop result, its outcome, every planner request and each step's wall time (s)."""

    result: RolloutResult
    outcome: TaskOutcome
    requests: tuple[dict, ...]
    step_wall_s: tuple[float, ...]
    route_notes: tuple[str, ...] = ()
    extras: dict = field(default_factory=dict)


def hold_task(position: tuple[float, float]) -> TaskSpec:
    """Stop where the robot is: the task in force until the planner's first valid reply."""
    return parse_task_spec({"goal": [float(position[0]), float(position[1])], "label": "hold (waiting for the planner)"},
                           {})


def run_live_task(controller: Any, plant: Plant, background: BackgroundPlanner, command: str,
                  initial_state: np.ndarray, time_step: float, position_axes: Sequence[int],
                  speed: Callable[[np.ndarray], float] | None = None, timeout: float | None = None,
                  route: Callable[[TaskSpec, tuple[float, float]], Any] | None = None,
                  in_sight: Callable[[tuple[float, float], tuple[float, float]], bool] | None = None,
                  realtime: bool = False) -> LiveTaskRollout:
    """Ask ``background`` for ``command`` at step 0 and run until the outcome is known (module docstring).

    ``timeout`` (s) overrides the planner task's own; ``route(spec, position)`` returns a
    :class:`~svmpc.tasks.RoutedTask` (its notes are kept, and its ``reroute`` is used when the robot stalls).
    """
    a0, a1 = position_axes
    x0 = np.asarray(initial_state, dtype=float)
    holder = TaskHolder(controller, hold_task((float(x0[a0]), float(x0[a1]))), in_sight=in_sight,
                        position_axes=(a0, a1))
    state = {"x": x0, "applied": None, "limit": None, "reroute": None}
    notes: list[str] = []
    clock = LoopClock(time_step, realtime)
    watch = StallWatch(holder, (a0, a1), time_step)

    def prepare(spec: TaskSpec) -> TaskSpec:
        if route is None:
            return spec
        x = state["x"]
        routed = route(spec, (float(x[a0]), float(x[a1])))
        notes.extend(routed.notes)
        state["reroute"] = routed.reroute
        return routed.spec

    def distance(x: np.ndarray, point: tuple[float, float]) -> float:
        return math.hypot(float(x[a0]) - point[0], float(x[a1]) - point[1])

    def before_step(k: int, x: np.ndarray, _controller: Any) -> None:
        clock.tick(k)
        state["x"] = x
        if k == 0:
            background.submit(command, 0)
        for request in background.apply(holder, k, prepare):
            if request.status == "accepted":
                state["applied"] = k
                spec = holder.spec
                state["limit"] = timeout_steps(spec.timeout if timeout is None else timeout, time_step)
                watch.reset()
        holder.update(k, x)
        if state["reroute"] is not None and state["applied"] is not None:
            watch.check(k, x, state["reroute"])

    def done(x: np.ndarray) -> bool:
        spec = holder.spec
        if not holder.on_final_target or distance(x, spec.goal.position) > spec.waypoint_radius:
            return False
        return not spec.stop_at_goal or speed is None or speed(x) <= spec.arrival_speed

    ending: dict[str, Any] = {"status": None, "step": None}

    def stop_when(k: int, x: np.ndarray) -> bool:
        state["x"] = x
        if state["applied"] is not None:
            if done(x):
                ending.update(status=ARRIVED, step=k)
                return True
            if k - state["applied"] >= state["limit"]:
                ending.update(status=TIMED_OUT, step=k)
                return True
            return False
        if background.pending == 0 and background.requests:
            ending.update(status=NO_TASK, step=k)
            return True
        return False

    try:
        result = run_closed_loop(controller, plant, x0, MAX_SIMULATION_STEPS, stop_on_failure=True,
                                 before_step=before_step, stop_when=stop_when)
    finally:
        background.close()
    final = result.states[-1]
    elapsed = (len(result.states) - 1) * time_step
    status = FAILED if result.failed else ending["status"] or TIMED_OUT
    goal = holder.spec.goal.position
    arrival = None if status != ARRIVED else ending["step"] * time_step
    outcome = TaskOutcome(status=status, elapsed=elapsed, arrival_time=arrival,
                          remaining_distance=distance(final, goal),
                          final_speed=None if speed is None else float(speed(final)), notes=tuple(notes),
                          failure_step=result.failure_step)
    return LiveTaskRollout(result, outcome, tuple(r.to_dict() for r in background.requests), tuple(clock.walls),
                           tuple(notes), {"accepted": background.accepted_count, "rejected": background.rejected_count,
                                          "reroutes": watch.reroutes,
                                          "task_applied_step": state["applied"],
                                          "task": holder.spec.to_dict(),
                                          "targets": [t.position for t in holder.spec.route]})
