"""From a validated task specification to the Dubins MPC's task cost."""

from __future__ import annotations

from svmpc.control.task_cost import GoalDistanceCost
from svmpc.tasks.task_spec import Target, TaskSpec


def task_cost(spec: TaskSpec, target: Target | None = None) -> GoalDistanceCost:
    """The cost that pursues ``target`` (default: the first target of the route) with the spec's weights."""
    target = target if target is not None else spec.route[0]
    w = spec.weights
    return GoalDistanceCost(goal=target.position, distance_weight=w.distance, terminal_weight=w.terminal,
                            control_weight=w.control, heading_weight=w.heading)
