"""Test doubles for the control tests (no tests here): an analytic braking value function.

For an arena without obstacles, braking straight at full deceleration is one
admissible policy; the minimum over that trajectory of the wall margins is

    V(x) = min over walls of  margin_wall(p) - max(n_wall . (cos th, sin th), 0) v^2 / (2 a)

(n_wall the outward wall normal), a sound inner approximation of the safe set,
and braking keeps every term constant, so ``safe_control`` = full braking.
"""

from __future__ import annotations

import math

import numpy as np

from svmpc.geometry import Arena
from svmpc.errors import StateError


class BrakingValueFunction:
    """Analytic value function of the braking policy against the arena walls only."""

    state_dim = 4

    def __init__(self, arena: Arena, max_acceleration: float):
        self.arena = arena
        self.max_acceleration = max_acceleration

    def _terms(self, x: np.ndarray) -> list[tuple[float, np.ndarray]]:
        px, py, th, v = (float(c) for c in x)
        a = self.max_acceleration
        c, s = math.cos(th), math.sin(th)
        stop = v * v / (2.0 * a)
        out = []
        for margin, dmargin, proj, dproj in (
            (self.arena.x_max - px, (-1.0, 0.0), c, -s),
            (px - self.arena.x_min, (1.0, 0.0), -c, s),
            (self.arena.y_max - py, (0.0, -1.0), s, c),
            (py - self.arena.y_min, (0.0, 1.0), -s, -c),
        ):
            active = proj > 0.0
            value = margin - (proj * stop if active else 0.0)
            grad = np.array(
                [dmargin[0], dmargin[1], -dproj * stop if active else 0.0, -proj * v / a if active else 0.0]
            )
            out.append((value, grad))
        return out

    def _check(self, state: np.ndarray) -> np.ndarray:
        x = np.asarray(state, dtype=float)
        if x.shape != (4,) or not np.all(np.isfinite(x)):
            raise StateError(f"bad state {x!r}")
        return x

    def value(self, state: np.ndarray) -> float:
        return min(v for v, _ in self._terms(self._check(state)))

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        return min(self._terms(self._check(state)), key=lambda t: t[0])

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        self._check(state)
        return np.array([0.0, -self.max_acceleration])
