"""The methods compared in the Dubins study and how each is built and simulated."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario, MpcConfig
from svmpc.control import DubinsProblemBuilder, GoalDistanceCost, MpcController, MpcSettings
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.dubins_plant import dubins_plant
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet


@dataclass(frozen=True)
class Method:
    """One row of the table: SV-MPC or the baseline at a planning horizon."""

    uses_value: bool
    horizon: int

    @property
    def name(self) -> str:
        return f"{'SV-MPC' if self.uses_value else 'Baseline'} ({self.horizon})"

    @property
    def key(self) -> str:
        return f"{'svmpc' if self.uses_value else 'baseline'}-{self.horizon}"


def study_methods(horizons: tuple[int, ...]) -> list[Method]:
    """SV-MPC at every horizon, then the baseline at every horizon (the paper's row order)."""
    return [Method(True, h) for h in horizons] + [Method(False, h) for h in horizons]


def build_controller(
    scenario: DubinsScenario, method: Method, value_function: SafetyValueFunction | None,
    mpc: MpcConfig | None = None,
) -> MpcController:
    """The MPC of ``method`` for ``scenario`` (value function used only by SV-MPC).

    ``mpc`` overrides the scenario's [mpc] settings.
    """
    mpc = mpc or scenario.mpc
    settings = MpcSettings(
        horizon=method.horizon,
        time_step=scenario.task.time_step,
        max_sqp_iterations=mpc.max_sqp_iterations,
        max_qp_iterations=mpc.max_qp_iterations,
        constraint_tolerance=mpc.constraint_tolerance,
        value_margin=mpc.value_margin,
    )
    builder = DubinsProblemBuilder.from_scenario(scenario, path_margin=mpc.path_margin)
    task = GoalDistanceCost(goal=scenario.task.goal)
    return MpcController(builder, task, settings, value_function if method.uses_value else None)


def scenario_plant(scenario: DubinsScenario) -> Plant:
    """The study's plant for ``scenario`` (see :func:`svmpc.simulation.dubins_plant.dubins_plant`)."""
    return dubins_plant(DubinsCar(scenario.vehicle), PlanarFailureSet.from_scenario(scenario),
                        scenario.task.time_step)


def goal_distance_cost(scenario: DubinsScenario):
    """The paper's running cost r(x) = ||(px, py) - goal||, times dt (cost in m*s)."""
    gx, gy = scenario.task.goal
    dt = scenario.task.time_step

    def cost(x: np.ndarray, u: np.ndarray) -> float:
        return dt * math.hypot(x[0] - gx, x[1] - gy)

    return cost
