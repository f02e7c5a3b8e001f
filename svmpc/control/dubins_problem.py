"""The :class:`ProblemBuilder` of the Dubins car (walls, circular obstacles, speed limits)."""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario
from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.dubins_action_model import DubinsActionModel
from svmpc.control.problem_builder import NodeModels, TerminalValueRow, set_terminal_value_margin
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.errors import ConfigError, StateError
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet


class DubinsProblemBuilder:
    """Builds Dubins shooting nodes: l(x) >= 0 as wall and obstacle rows, v_min <= v <= v_max, |u| bounds."""

    state_dim = 4
    control_dim = 2

    def __init__(
        self,
        car: DubinsCar,
        failure_set: PlanarFailureSet,
        scaling: ConstraintScaling | None = None,
        path_margin: float = 0.01,
    ):
        """``path_margin`` (m) tightens l(x) >= 0 to l(x) >= path_margin on planned nodes.

        A plan that rides an obstacle's boundary (the constraint active) would
        otherwise let the plant cross it by the Euler-model vs RK4-plant mismatch
        plus the solver tolerance (measured: about 1e-3 m).
        """
        if not 0.0 <= path_margin < 0.5:
            raise ConfigError(f"path_margin must be in [0, 0.5) m, got {path_margin}")
        self.car = car
        self.failure_set = failure_set
        self.scaling = scaling or ConstraintScaling()
        self.path_margin = float(path_margin)

    @classmethod
    def from_scenario(
        cls, scenario: DubinsScenario, scaling: ConstraintScaling | None = None, path_margin: float = 0.01
    ) -> "DubinsProblemBuilder":
        return cls(DubinsCar(scenario.vehicle), PlanarFailureSet.from_scenario(scenario), scaling, path_margin)

    def check_state(self, state: Any) -> np.ndarray:
        return self.car.check_state(state)

    def control_lower(self) -> np.ndarray:
        return self.car.control_lower

    def control_upper(self) -> np.ndarray:
        return self.car.control_upper

    def build(
        self, task: GoalDistanceCost, horizon: int, time_step: float, value_row: TerminalValueRow | None
    ) -> NodeModels:
        if not isinstance(task, GoalDistanceCost):
            raise ConfigError(f"the Dubins MPC needs a GoalDistanceCost task, got {type(task).__name__}")
        if value_row is not None and value_row.value_function.state_dim != self.state_dim:
            raise StateError(
                f"value function has state_dim {value_row.value_function.state_dim}, the car has {self.state_dim}"
            )

        def node(**kwargs: Any) -> DubinsActionModel:
            return DubinsActionModel(
                self.car.vehicle, self.failure_set.arena, self.failure_set.obstacles, task, time_step,
                self.scaling, path_margin=self.path_margin, **kwargs,
            )

        first = node(terminal=False, control_rows=True, path_rows=False, speed_rows=False)
        middle = [node(terminal=False, control_rows=True, path_rows=True, speed_rows=True) for _ in range(horizon - 1)]
        if value_row is None:
            terminal = node(terminal=True, control_rows=False, path_rows=True, speed_rows=True)
        else:
            terminal = node(terminal=True, control_rows=False, path_rows=False, speed_rows=True, value_row=value_row)
        running = (first, *middle)
        scales = tuple(m.row_scales for m in running) + (terminal.row_scales,)
        return NodeModels(running=running, terminal=terminal, row_scales=scales)

    def set_task(self, models: NodeModels, task: GoalDistanceCost) -> None:
        if not isinstance(task, GoalDistanceCost):
            raise ConfigError(f"the Dubins MPC needs a GoalDistanceCost task, got {type(task).__name__}")
        for model in (*models.running, models.terminal):
            model.task = task

    def set_value_margin(self, models: NodeModels, margin: float) -> None:
        """Set the level of the terminal value row V_s(x_h) >= margin (SV-MPC only)."""
        set_terminal_value_margin(models, margin)
