"""SV-MPC in the frame of a moving agent (a planar scenario's ``[mover]``, :mod:`svmpc.geometry.planar_mover`).

The scenario's value, rows and dynamics are over the state relative to the agent's centre; a planar
system's dynamics do not depend on its position, so the MPC of that relative state with the agent
held where it was observed is the scenario's ordinary MPC.  Before every step the controller reads
the agent's position, moves the goal into the agent's frame and drops the last plan's tail (it was
planned against an agent that has moved since).  What keeps the robot safe while the agent moves:

* SV-MPC applies the plan's first control only if the plan's next state keeps V >= level for every
  position the agent can reach in one control period (V at ``ONE_STEP_DIRECTIONS`` points on the
  circle of radius max_speed * dt, and at its centre), the level being the terminal rule's (the
  certified level with a certificate: the set the safe policy is certified from); otherwise it applies
  the value's safe policy, which the robust value (solved against every agent velocity in the speed
  box) keeps safe;
* the path rows and the terminal row see the agent where it was observed: they shape the plan, they
  are not what the guarantee rests on.

The baseline (no value) is the state-constrained MPC that sees the agent where it is now.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from svmpc.control.mpc_controller import MpcController
from svmpc.control.step_record import ControlSource, StepRecord

ONE_STEP_DIRECTIONS = 16  # agent displacements checked on the one-period circle (plus no displacement)


class RelativeFrameController:
    """An :class:`MpcController` of a mover scenario fed relative states, with ``agent()`` the agent's
    position now (the plant's); ``step(x)`` takes and plans in the relative state."""

    def __init__(self, inner: MpcController, scenario: Any, agent: Callable[[], np.ndarray]):
        if scenario.mover is None:
            raise ValueError("a relative-frame controller needs a scenario with a [mover]")
        self.inner, self.agent = inner, agent
        self.goal = np.array(scenario.task.goal, dtype=float)
        self.axes = tuple(scenario.system.position_axes)
        reach = scenario.mover.max_speed * float(scenario.task.time_step)
        angles = np.linspace(0.0, 2.0 * math.pi, ONE_STEP_DIRECTIONS, endpoint=False)
        self._displacements = np.vstack([np.zeros(2), reach * np.column_stack([np.cos(angles), np.sin(angles)])])
        self.overridden = 0  # plans whose first step the one-period check refused

    @property
    def records(self) -> list:
        return self.inner.records

    @property
    def value_function(self) -> Any:
        return self.inner.value_function

    def reset(self) -> None:
        self.inner.reset()
        self.overridden = 0

    def step(self, state: Any) -> tuple[np.ndarray, StepRecord]:
        """The control at relative state ``state``: the plan's first, or the safe policy's (see the module)."""
        agent = np.asarray(self.agent(), dtype=float)
        inner = self.inner
        inner.set_task(replace(inner.task, goal=(float(self.goal[0] - agent[0]), float(self.goal[1] - agent[1]))))
        inner.fallback.reset()  # the tail was planned against the agent where it was
        control, record = inner.step(state)
        vf = inner.value_function
        if vf is None or record.source != ControlSource.SOLVER:
            return control, record
        planned = inner.planned_states
        level = 0.0 if record.terminal_margin is None else float(record.terminal_margin)
        if planned is not None and self.one_step_safe(np.asarray(planned[1], dtype=float), level):
            return control, record
        x = inner.builder.check_state(state)
        lower, upper = inner.builder.control_lower(), inner.builder.control_upper()
        control = np.clip(np.asarray(vf.safe_control(x), dtype=float), lower, upper)
        self.overridden += 1
        record = replace(record, source=ControlSource.SAFE_CONTROL, control=tuple(float(c) for c in control))
        inner.records[-1] = record
        return control, record

    def one_step_safe(self, next_state: np.ndarray, level: float = 0.0) -> bool:
        """V >= ``level`` at ``next_state`` with the agent moved anywhere on its one-period circle (and not at all)."""
        states = np.repeat(next_state[None, :], len(self._displacements), axis=0)
        states[:, list(self.axes)] -= self._displacements
        values, _ = self.inner.value_function.values_and_gradients(states, extrapolate=True)
        return bool(np.all(np.isfinite(values)) and np.min(values) >= level)
