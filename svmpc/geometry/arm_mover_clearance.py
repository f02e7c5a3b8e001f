"""Clearances between an arm's collision spheres and moving obstacles grown by their reach.

For sphere s (centre c_s(q), radius r_s) and mover o observed at p_o with speed bound v_o, the pair
clearance after ``growth_time`` s is d_o(c_s(q); p_o) - r_s - v_o * growth_time: the signed distance
between the sphere and everything the mover can reach in that time (a capsule or sphere grown by
v_o * growth_time, :mod:`svmpc.geometry.moving_obstacles`).  Its Jacobian is grad d_o^T J_s(q), as
for the static obstacles (:mod:`svmpc.geometry.arm_collision`).  Pairs are sphere-major: row
s * k + o is sphere s against mover o.
"""

from __future__ import annotations

import numpy as np

from svmpc.geometry.arm_spheres import _SKEW9, SphereModel
from svmpc.geometry.moving_obstacles import MoverObservations


class ArmMoverClearance:
    """Sphere-mover clearances of an arm (m spheres, k movers), read from the movers' current observations."""

    def __init__(self, spheres: SphereModel, observations: MoverObservations) -> None:
        self.spheres = spheres
        self.observations = observations
        self._radii = spheres.radii()
        self._m, self._k = spheres.size, observations.count
        self._mask3 = spheres.mask[:, None, :]

    @property
    def pair_count(self) -> int:
        """m * k."""
        return self._m * self._k

    def pair_distances(self, q: np.ndarray, growth_time: float = 0.0) -> np.ndarray:
        """(m, k) clearances at q against the movers grown by ``growth_time`` s of their speed bound."""
        centers = self.spheres.centers(q).T
        return self.observations.distances(centers, growth_time).T - self._radii[:, None]

    def pair_distances_along(self, configurations: np.ndarray, growth_times: np.ndarray) -> np.ndarray:
        """(T, m, k) clearances at T configurations (T, nq), sample t against the movers grown by
        ``growth_times[t]`` s (a braking path's samples)."""
        centers = self.spheres.centers_along(configurations)  # (3, T * m), sample-major
        count = centers.shape[1] // self._m
        times = np.repeat(np.asarray(growth_times, dtype=float), self._m)
        distances = self.observations.distances(centers, times)  # (k, T * m)
        return (distances.T - np.tile(self._radii, count)[:, None]).reshape(count, self._m, self._k)

    def pair_distances_and_jacobians(self, q: np.ndarray, growth_time: float = 0.0
                                     ) -> tuple[np.ndarray, np.ndarray]:
        """Clearances (m*k,) and their Jacobians d/dq (m*k, nv), sphere-major rows."""
        centers, spatial = self.spheres.centers_and_spatial_jacobian(q)  # (3, m), (6, nv)
        distances, gradient = self.observations.distances(centers, growth_time, gradient=True)  # (k, m), (k, 3, m)
        m, nv = self._m, spatial.shape[1]
        velocity = spatial[:3] - ((centers.T @ _SKEW9).reshape(3 * m, 3) @ spatial[3:]).reshape(m, 3, nv)
        velocity *= self._mask3
        rows = np.matmul(gradient.transpose(2, 0, 1), velocity).reshape(self.pair_count, nv)
        return (distances.T - self._radii[:, None]).reshape(-1), rows
