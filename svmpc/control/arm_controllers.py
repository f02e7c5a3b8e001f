"""Factories of the arm's controllers on the general MPC API.

:func:`make_arm_controller` returns a :class:`~svmpc.control.mpc_controller.MpcController`
over :class:`~svmpc.control.arm_problem.ArmProblemBuilder`: the baseline MPC
(``value_function=None``: cylinder and joint-limit rows on nodes 1..h) or SV-MPC
with any :class:`~svmpc.safety.value_function.SafetyValueFunction` (cylinder rows
on nodes 1..h-1, V_s(x_h) >= margin on the terminal node).
"""

from __future__ import annotations

from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.control.arm_problem import ArmGoalTask, ArmProblemBuilder
from svmpc.control.moving_obstacle_rows import MoverMpcController, MoverRowSet
from svmpc.control.mpc_controller import MpcController
from svmpc.errors import ConfigError
from svmpc.control.settings import MpcSettings
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.systems.fixed_base_arm import FixedBaseArm


def arm_settings(scenario: ArmScenario, **overrides: float) -> MpcSettings:
    """MPC settings of the scenario (h = 15, dt = 0.01 by default), with overrides."""
    base = dict(
        horizon=scenario.task.planning_horizon,
        time_step=scenario.task.time_step,
        max_sqp_iterations=2,
        max_qp_iterations=50,
        constraint_tolerance=5e-3,
        value_margin=0.01,
        value_scale=100.0,
        # CSQP's previous penalty schedule: the generic defaults (rho checked every 10 ADMM iterations,
        # adapted by a factor 2; faster on the Dubins car, docs/performance.md) measured worse here
        # (`svmpc kuka`, 15 trials: baseline 3/15 against 9/15 successes, SV-MPC solve median 10.5
        # against 6.7 ms on a loaded machine, more acceleration-violation steps)
        rho_update_interval=25,
        adaptive_rho_tolerance=5,
        # CSQP's filter line search, no longer cold start, and the rejected plan as the next warm start: the
        # generic defaults (they removed the Dubins car's rejected plans) rejected more here, with 2 SQP x 50
        # QP iterations (iiwa, 3 x 100 steps, SV-MPC: merit line search 84, a 10-iteration cold start 38 and
        # a restart from the fallback's tail 300 rejected plans, against 21; docs/performance.md,
        # "Rejected plans")
        line_search="filter",
        cold_start_sqp_iterations=2,
        restart_after_rejection=False,
        # a tail that has drifted below the terminal level gives way to braking (MpcSettings.tail_guard)
        tail_guard=True,
        # CSQP's ADMM QP unless the file says otherwise: the interior-point QP found better plans on the
        # iiwa (kuka-paper, 3 x 100 steps: 0 rejected plans against 13, cost 0.95 against 1.39; not on the
        # Panda) but took 3-4x as long a step (each of its iterations a Riccati factorisation of the
        # horizon; docs/performance.md, "Arms")
        qp_solver=scenario.qp_solver,
    )
    base.update(overrides)
    return MpcSettings(**base)  # type: ignore[arg-type]


def make_arm_controller(
    scenario: ArmScenario,
    value_function: SafetyValueFunction | None,
    settings: MpcSettings | None = None,
    robot: FixedBaseArm | None = None,
    movers: MoverRowSet | None = None,
) -> MpcController:
    """Baseline MPC (value_function None) or SV-MPC for the scenario's goal.

    A scenario with ``[[movers]]`` needs their rows (``movers``, a
    :class:`~svmpc.control.moving_obstacle_rows.MoverRowSet` whose observations are updated every
    control period; :func:`svmpc.studies.arm_movers.mover_controller` builds them); without them it is
    refused rather than run blind to the movers."""
    if scenario.movers and movers is None:
        raise ConfigError(f"{scenario.name}: its [[movers]] need the moving-obstacle rows; `svmpc study` runs them "
                          "(docs/arms.md, Moving obstacles), other commands do not yet")
    builder = ArmProblemBuilder.from_scenario(scenario, robot, movers=movers)
    task = ArmGoalTask(goal=scenario.task.goal)
    kind = MpcController if movers is None else MoverMpcController
    return kind(builder, task, settings or arm_settings(scenario), value_function)


def braking_value_function(scenario: ArmScenario, robot: FixedBaseArm | None = None) -> BrakingValueFunction:
    """The certified braking value function V_b of the scenario."""
    return BrakingValueFunction.from_scenario(scenario, robot)
