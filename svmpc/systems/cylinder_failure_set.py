"""Failure set of the arm: end effector inside a vertical cylinder, or a joint past its range.

Cylinder C = {p : ||p_xy - c|| <= R, z_min <= z <= z_max}.  Its signed distance
is d(p) = ||(max(d_r, 0), max(d_z, 0))|| outside and max(d_r, d_z) inside, with
d_r = ||p_xy - c|| - R and d_z = max(z_min - z, z - z_max): exact, 1-Lipschitz,
negative exactly inside C.  The arm's l combines it by min with the joint-range
margins q_i - q_lo_i and q_hi_i - q_i (rad; a different unit, but only the sign
and the min matter for the set {l >= 0}).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svmpc.config.kuka_scenario import CylinderObstacle


@dataclass(frozen=True)
class CylinderFailureSet:
    """Signed distance of a point to a vertical cylinder, with its gradient."""

    cylinder: CylinderObstacle

    def signed_distance(self, p: np.ndarray) -> float:
        """d(p) (metres); < 0 exactly inside the cylinder."""
        return self.signed_distance_and_gradient(p)[0]

    def signed_distance_and_gradient(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """d(p) and dd/dp (a unit vector where d is differentiable)."""
        c = self.cylinder
        dx, dy = float(p[0]) - c.center[0], float(p[1]) - c.center[1]
        rho = math.hypot(dx, dy)
        d_r = rho - c.radius
        if rho > 1e-12:
            g_r = np.array([dx / rho, dy / rho, 0.0])
        else:
            g_r = np.array([1.0, 0.0, 0.0])
        z = float(p[2])
        if z - c.z_max >= c.z_min - z:
            d_z, g_z = z - c.z_max, np.array([0.0, 0.0, 1.0])
        else:
            d_z, g_z = c.z_min - z, np.array([0.0, 0.0, -1.0])
        if d_r > 0.0 and d_z > 0.0:
            dist = math.hypot(d_r, d_z)
            return dist, (d_r * g_r + d_z * g_z) / dist
        if d_r >= d_z:
            return d_r, g_r
        return d_z, g_z

    def contains(self, p: np.ndarray) -> bool:
        """True when the point is inside the cylinder."""
        return self.signed_distance(p) < 0.0


def joint_margins(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 12 joint-range margins (q - lower, upper - q), >= 0 inside the range."""
    return np.concatenate([q - lower, upper - q])
