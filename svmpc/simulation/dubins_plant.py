"""The simulated Dubins car: RK4 with substeps per control period, failure margin l."""

from __future__ import annotations

from svmpc.simulation.closed_loop import Plant
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet

PLANT_SUBSTEPS = 4  # RK4 substeps per control period; the MPC's model is one Euler step


def dubins_plant(car: DubinsCar, failure_set: PlanarFailureSet, time_step: float,
                 substeps: int = PLANT_SUBSTEPS) -> Plant:
    """Zero-order-hold control, RK4 with ``substeps`` substeps, speed clamped to its limits.

    RK4 is more accurate than the MPC's Euler model, so the model mismatch is
    real and shows up honestly in the results.
    """
    return Plant(
        step=lambda x, u: car.rk4_step(x, u, time_step, substeps=substeps),
        failure_margin=lambda x: failure_set.margin(x[0], x[1]),
        description=f"RK4, {substeps} substeps of {time_step / substeps * 1e3:g} ms, speed clamped",
    )
