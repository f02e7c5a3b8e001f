"""The :class:`~svmpc.control.problem_builder.ProblemBuilder` of any scenario's system.

It builds :class:`~svmpc.control.system_action_model.SystemActionModel` nodes
from one :class:`~svmpc.scenarios.scenario.Scenario`: the system's dynamics
(Jacobians from JAX), control box, saturated axes, the failure geometry's
rows (arena walls, one exact signed distance per obstacle, a user failure
function) and the terminal value row.  Node 0 carries no state rows (CSQP
drops their Jacobian there); the SV-MPC terminal node carries the value row
instead of the path rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.native_action_model import build_native_models, native_rollout
from svmpc.control.node_backend import (
    build_with_backend,
    check_backend,
    resolved_backend,
)
from svmpc.control.node_functions import NodeFunctions, compiled_failure_function
from svmpc.control.problem_builder import (
    NodeModels,
    TerminalValueRow,
    set_terminal_value_margin,
)
from svmpc.control.system_action_model import SystemActionModel
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.errors import ConfigError, StateError
from svmpc.geometry import CombinedFailure, FunctionFailure, PlanarFailureGeometry
from svmpc.scenarios.scenario import Scenario


class SystemProblemBuilder:
    """Builds the shooting nodes of SV-MPC or the baseline for a scenario."""

    def __init__(self, scenario: Scenario, scaling: ConstraintScaling | None = None,
                 path_margin: float | None = None, path_rows: bool = True, backend: str = "auto"):
        """``path_margin`` (default: the scenario's [mpc] path_margin) tightens l(x) >= 0 on planned nodes.

        ``path_rows=False`` drops the failure rows l(x) >= 0 on every node: an unconstrained task MPC
        (the nominal controller of a safety filter).  ``backend`` (:data:`NODE_BACKENDS`): "python"
        (:class:`SystemActionModel`), "native" (compiled nodes, :mod:`svmpc.control.native_action_model`;
        an error where they cannot be built) or "auto" (native where it can be built, else python).
        """
        self.backend = check_backend(backend)
        self.scenario = scenario
        self.system = scenario.system
        self.state_dim = self.system.state_dim
        self.control_dim = self.system.control_dim
        self.scaling = scaling or ConstraintScaling()
        margin = scenario.mpc.path_margin if path_margin is None else path_margin
        if not 0.0 <= margin < 0.5:
            raise ConfigError(f"path_margin must be in [0, 0.5), got {margin}")
        self.path_margin = float(margin)
        self.path_rows = bool(path_rows)
        parts = scenario.failure.parts if isinstance(scenario.failure, CombinedFailure) else (scenario.failure,)
        self._arena, self._obstacles, functions = None, (), []
        for part in parts:
            if isinstance(part, PlanarFailureGeometry):
                self._arena, self._obstacles = part.arena, tuple(part.obstacles)
            elif isinstance(part, FunctionFailure):
                functions.append(part)
            else:
                raise ConfigError(f"unsupported failure part {type(part).__name__}")
        if len(functions) > 1:
            raise ConfigError("the MPC supports one user failure function (combine them with jnp.minimum)")
        self._failure_jax = functions[0].function if functions else None
        self._compiled_failure: Any = None  # its Python scalar code, compiled for the python nodes only


    def check_state(self, state: Any) -> np.ndarray:
        return self.system.check_state(state)

    def control_lower(self) -> np.ndarray:
        return self.system.control_lower

    def control_upper(self) -> np.ndarray:
        return self.system.control_upper

    def build(self, task: GoalDistanceCost, horizon: int, time_step: float,
              value_row: TerminalValueRow | None) -> NodeModels:
        _check_task(task)
        if value_row is not None and value_row.value_function.state_dim != self.state_dim:
            raise StateError(f"value function has state_dim {value_row.value_function.state_dim}, the system "
                             f"'{self.system.name}' has {self.state_dim}")
        backend = resolved_backend(self.backend)
        if backend != "python":
            native = build_with_backend(backend, lambda: build_native_models(
                self.system, time_step, self.scenario.cost, self.scaling, task, horizon, value_row,
                arena=self._arena, obstacles=self._obstacles, failure_jax=self._failure_jax,
                path_rows=self.path_rows, path_margin=self.path_margin))
            if native is not None:
                return native
        functions = self.node_functions(time_step)
        failure = self._python_failure_function()

        def node(index: int, *, path: bool, value: TerminalValueRow | None = None) -> SystemActionModel:
            return SystemActionModel(
                self.system, functions, index, horizon, task, self.scaling, arena=self._arena,
                obstacles=self._obstacles, failure_function=failure, control_rows=index < horizon,
                path_rows=path, saturation_rows=index > 0, value_row=value, path_margin=self.path_margin,
            )

        running = tuple(node(k, path=self.path_rows and k > 0) for k in range(horizon))
        terminal = node(horizon, path=self.path_rows, value=value_row)  # SV-MPC: l rows beside V (node_rows)
        scales = tuple(m.row_scales for m in running) + (terminal.row_scales,)
        return NodeModels(running=running, terminal=terminal, row_scales=scales)

    def _python_failure_function(self) -> Any:
        """The user failure function as (x -> (l, dl/dx)) scalar code, or None (compiled once)."""
        if self._failure_jax is not None and self._compiled_failure is None:
            example = (self.system.state_lower + self.system.state_upper) / 2.0
            self._compiled_failure, _ = compiled_failure_function(self._failure_jax, self.state_dim, example)
        return self._compiled_failure

    def node_functions(self, time_step: float) -> NodeFunctions:
        """The compiled node evaluations for ``time_step`` (compiled once per system, step and cost)."""
        key = (self.system.dynamics_fingerprint(), self.system.name, float(time_step), id(self.scenario.cost))
        if key not in _COMPILED:
            _COMPILED[key] = (NodeFunctions(self.system, float(time_step), self.scenario.cost), self.scenario.cost)
        return _COMPILED[key][0]

    def rollout(self, models: NodeModels, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """The model's states from x0 under ``controls`` (the MPC's Euler model)."""
        if not isinstance(models.running[0], SystemActionModel):
            return native_rollout(models, x0, controls)
        functions = models.running[0].functions
        states = [np.asarray(x0, dtype=float)]
        for u in controls:
            states.append(functions.evaluate(states[-1], np.asarray(u, dtype=float))[functions.slices["xnext"]])
        return np.array(states)

    def set_task(self, models: NodeModels, task: GoalDistanceCost) -> None:
        _check_task(task)
        for model in (*models.running, models.terminal):
            model.task = task

    def set_value_margin(self, models: NodeModels, margin: float) -> None:
        """Set the level of the terminal value row V_s(x_h) >= margin (SV-MPC only)."""
        set_terminal_value_margin(models, margin)


# Compiled node functions of this process, shared by builders of the same system (a stress suite
# builds a controller per rollout). The cost object is kept alive beside its id.
_COMPILED: dict[tuple, tuple[NodeFunctions, Any]] = {}


def _check_task(task: Any) -> None:
    if not isinstance(task, GoalDistanceCost):
        raise ConfigError(f"the MPC's task must be a GoalDistanceCost, got {type(task).__name__}")
