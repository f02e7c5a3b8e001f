"""A minimal closed-loop rollout of a controller on the Dubins plant (tests and benchmark).

The plant is ``DubinsCar.rk4_step`` (RK4, 4 substeps, speed clamped) and
failure is checked with ``PlanarFailureSet.margin < 0`` after every step.  The
simulation layer generalises this; here it stays minimal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svmpc.control.mpc_controller import MpcController
from svmpc.control.step_record import StepRecord
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet


@dataclass(frozen=True)
class Rollout:
    """States (steps+1, 4), the step records, and whether / when the failure set was entered."""

    states: np.ndarray
    records: tuple[StepRecord, ...]
    failed: bool
    failure_step: int | None
    min_margin: float

    @property
    def fallback_count(self) -> int:
        return sum(1 for r in self.records if r.used_fallback)


def run_dubins_rollout(
    controller: MpcController,
    car: DubinsCar,
    failure_set: PlanarFailureSet,
    initial_state: np.ndarray,
    steps: int,
    stop_on_failure: bool = True,
) -> Rollout:
    """Run ``steps`` MPC steps from ``initial_state`` (the controller is reset first)."""
    controller.reset()
    x = car.check_state(initial_state).copy()
    dt = controller.settings.time_step
    states = [x]
    failure_step = None
    min_margin = failure_set.margin(x[0], x[1])
    for k in range(steps):
        u, _ = controller.step(x)
        x = car.rk4_step(x, u, dt, substeps=4)
        states.append(x)
        margin = failure_set.margin(x[0], x[1])
        min_margin = min(min_margin, margin)
        if margin < 0.0 and failure_step is None:
            failure_step = k + 1
            if stop_on_failure:
                break
    return Rollout(np.array(states), tuple(controller.records), failure_step is not None, failure_step, min_margin)
