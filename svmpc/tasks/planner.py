"""The planner protocol: a command (text) in, a validated task specification out.

A planner is untrusted: it may hallucinate, be attacked, or fail.  It can only
produce a :class:`~svmpc.tasks.task_spec.TaskSpec`, which sets the MPC's cost;
the safety constraints are built from the scenario and the value function and
are out of its reach.  A planner signals a reply it cannot turn into a valid
task by raising :class:`~svmpc.tasks.task_spec.TaskError`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from svmpc.tasks.task_spec import TaskSpec


@runtime_checkable
class TaskPlanner(Protocol):
    """Anything that turns a user's command into a task."""

    def plan(self, command: str) -> TaskSpec:
        """Return the task for ``command`` or raise TaskError."""
        ...
