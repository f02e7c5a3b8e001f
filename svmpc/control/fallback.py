"""Recursive-feasibility fallback: the tail of the last feasible plan, then the HJ safe policy.

The last plan accepted by the controller ends in {V_s >= margin} (SV-MPC), so
its controls, applied open loop, keep the (nominal) state recursively
feasible; once they are used up, ``value_function.safe_control(x)`` keeps V
from decreasing.  The baseline has no value function: when its tail is used up
the controller has nothing certified left and applies the solver's output,
reported as :attr:`ControlSource.UNSAFE_SOLVER`.
"""

from __future__ import annotations

import numpy as np

from svmpc.control.step_record import ControlSource
from svmpc.safety.value_function import SafetyValueFunction

PREPARE_HOOK = "prepare_safe_control"  # optional method of a value function: see FeasiblePlanFallback


class FeasiblePlanFallback:
    """Holds the last feasible plan's controls and hands out its tail, then the safe policy.

    When the tail starts being used, a value function with an optional
    ``prepare_safe_control(x)`` method is told the state the tail is predicted to
    end in, so that a safe policy that needs time (a plan to solve) can start now
    and be ready when the tail runs out, h - 1 control steps later.
    """

    def __init__(self, value_function: SafetyValueFunction | None):
        self.value_function = value_function
        self._controls: np.ndarray | None = None
        self._end_state: np.ndarray | None = None
        self._next = 0

    def accept(self, controls: np.ndarray, states: np.ndarray | None = None) -> None:
        """Remember a feasible plan (controls, and optionally its predicted states) whose first control is applied now."""
        self._controls = np.array(controls, dtype=float, copy=True)
        self._end_state = None if states is None else np.array(states[-1], dtype=float, copy=True)
        self._next = 1

    def reset(self) -> None:
        self._controls = None
        self._end_state = None
        self._next = 0

    def _announce_tail_end(self) -> None:
        """Tell the value function where the tail ends (once per accepted plan)."""
        prepare = getattr(self.value_function, PREPARE_HOOK, None)
        if prepare is not None and self._end_state is not None:
            prepare(self._end_state)
        self._end_state = None

    @property
    def tail_left(self) -> int:
        """Controls of the last feasible plan not yet applied."""
        return 0 if self._controls is None else len(self._controls) - self._next

    def tail(self) -> np.ndarray:
        """The unapplied controls of the last feasible plan (possibly empty)."""
        if self._controls is None:
            return np.zeros((0, 0))
        return self._controls[self._next :]

    def next_control(self, state: np.ndarray) -> tuple[np.ndarray | None, ControlSource]:
        """The fallback control at ``state``, or (None, UNSAFE_SOLVER) when nothing certified is left."""
        if self.tail_left > 0:
            self._announce_tail_end()
            control = self._controls[self._next].copy()
            self._next += 1
            return control, ControlSource.PLAN_TAIL
        if self.value_function is not None:
            return np.asarray(self.value_function.safe_control(state), dtype=float), ControlSource.SAFE_CONTROL
        return None, ControlSource.UNSAFE_SOLVER
