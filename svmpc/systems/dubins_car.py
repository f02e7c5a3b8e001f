"""The 4D Dubins car: x = (px, py, theta, v), u = (turn rate, acceleration)."""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.config.dubins_scenario import VehicleConfig
from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis


class DubinsCar(ControlAffineSystem):
    """px' = v cos(theta), py' = v sin(theta), theta' = u1, v' = u2 with v in [v_min, v_max]."""

    state_dim = 4
    control_dim = 2
    periodic_axes = (2,)

    def __init__(self, vehicle: VehicleConfig):
        self.vehicle = vehicle
        self.saturated_axes = (SaturatedAxis(3, 1, vehicle.min_speed, vehicle.max_speed),)
        self._lower = np.array([-vehicle.max_turn_rate, -vehicle.max_acceleration])
        self._upper = np.array([vehicle.max_turn_rate, vehicle.max_acceleration])

    @property
    def control_lower(self) -> np.ndarray:
        return self._lower

    @property
    def control_upper(self) -> np.ndarray:
        return self._upper

    def drift(self, state: Any, xp: Any = np) -> Any:
        theta, v = state[..., 2], state[..., 3]
        zero = xp.zeros_like(v)
        return xp.stack([v * xp.cos(theta), v * xp.sin(theta), zero, zero], axis=-1)

    def control_matrix(self, state: Any, xp: Any = np) -> Any:
        return xp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
