"""A planar study's trial among a moving agent (a scenario with ``[mover]``).

The job's initial state is relative to the agent (drawn from {V >= delta} of the relative value like
any planar study's); the plant (:class:`~svmpc.simulation.mover_plant.MoverPlant`) places the agent at
its start and walks it, and the controller (:class:`~svmpc.control.relative_frame.RelativeFrameController`)
plans in the agent's frame.  The trial ends at a collision, at the task's duration, or on arrival: the
robot's position within :data:`ARRIVAL_RADIUS` of the goal (at any speed: a pursued robot cannot
stop).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.control.relative_frame import RelativeFrameController
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.mover_plant import MoverPlant
from svmpc.studies.planar_outcome import outcome_of

ARRIVAL_RADIUS = 0.25  # m


def run_mover_trial(context: Any, job: tuple[int, Any, np.ndarray]) -> Any:
    """One rollout among the agent: the planar study's TrialOutcome, with its arrival."""
    trial, method, initial_state = job
    scenario = context.scenario
    plant = MoverPlant(scenario, trial, initial_state, referee=context.referee)
    controller = RelativeFrameController(context.controller(method), scenario, lambda: plant.agent)
    goal, axes, dt = np.array(scenario.task.goal, dtype=float), list(scenario.system.position_axes), scenario.task.time_step
    arrival: list[int] = []

    def arrived(k: int, _x: np.ndarray) -> bool:
        if np.hypot(*(plant.path[-1][axes] - goal)) <= ARRIVAL_RADIUS:
            arrival.append(k)
            return True
        return False

    def cost(x: np.ndarray, _u: np.ndarray) -> float:
        return dt * float(np.hypot(*(plant.absolute(x)[axes] - goal)))

    result = run_closed_loop(controller, plant.plant(), initial_state, scenario.task.steps, running_cost=cost,
                             stop_on_failure=True, stop_when=arrived)
    return outcome_of(result, trial, method, one_step_overrides=controller.overridden,
                      arrival_time=None if not arrival or result.failed else arrival[0] * dt)


def reach_columns(rollouts: list) -> dict[str, Any]:
    """A table row's reach: trials that arrived without a collision, the median and largest time to goal."""
    times = [o.arrival_time for o in rollouts if o.arrival_time is not None]
    return {"reached": len(times), "time_to_goal_median": float(np.median(times)) if times else None,
            "time_to_goal_max": float(max(times)) if times else None,
            "one_step_overrides": int(sum(o.one_step_overrides for o in rollouts))}
