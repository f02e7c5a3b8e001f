"""The simulated plant of any scenario: RK4 with substeps per control period, saturation, failure margin."""

from __future__ import annotations

from typing import Any

from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.disturbance_models import DisturbanceDraw, disturbed_plant

PLANT_SUBSTEPS = 4  # RK4 substeps per control period; the MPC's model is one Euler step


def scenario_plant(scenario: Scenario, substeps: int = PLANT_SUBSTEPS, draw: DisturbanceDraw | None = None,
                   adversary: Any | None = None) -> Plant:
    """Zero-order-hold control, RK4 with ``substeps`` substeps, saturated axes clamped, l(x) after each step.

    RK4 is more accurate than the MPC's Euler model, so the model mismatch is real.  With a
    ``draw``, a bounded rate disturbance is added (``adversary``: the value whose gradient the
    worst case follows).
    """
    system, failure, dt = scenario.system, scenario.failure, scenario.task.time_step
    description = f"RK4, {substeps} substeps of {dt / substeps * 1e3:g} ms, saturated axes clamped"
    if draw is not None and not draw.disturbance.is_zero:
        return disturbed_plant(lambda x, u, disturbance: system.rk4_step(x, u, dt, substeps, disturbance),
                               failure.margin, draw, adversary, description)
    return Plant(step=lambda x, u: system.rk4_step(x, u, dt, substeps=substeps),
                 failure_margin=failure.margin, description=description)
