"""Closed-loop rollout of any controller on any plant.

The controller plans from the measured state and returns the control to apply
(and a record); the plant integrates the true dynamics over one control
period; the failure margin l is checked on the simulated state after every
step (and at the start).  A plant with a *referee* also reports the smallest l
along its continuous path between those samples (a stricter judge than the
controller's own samples).  Nothing here knows about a particular robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np


class Controller(Protocol):
    """What the closed loop needs from a controller (e.g. :class:`svmpc.control.MpcController`)."""

    records: list

    def reset(self) -> None: ...

    def step(self, state: np.ndarray) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class Plant:
    """The simulated system: one control period of true dynamics and the failure margin.

    ``refereed_step(x, u)`` (optional) returns the same next state as ``step`` and the smallest
    failure margin along the path in between (the referee's verdict on that period);
    ``referee`` says in words what that referee checks.
    """

    step: Callable[[np.ndarray, np.ndarray], np.ndarray]
    failure_margin: Callable[[np.ndarray], float]
    description: str = ""
    refereed_step: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, float]] | None = None
    referee: str = ""


@dataclass(frozen=True)
class RolloutResult:
    """Executed trajectory, controls, per-step records and the safety outcome."""

    states: np.ndarray
    controls: np.ndarray
    records: tuple
    failed: bool
    failure_step: int | None
    min_margin: float
    cost: float
    metadata: dict = field(default_factory=dict)
    # the plant's referee (None: not refereed): the smallest l along the continuous path, and the
    # first step whose path entered the failure set (the samples may all be outside it)
    referee_min_margin: float | None = None
    referee_failure_step: int | None = None

    @property
    def referee_failed(self) -> bool | None:
        """Whether the referee saw the path enter the failure set (None: not refereed)."""
        return None if self.referee_min_margin is None else self.referee_failure_step is not None

    @property
    def fallback_count(self) -> int:
        return sum(1 for r in self.records if getattr(r, "used_fallback", False))


def run_closed_loop(
    controller: Controller,
    plant: Plant,
    initial_state: np.ndarray,
    steps: int,
    running_cost: Callable[[np.ndarray, np.ndarray], float] | None = None,
    stop_on_failure: bool = True,
    before_step: Callable[[int, np.ndarray, Controller], None] | None = None,
    stop_when: Callable[[int, np.ndarray], bool] | None = None,
    after_step: Callable[[int, np.ndarray, Controller], None] | None = None,
) -> RolloutResult:
    """Run ``steps`` control periods from ``initial_state`` (the controller is reset first).

    ``running_cost(x, u)`` is summed over the executed steps.  ``before_step`` is
    called before each step (e.g. to swap the task mid-rollout).  ``after_step(k, x,
    controller)`` is called after each step k (1-based count of steps done) with the
    stepped state (e.g. to record a path or the plan).  ``stop_when(k, x)`` is asked
    after that: True ends the rollout early (e.g. a task that is done).
    """
    controller.reset()
    x = np.array(initial_state, dtype=float)
    states, controls = [x.copy()], []
    min_margin = float(plant.failure_margin(x))
    failure_step = 0 if min_margin < 0.0 else None
    cost = 0.0
    refereed = plant.refereed_step is not None
    referee_min, referee_failure = (min_margin, failure_step) if refereed else (None, None)
    for k in range(steps):
        if failure_step is not None and stop_on_failure:
            break
        if before_step is not None:
            before_step(k, x, controller)
        u, _ = controller.step(x)
        if running_cost is not None:
            cost += float(running_cost(x, u))
        if plant.refereed_step is not None:
            x, along = plant.refereed_step(x, u)
            referee_min = min(referee_min, float(along))  # type: ignore[type-var]
            if along < 0.0 and referee_failure is None:
                referee_failure = k + 1
        else:
            x = plant.step(x, u)
        states.append(x.copy())
        controls.append(np.array(u, dtype=float))
        margin = float(plant.failure_margin(x))
        min_margin = min(min_margin, margin)
        if margin < 0.0 and failure_step is None:
            failure_step = k + 1
        if refereed and margin < referee_min:  # the referee's path holds the samples too
            referee_min = margin
            if margin < 0.0 and referee_failure is None:
                referee_failure = k + 1
        if after_step is not None:
            after_step(k + 1, x, controller)
        if stop_when is not None and stop_when(k + 1, x):
            break
    return RolloutResult(
        states=np.array(states),
        # a start already in the failure set runs no step (stop_on_failure): no controls, no columns
        controls=np.array(controls).reshape(len(controls), -1) if controls else np.zeros((0, 0)),
        records=tuple(controller.records),
        failed=failure_step is not None,
        failure_step=failure_step,
        min_margin=min_margin,
        cost=cost,
        referee_min_margin=referee_min,
        referee_failure_step=referee_failure,
    )
