"""The controller of a scenario of either kind: ``svmpc.Controller.for_scenario(scenario, value)``.

:func:`controller_for_scenario` sits above both kinds' builders (the planar
:class:`~svmpc.control.system_problem.SystemProblemBuilder`, the arm's
:func:`~svmpc.control.arm_controllers.make_arm_controller`), so the MPC loop
(:mod:`svmpc.control.mpc_controller`) knows neither.
"""

from __future__ import annotations

from typing import Any

from svmpc.control.arm_controllers import arm_settings, make_arm_controller
from svmpc.control.mpc_controller import MpcController
from svmpc.control.problem_builder import ProblemBuilder
from svmpc.control.settings import MpcSettings
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.safety.grid_certificate import certified_level
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario


def controller_for_scenario(scenario: Any, value_function: SafetyValueFunction | None = None,
                            horizon: int | None = None, builder: ProblemBuilder | None = None) -> MpcController:
    """SV-MPC of a scenario with ``value_function`` (the baseline without), planar or arm.

    Planar: at ``horizon`` (default 20), its settings the scenario's ``[mpc]`` table and task, its
    cost the goal distance of ``[task]``; with a certified value (``svmpc verify``), SV-MPC demands
    V(x_h) >= max(value_margin, level).  Arm: the study's controller (the task's planning horizon
    unless ``horizon``).  ``controller.step(x)`` returns the control and its record.
    """
    if isinstance(scenario, ArmScenario):
        settings = arm_settings(scenario) if horizon is None else arm_settings(scenario, horizon=horizon)
        return make_arm_controller(scenario, value_function, settings)
    horizon = 20 if horizon is None else horizon
    mpc = scenario.mpc
    level = certified_level(value_function)
    settings = MpcSettings(
        horizon=horizon, time_step=scenario.task.time_step, max_sqp_iterations=mpc.max_sqp_iterations,
        max_qp_iterations=mpc.max_qp_iterations, constraint_tolerance=mpc.constraint_tolerance,
        value_margin=mpc.value_margin if level is None else max(mpc.value_margin, level),
        line_search=mpc.line_search, qp_solver=mpc.qp_solver,
    )
    builder = builder or SystemProblemBuilder(scenario, path_margin=mpc.path_margin, backend=mpc.node_backend)
    task = GoalDistanceCost(goal=scenario.task.goal, heading_weight=scenario.task.heading_weight)
    return MpcController(builder, task, settings, value_function)


class Controller(MpcController):
    """The public face of the MPC (``svmpc.Controller``): :class:`MpcController` with its scenario factory."""

    @staticmethod
    def for_scenario(scenario: Any, value_function: SafetyValueFunction | None = None,
                     horizon: int | None = None, builder: ProblemBuilder | None = None) -> MpcController:
        """:func:`controller_for_scenario`: SV-MPC of ``scenario`` with ``value_function``, the baseline without."""
        return controller_for_scenario(scenario, value_function, horizon, builder)
