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

from typing import Callable

from svmpc.control.step_record import ControlSource
from svmpc.safety.value_function import SafetyValueFunction

# (actual state, planned state, planned next state, planned control, time step, as planned) -> control
TailControl = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, bool], np.ndarray]

PREPARE_HOOK = "prepare_safe_control"  # optional method of a value function: see FeasiblePlanFallback


class FeasiblePlanFallback:
    """Holds the last feasible plan's controls and hands out its tail, then the safe policy.

    When the tail starts being used, a value function with an optional
    ``prepare_safe_control(x)`` method is told the state the tail is predicted to
    end in, so that a safe policy that needs time (a plan to solve) can start now
    and be ready when the tail runs out, h - 1 control steps later.

    With a ``tail_control`` (a system's optional ``ProblemBuilder.tail_control``), each tail
    step applies what it returns for the actual state and the plan's step instead of the
    plan's control as is: the arm realises the plan's *accelerations* from the actual state,
    because its planned torques, applied open loop on the plant, drift from the plan (a
    joint passed its speed limit by 0.016 rad/s after 14 open-loop steps in one study trial).
    Its last argument, ``as_planned``, is True where V(state) < 0: outside {V >= 0} the safe policy is
    not certified and the plan is the only certified path, so the tail must realise it as planned
    rather than trade it for comfort (the arm's shrink that keeps a held torque's drift in the box).
    """

    def __init__(self, value_function: SafetyValueFunction | None, tail_control: TailControl | None = None,
                 time_step: float | None = None):
        self.value_function = value_function
        self.tail_control = tail_control if time_step is not None else None
        self.time_step = time_step
        self._controls: np.ndarray | None = None
        self._states: np.ndarray | None = None
        self._end_state: np.ndarray | None = None
        self._next = 0

    def accept(self, controls: np.ndarray, states: np.ndarray | None = None) -> None:
        """Remember a feasible plan (controls, and optionally its predicted states) whose first control is applied now."""
        self._controls = np.array(controls, dtype=float, copy=True)
        self._states = None if states is None else np.array(states, dtype=float, copy=True)
        self._end_state = None if states is None else self._states[-1].copy()
        self._next = 1

    def reset(self) -> None:
        self._controls = None
        self._states = None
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

    def next_control(self, state: np.ndarray, guard_level: float | None = None
                     ) -> tuple[np.ndarray | None, ControlSource]:
        """The fallback control at ``state``, or (None, UNSAFE_SOLVER) when nothing certified is left.

        With ``guard_level`` (and a value function) the tail is dropped as soon as 0 <= V(state) < guard_level:
        the state has drifted below the plan's terminal level, and the safe policy takes over while it is
        still certified.  Below 0 the safe policy is not certified, and the tail is kept: a plan may pass
        through states outside {V >= 0} (a swerve its rows keep clear), and braking there can collide."""
        wanted = guard_level is not None or (self.tail_control is not None and self._states is not None)
        value = (float(self.value_function.value(state))
                 if wanted and self.tail_left > 0 and self.value_function is not None else None)
        if value is not None and guard_level is not None and 0.0 <= value < guard_level:
            self._controls, self._states, self._end_state, self._next = None, None, None, 0
        if self.tail_left > 0:
            self._announce_tail_end()
            j = self._next
            control = self._controls[j].copy()
            if self.tail_control is not None and self._states is not None and j + 1 < len(self._states):
                control = np.asarray(self.tail_control(state, self._states[j], self._states[j + 1], control,
                                                       self.time_step, value is not None and value < 0.0),
                                     dtype=float)
            self._next += 1
            return control, ControlSource.PLAN_TAIL
        if self.value_function is not None:
            return np.asarray(self.value_function.safe_control(state), dtype=float), ControlSource.SAFE_CONTROL
        return None, ControlSource.UNSAFE_SOLVER
