"""Distances between the arm's spheres and 3-D obstacles, with Jacobians for MPC rows.

For sphere s (centre c_s(q), radius r_s) and obstacle k (signed distance d_k),
the pair distance is d_k(c_s(q)) - r_s: the exact signed distance between
the sphere and the obstacle when they are apart, and negative when they
overlap.  Its Jacobian is grad d_k(c_s)^T J_s(q).  Each obstacle is evaluated
on all m centres in one vectorised call; there is no Python loop over pairs.
Pairs are ordered sphere-major: row s * k + o is sphere s against obstacle o.
"""

from __future__ import annotations

import numpy as np

# Levi-Civita symbol as a (9, 3) matrix: (c x g)_i = sum_jk eps_ijk c_j g_k = (outer(c, g).ravel() @ _EPS9)_i
_EPS9 = np.zeros((9, 3))
for _i, _j, _k, _sign in ((0, 1, 2, 1.0), (0, 2, 1, -1.0), (1, 2, 0, 1.0), (1, 0, 2, -1.0), (2, 0, 1, 1.0),
                          (2, 1, 0, -1.0)):
    _EPS9[3 * _j + _k, _i] = _sign

from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import SphereModel
from svmpc.geometry.solid_shapes import SolidShape


class ArmCollision:
    """Sphere-obstacle pair distances of an arm (m spheres, k obstacles)."""

    def __init__(self, spheres: SphereModel, obstacles: tuple[SolidShape, ...] | list[SolidShape]) -> None:
        obstacles = tuple(obstacles)
        if not obstacles:
            raise ConfigError("arm collision: needs at least one obstacle")
        for shape in obstacles:
            if not hasattr(shape, "signed_distance_and_gradient"):
                raise ConfigError(f"arm collision: {type(shape).__name__} is not a solid shape")
        self.spheres = spheres
        self.obstacles = obstacles
        self._radii = spheres.radii()
        self._m, self._k = spheres.size, len(obstacles)
        self._distances = np.empty((self._m, self._k))
        # per pair: [gradient g (3), outer(c, g) (9)]; its row times [J_lin; _EPS9 @ J_ang] is g . (v + w x c)
        self._buffer = np.empty((self._m, self._k, 12))
        self._pair_mask = np.repeat(spheres.mask, self._k, axis=0)  # (m*k, nv)

    @property
    def pair_count(self) -> int:
        """m * k."""
        return self._m * self._k

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """(m, k) distances d_k(c_s(q)) - r_s (m)."""
        centers = self.spheres.centers(q).T
        for o, shape in enumerate(self.obstacles):
            self._distances[:, o] = shape._distance(centers)
        return self._distances - self._radii[:, None]

    def pair_distances_along(self, configurations: np.ndarray) -> np.ndarray:
        """(T, m, k) pair distances at T configurations (T, nq), one vectorised call per obstacle."""
        centers = self.spheres.centers_along(configurations)
        count = centers.shape[1] // self._m
        out = np.empty((count * self._m, self._k))
        for o, shape in enumerate(self.obstacles):
            out[:, o] = shape._distance(centers)
        return out.reshape(count, self._m, self._k) - self._radii[None, :, None]

    def pair_distances_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pair distances (m*k,) and their Jacobians d/dq (m*k, nv), sphere-major rows."""
        centers, spatial = self.spheres.centers_and_spatial_jacobian(q)  # (3, m), (6, nv)
        buffer = self._buffer
        for o, shape in enumerate(self.obstacles):
            self._distances[:, o], gradient = shape._distance_and_gradient(centers)
            buffer[:, o, :3] = gradient.T
        np.multiply(centers.T[:, None, :, None], buffer[:, :, None, :3],
                    out=buffer[:, :, 3:].reshape(self._m, self._k, 3, 3))
        contraction = np.vstack([spatial[:3], _EPS9 @ spatial[3:]])  # (12, nv)
        rows = (buffer.reshape(self.pair_count, 12) @ contraction) * self._pair_mask
        return (self._distances - self._radii[:, None]).reshape(-1), rows

    def min_distance_and_gradient(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """The smallest pair distance and its gradient d/dq (nv,) (of the first closest pair on ties)."""
        distances, rows = self.pair_distances_and_jacobians(q)
        best = int(np.argmin(distances))
        return float(distances[best]), rows[best].copy()

    def closest_pair(self, q: np.ndarray) -> tuple[int, int, float]:
        """(sphere index, obstacle index, distance) of the closest pair."""
        distances = self.pair_distances(q)
        s, o = np.unravel_index(int(np.argmin(distances)), distances.shape)
        return int(s), int(o), float(distances[s, o])
