"""Failure set in the plane: outside the arena walls or inside any circular obstacle.

l(x) = min( px - x_min, x_max - px, py - y_min, y_max - py,
            min_i ||p - c_i|| - r_i ).
Its sign is exact (l < 0 exactly on the failure set) and outside the failure
set it is the exact Euclidean distance to it; inside it is a lower bound of
the depth.  It depends on the position only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svmpc.config.dubins_scenario import ArenaConfig, CircleObstacle, DubinsScenario


@dataclass(frozen=True)
class PlanarFailureSet:
    """Walls (an axis-aligned box the car must stay inside) and circular obstacles."""

    arena: ArenaConfig
    obstacles: tuple[CircleObstacle, ...]

    @classmethod
    def from_scenario(cls, scenario: DubinsScenario) -> "PlanarFailureSet":
        return cls(scenario.arena, scenario.obstacles)

    def margin(self, px: float, py: float) -> float:
        """l at one position (scalar code: this runs at every simulated step)."""
        a = self.arena
        value = min(px - a.x_min, a.x_max - px, py - a.y_min, a.y_max - py)
        for obstacle in self.obstacles:
            cx, cy = obstacle.center
            value = min(value, math.hypot(px - cx, py - cy) - obstacle.radius)
        return value

    def margin_grid(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """l evaluated elementwise on arrays of positions."""
        a = self.arena
        value = np.minimum.reduce([px - a.x_min, a.x_max - px, py - a.y_min, a.y_max - py])
        for obstacle in self.obstacles:
            cx, cy = obstacle.center
            value = np.minimum(value, np.hypot(px - cx, py - cy) - obstacle.radius)
        return value

    def obstacle_residuals(self, px: float, py: float) -> list[float]:
        """||p - c_i|| - r_i for every obstacle (the MPC's per-obstacle rows)."""
        return [math.hypot(px - o.center[0], py - o.center[1]) - o.radius for o in self.obstacles]

    def contains(self, px: float, py: float) -> bool:
        """True when the position is in the failure set (l < 0)."""
        return self.margin(px, py) < 0.0
