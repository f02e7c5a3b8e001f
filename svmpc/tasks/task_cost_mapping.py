"""From a validated task specification to the MPC's goal cost (with the stop term on the goal)."""

from __future__ import annotations

from svmpc.control.task_cost import GoalDistanceCost
from svmpc.tasks.task_spec import Target, TaskSpec


def task_cost(spec: TaskSpec, target: Target | None = None, final: bool | None = None) -> GoalDistanceCost:
    """The cost that pursues ``target`` (default: the first target of the route) with the spec's weights.

    ``final``: whether ``target`` ends the route (default: it is the spec's goal); the final target of a
    task that stops at its goal gets the stop term, every other target is passed through.
    """
    target = target if target is not None else spec.route[0]
    final = (target == spec.goal) if final is None else final
    w = spec.weights
    stop = w.stop if (final and spec.stop_at_goal) else 0.0
    return GoalDistanceCost(goal=target.position, distance_weight=w.distance, terminal_weight=w.terminal,
                            control_weight=w.control, heading_weight=w.heading, stop_weight=stop,
                            stop_deceleration=spec.stop_deceleration, stop_blend_speed=spec.arrival_speed)
