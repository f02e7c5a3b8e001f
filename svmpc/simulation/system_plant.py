"""The simulated plant of any scenario: RK4 with substeps per control period, saturation, failure margin."""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.disturbance_models import DisturbanceDraw, disturbed_plant
from svmpc.systems.dense_path import DENSE_SAMPLES, rk4_dense_path

PLANT_SUBSTEPS = 4  # RK4 substeps per control period; the MPC's model is one Euler step
REFEREES = ("continuous", "none")  # a planar study's second judge: l along the continuous path, or none


def check_referee(referee: str, choices: tuple[str, ...] = REFEREES) -> str:
    """``referee`` if it is one of ``choices``, else ConfigError."""
    from svmpc.errors import ConfigError

    if referee not in choices:
        raise ConfigError(f"--referee must be one of {', '.join(choices)}, got {referee!r}")
    return referee


def scenario_plant(scenario: Scenario, substeps: int = PLANT_SUBSTEPS, draw: DisturbanceDraw | None = None,
                   adversary: Any | None = None, referee: str = "continuous") -> Plant:
    """Zero-order-hold control, RK4 with ``substeps`` substeps, saturated axes clamped, l(x) after each step.

    RK4 is more accurate than the MPC's Euler model, so the model mismatch is real.  With a
    ``draw``, a bounded rate disturbance is added (``adversary``: the value whose gradient the
    worst case follows).  ``referee`` "continuous" also judges l along the path between the
    samples (:mod:`svmpc.systems.dense_path`); the states are the same either way.
    """
    system, failure, dt = scenario.system, scenario.failure, scenario.task.time_step
    check_referee(referee)
    description = f"RK4, {substeps} substeps of {dt / substeps * 1e3:g} ms, saturated axes clamped"
    judged, words = None, ""
    if referee == "continuous":
        words = (f"l(x) along the plant's path every {dt / substeps / DENSE_SAMPLES * 1e3:.3g} ms "
                 f"(RK4's cubic Hermite dense output)")

        def judged(x: np.ndarray, u: np.ndarray, disturbance: np.ndarray | None = None) -> tuple[np.ndarray, float]:
            path = rk4_dense_path(system, x, u, dt, substeps, disturbance)
            return path.end, float(np.min(failure.margin_grid(path.samples)))

    if draw is not None and not draw.disturbance.is_zero:
        return disturbed_plant(lambda x, u, disturbance: system.rk4_step(x, u, dt, substeps, disturbance),
                               failure.margin, draw, adversary, description, judged, words)
    return Plant(step=lambda x, u: system.rk4_step(x, u, dt, substeps=substeps),
                 failure_margin=failure.margin, description=description,
                 refereed_step=judged, referee=words)
