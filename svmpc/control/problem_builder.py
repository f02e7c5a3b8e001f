"""The system-independent interface between the MPC controller and a system's models.

A :class:`ProblemBuilder` turns a task cost, the state constraint l(x) >= 0,
control bounds and an optional terminal value row into Crocoddyl action models,
one per shooting node:

* node 0: task cost and control-bound rows only (CSQP drops the state Jacobian
  of node-0 constraints but still counts their violation, so node 0 carries no
  state constraint);
* nodes 1..h-1: task cost, path rows (l(x) >= 0, state limits), control rows;
* node h (terminal): phi(x) and either the value row V_s(x) >= margin (SV-MPC,
  Problem 4) or the path rows (baseline, Problem 3).

Every planar scenario implements it in :mod:`svmpc.control.system_problem`; an arm,
with C++ Crocoddyl dynamics and ``ConstraintModelManager`` rows, in
:mod:`svmpc.control.arm_problem`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction


@dataclass(frozen=True)
class TerminalValueRow:
    """The terminal constraint V_s(x_h) >= margin, passed to CSQP as scale * V >= scale * margin."""

    value_function: SafetyValueFunction
    margin: float = 0.0
    scale: float = 100.0

    def __post_init__(self) -> None:
        if not self.scale > 0.0:
            raise ConfigError(f"TerminalValueRow.scale must be > 0, got {self.scale}")


@dataclass(frozen=True)
class NodeModels:
    """The action models of one shooting problem, the row scales of each node and, optionally, each row's
    plan-check tolerance (unscaled; 0 or None: the controller's ``constraint_tolerance``)."""

    running: tuple[Any, ...]
    terminal: Any
    row_scales: tuple[np.ndarray, ...]
    row_tolerances: tuple[np.ndarray, ...] | None = None

    @property
    def horizon(self) -> int:
        return len(self.running)


class ProblemBuilder(Protocol):
    """What the controller needs from a system (dimensions, models, task swap, state checks)."""

    state_dim: int
    control_dim: int

    def check_state(self, state: Any) -> np.ndarray:
        """``state`` as a finite float vector of size state_dim, or raise StateError."""
        ...

    def build(
        self, task: Any, horizon: int, time_step: float, value_row: TerminalValueRow | None
    ) -> NodeModels:
        """Action models for nodes 0..h-1 and the terminal node h."""
        ...

    def set_task(self, models: NodeModels, task: Any) -> None:
        """Replace the task cost on every node, leaving all constraints as they are."""
        ...

    def control_lower(self) -> np.ndarray:
        """Lower control bounds (the controller clips any applied control into the box)."""
        ...

    def control_upper(self) -> np.ndarray:
        """Upper control bounds."""
        ...

    # Optional: ``tail_control(state, planned_state, planned_next_state, planned_control, time_step,
    # as_planned)``, the control a fallback tail step applies at the actual state (see FeasiblePlanFallback);
    # without it the tail applies the planned controls open loop.


def set_terminal_value_margin(models: NodeModels, margin: float) -> None:
    """Set the level of the terminal value row V_s(x_h) >= margin of models whose terminal node has one.

    For a terminal model exposing ``value_row_index`` and ``value_constraint`` (a TerminalValueRow).
    A terminal with the failure rows too has ``set_value_level`` (the planar nodes,
    :func:`~svmpc.control.node_rows.terminal_level_bounds`): it demands l(x_h) >= margin as well, since
    the true V_s never exceeds l.
    """
    terminal = models.terminal
    row = terminal.value_row_index
    if row < 0:
        raise ConfigError("this problem has no terminal value row")
    set_level = getattr(terminal, "set_value_level", None)
    if set_level is not None:
        set_level(margin)
        return
    lower = np.array(terminal.g_lb, dtype=float)
    lower[row] = margin * terminal.value_constraint.scale
    terminal.g_lb = lower


def row_violation(g: np.ndarray, lower: np.ndarray, upper: np.ndarray, scale: np.ndarray) -> float:
    """Largest unscaled bound violation of scaled rows ``g`` in [lower, upper] (0 when inside)."""
    if g.size == 0:
        return 0.0
    excess = np.maximum(lower - g, g - upper) / scale
    worst = float(np.max(excess))
    return max(worst, 0.0) if np.isfinite(worst) else float("inf")
