"""SV-MPC (or the state-constrained baseline) of a planar scenario, with the scenario's own settings."""

from __future__ import annotations

from typing import Any

from svmpc.control.mpc_controller import MpcController
from svmpc.control.settings import MpcSettings
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.safety.grid_certificate import certified_level
from svmpc.scenarios.scenario import Scenario


def controller_for_scenario(scenario: Scenario, value_function: Any = None, horizon: int = 20,
                            builder: Any | None = None) -> MpcController:
    """The MPC of ``scenario`` at ``horizon``: SV-MPC with ``value_function``, the baseline without.

    Its settings are the scenario's ``[mpc]`` table and task; its cost the goal distance of ``[task]``.
    With a certified value (``svmpc verify``), SV-MPC demands V(x_h) >= max(value_margin, level).
    """
    mpc = scenario.mpc
    level = certified_level(value_function)
    settings = MpcSettings(
        horizon=horizon, time_step=scenario.task.time_step, max_sqp_iterations=mpc.max_sqp_iterations,
        max_qp_iterations=mpc.max_qp_iterations, constraint_tolerance=mpc.constraint_tolerance,
        value_margin=mpc.value_margin if level is None else max(mpc.value_margin, level),
    )
    builder = builder or SystemProblemBuilder(scenario, path_margin=mpc.path_margin, backend=mpc.node_backend)
    task = GoalDistanceCost(goal=scenario.task.goal, heading_weight=scenario.task.heading_weight)
    return MpcController(builder, task, settings, value_function)
