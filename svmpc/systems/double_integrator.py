"""A 1D double integrator facing a wall: the analytic validation case of the HJ solver.

State x = (p, v), control u = a with |a| <= a_max, p' = v, v' = a, speed in
[-v_max, v_max].  Failure is p >= wall, so l(x) = wall - p.  Braking at full
deceleration is optimal, so the converged safety value is known in closed form:

    V_s(p, v) = wall - p - max(v, 0)^2 / (2 a_max).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis


class DoubleIntegrator(ControlAffineSystem):
    """p' = v, v' = a, |a| <= max_acceleration, |v| <= max_speed, wall at p = wall."""

    state_dim = 2
    control_dim = 1

    def __init__(self, max_acceleration: float, max_speed: float, wall: float):
        self.max_acceleration = max_acceleration
        self.max_speed = max_speed
        self.wall = wall
        self.saturated_axes = (SaturatedAxis(1, 0, -max_speed, max_speed),)

    @property
    def control_lower(self) -> np.ndarray:
        return np.array([-self.max_acceleration])

    @property
    def control_upper(self) -> np.ndarray:
        return np.array([self.max_acceleration])

    def drift(self, state: Any, xp: Any = np) -> Any:
        v = state[..., 1]
        return xp.stack([v, xp.zeros_like(v)], axis=-1)

    def control_matrix(self, state: Any, xp: Any = np) -> Any:
        return xp.array([[0.0], [1.0]])

    def failure_margin(self, states: Any) -> Any:
        """l(x) = wall - p (negative past the wall)."""
        return self.wall - states[..., 0]

    def analytic_safety_value(self, states: np.ndarray) -> np.ndarray:
        """Closed-form converged safety value V_s(p, v)."""
        p, v = states[..., 0], states[..., 1]
        return self.wall - p - np.maximum(v, 0.0) ** 2 / (2.0 * self.max_acceleration)
