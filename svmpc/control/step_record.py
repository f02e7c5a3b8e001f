"""What the controller records at every MPC step."""

from __future__ import annotations

import enum
from dataclasses import dataclass


class ControlSource(str, enum.Enum):
    """Where the applied control came from."""

    SOLVER = "solver"  # the new plan was feasible and its first control was applied
    PLAN_TAIL = "plan_tail"  # fallback: next control of the last feasible plan
    SAFE_CONTROL = "safe_control"  # fallback: the value function's safe policy
    UNSAFE_SOLVER = "unsafe_solver"  # baseline only: tail used up, infeasible solver output applied


@dataclass(frozen=True)
class StepRecord:
    """One MPC step: timing, solver effort, feasibility and the control applied."""

    step: int
    solve_time: float  # s, wall time of the solve (model calls included)
    sqp_iterations: int
    qp_iterations: int
    constraint_violation: float  # largest unscaled bound violation or dynamics gap of the new plan (a row with
    # a tolerance of its own, NodeModels.row_tolerances, counts in units of MpcSettings.constraint_tolerance)
    cost: float
    source: ControlSource
    control: tuple[float, ...]
    solver_error: str | None = None  # exception text or "non-finite solution", if any
    terminal_margin: float | None = None  # SV-MPC: the level of V_s(x_h) >= margin demanded
    budget_hit: bool = False  # real-time mode: the solve was stopped by MpcSettings.time_budget
    step_time: float = float("nan")  # s, wall time of the whole step (warm start, solve, plan check)

    @property
    def used_fallback(self) -> bool:
        """True when the new plan was rejected and a fallback control was applied."""
        return self.source is not ControlSource.SOLVER
