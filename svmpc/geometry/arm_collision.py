"""Distances between the arm's spheres and 3-D obstacles, with Jacobians for MPC rows.

For sphere s (centre c_s(q), radius r_s) and obstacle k (signed distance d_k),
the pair distance is d_k(c_s(q)) - r_s: the exact signed distance between
the sphere and the obstacle when they are apart, and negative when they
overlap.  Its Jacobian is grad d_k(c_s)^T J_s(q).  Every box, sphere, capsule,
cylinder and plane is evaluated on all m centres in one fused, batched numpy
expression (SolidFamily: each as a rounded box in its own frame), so the
numpy call count per MPC node does not grow with the obstacles; other shapes
get one call each.  The ``*_reference`` methods are the per-obstacle path
(each shape's own kernel), kept to check the fused one against (to 1e-12).
Pairs are ordered sphere-major: row s * k + o is sphere s against obstacle o.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

# Levi-Civita symbol as a (9, 3) matrix: (c x g)_i = sum_jk eps_ijk c_j g_k = (outer(c, g).ravel() @ _EPS9)_i
_EPS9 = np.zeros((9, 3))
for _i, _j, _k, _sign in ((0, 1, 2, 1.0), (0, 2, 1, -1.0), (1, 2, 0, 1.0), (1, 0, 2, -1.0), (2, 0, 1, 1.0),
                          (2, 1, 0, -1.0)):
    _EPS9[3 * _j + _k, _i] = _sign

from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import _SKEW9, SphereModel
from svmpc.geometry.solid_shapes import AXIS_EPS, Capsule, Cylinder, HalfSpace, OrientedBox, SolidShape, Sphere

if TYPE_CHECKING:
    from svmpc.geometry.self_collision import SelfCollision


class SolidFamily:
    """Every box, sphere, capsule, cylinder and plane at once, as a rounded box in its own frame.

    In obstacle o's frame (columns of R_o, origin t_o) a point has coordinates
    l = R_o^T p - t_o; a cylinder replaces (l_x, l_y) by (rho, l_y) with rho
    the radial distance.  The excess e = max(|l| - h, l - h_signed) per axis
    (h_signed = inf but for a plane's z, where it is 0: a plane's excess is its
    signed height, the other axes' -inf), outside the distance is
    |max(e, 0)| and inside max(e), minus the rounding radius:

    - box: h = half extents; sphere: h = 0, rounded by its radius (frame I);
      capsule: h = (0, 0, length / 2) rounded by its radius (frame: its
      perpendicular, axis x perpendicular, axis); cylinder: h = (radius, inf,
      half length) in (rho, -, axial); plane: h = (inf, inf, inf), z signed.
    - Gradient: outside max(e, 0) / |max(e, 0)|, inside the nearest face's
      axis (the first on ties: a cylinder's radial one), signed as l (a plane's
      always +), mapped back by R_o (a cylinder's radial axis is l_xy / rho).
      Within AXIS_EPS of a sphere's centre or a capsule's segment it is the
      frame's first column, on a cylinder's axis the radial axis is its
      perpendicular, as the shapes' own kernels (svmpc.geometry.solid_shapes).
    """

    def __init__(self, shapes: list[SolidShape]) -> None:
        frames, origins, halves, signed, rounding = [], [], [], [], []
        inf = np.inf
        for shape in shapes:
            if isinstance(shape, OrientedBox):
                frame, centre, half, radius = shape._r, shape._c, shape._h[:, 0], 0.0
            elif isinstance(shape, Sphere):
                frame, centre, half, radius = np.eye(3), shape._c[:, 0], np.zeros(3), shape.radius
            elif isinstance(shape, Capsule):
                e = shape._e[:, 0]
                length = float(np.sqrt(e @ e))
                axis, perp = e / length, shape._perp[:, 0]
                frame = np.column_stack([perp, np.cross(axis, perp), axis])
                centre, half, radius = shape._a[:, 0] + 0.5 * e, np.array([0.0, 0.0, 0.5 * length]), shape.radius
            elif isinstance(shape, Cylinder):
                axis, perp = shape._a[:, 0], shape._perp[:, 0]
                frame = np.column_stack([perp, np.cross(axis, perp), axis])
                centre, half, radius = shape._c[:, 0], np.array([shape.radius, inf, shape.half_length]), 0.0
            else:  # HalfSpace
                normal = shape._n[:, 0]
                perp = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
                perp = perp - perp.dot(normal) * normal
                perp /= np.linalg.norm(perp)
                frame = np.column_stack([perp, np.cross(normal, perp), normal])
                centre, half, radius = shape.offset * normal, np.full(3, inf), 0.0
            frames.append(frame)
            origins.append(frame.T @ centre)
            halves.append(half)
            signed.append([inf, inf, 0.0 if isinstance(shape, HalfSpace) else inf])
            rounding.append(radius)
        k = len(shapes)
        self.size = k
        self._r = np.array(frames)  # (k, 3, 3)
        self._rt3 = np.ascontiguousarray(self._r.transpose(0, 2, 1)).reshape(3 * k, 3)
        self._t = np.array(origins)[:, :, None]  # (k, 3, 1)
        self._h = np.array(halves)[:, :, None]
        self._h_signed = np.array(signed)[:, :, None]
        self._planes = bool(np.isfinite(self._h_signed).any())
        # a plane's gradient is +normal on both sides: its sign source is shifted to +inf
        self._sign_bias = np.where(np.isfinite(self._h_signed), np.inf, 0.0)
        self._rounding = np.array(rounding)[:, None]  # (k, 1)
        self._rounded = self._rounding > 0.0
        self._eps = np.where(self._rounded, AXIS_EPS, 0.0)
        self._first = self._r[:, :, :1]  # (k, 3, 1)
        self._radial = np.array([isinstance(shape, Cylinder) for shape in shapes])[:, None]  # (k, 1)
        self._cylinders = bool(self._radial.any())

    def arrays(self) -> dict[str, np.ndarray]:
        """The family's numbers, one row per obstacle (the compiled rows' input, svmpc.control.native_arm_rows):
        frames (k, 9) row-major, origins, halves and signed halves (k, 3), rounding and radial (k,)."""
        return {
            "frames": self._r.reshape(self.size, 9).copy(),
            "origins": self._t[:, :, 0].copy(),
            "halves": self._h[:, :, 0].copy(),
            "signed_halves": self._h_signed[:, :, 0].copy(),
            "rounding": self._rounding[:, 0].copy(),
            "radial": self._radial[:, 0].astype(float),
        }

    def _excess(self, p: np.ndarray) -> tuple[np.ndarray, ...]:
        local = (self._rt3 @ p).reshape(self.size, 3, -1) - self._t  # (k, 3, n)
        radial = None
        if self._cylinders:
            xy = local[:, :2].copy()  # a copy: local[:, 0] becomes rho
            rho = np.hypot(xy[:, 0], xy[:, 1])
            radial = (rho, xy)
            local[:, 0] = np.where(self._radial, rho, xy[:, 0])
        excess = np.abs(local) - self._h
        if self._planes:
            np.maximum(excess, local - self._h_signed, out=excess)
        return local, excess, radial

    def distance(self, p: np.ndarray) -> np.ndarray:
        _, excess, _ = self._excess(p)
        positive = np.maximum(excess, 0.0)
        outside = np.sqrt(np.einsum("kin,kin->kn", positive, positive))
        return outside + np.minimum(excess.max(axis=1), 0.0) - self._rounding  # inside: outside = 0

    def distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local, excess, radial = self._excess(p)
        positive = np.maximum(excess, 0.0)
        outside = np.sqrt(np.einsum("kin,kin->kn", positive, positive))
        inside = outside <= self._eps  # boxes, cylinders, planes: outside == 0
        face = _AXES == excess.argmax(axis=1)[:, None, :]
        sign = local + self._sign_bias if self._planes else local
        grad = np.copysign(np.where(inside[:, None, :], face, positive / np.where(inside, 1.0, outside)[:, None, :]),
                           sign)
        if radial is not None:  # a cylinder's radial axis: (x, y) / rho, or its perpendicular (frame x) on the axis
            rho, xy = radial
            unit = (rho > AXIS_EPS) & self._radial
            scale = grad[:, 0] / np.where(unit, rho, np.inf)  # g_rho / rho, 0 where not a radial unit
            grad[:, :2] = np.where(unit[:, None, :], scale[:, None, :] * xy, grad[:, :2])
        grad = self._r @ grad
        distance = outside + np.minimum(excess.max(axis=1), 0.0) - self._rounding  # inside: outside = 0
        degenerate = inside & self._rounded
        if degenerate.any():
            grad = np.where(degenerate[:, None, :], self._first, grad)
        return distance, grad


class _OtherFamily:
    """Any other solid shape, one call each (its own column kernels)."""

    def __init__(self, shapes: list[SolidShape]) -> None:
        self.size = len(shapes)
        self._shapes = shapes

    def distance(self, p: np.ndarray) -> np.ndarray:
        return np.array([shape._distance(p) for shape in self._shapes])

    def distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        parts = [shape._distance_and_gradient(p) for shape in self._shapes]
        return np.array([d for d, _ in parts]), np.array([g for _, g in parts])


_AXES = np.arange(3)[None, :, None]


def _families(obstacles: tuple[SolidShape, ...]) -> list[tuple[np.ndarray, object]]:
    """(obstacle indices, kernel): one for every box, sphere, capsule, cylinder and plane, one for the rest."""
    solid = [o for o, shape in enumerate(obstacles) if type(shape) in (OrientedBox, Sphere, Capsule, Cylinder, HalfSpace)]
    other = [o for o in range(len(obstacles)) if o not in solid]
    families = [(np.array(index), kernel([obstacles[o] for o in index]))
                for kernel, index in ((SolidFamily, solid), (_OtherFamily, other)) if index]
    return families


class ArmCollision:
    """Sphere-obstacle pair distances of an arm (m spheres, k obstacles)."""

    def __init__(self, spheres: SphereModel, obstacles: tuple[SolidShape, ...] | list[SolidShape],
                 self_collision: "SelfCollision | None" = None) -> None:
        """``self_collision``: the arm's sphere pairs kept apart from each other as well (None: no self pairs;
        svmpc.geometry.self_collision); the methods here are the sphere-obstacle pairs only."""
        self.self_collision = self_collision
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
        self._families = _families(obstacles)
        # one family holding every obstacle in order: its outputs are used as they are
        self._single = (self._families[0][1] if len(self._families) == 1
                        and np.array_equal(self._families[0][0], np.arange(self._k)) else None)
        self._family_distances_store = np.empty((self._k, self._m))
        self._family_gradients = np.empty((self._k, 3, self._m))
        self._mask3 = spheres.mask[:, None, :]  # (m, 1, nv)
        # reference path: per pair [g (3), outer(c, g) (9)]; its row times [J_lin; _EPS9 @ J_ang] is g . (v + w x c)
        self._pair_mask = np.repeat(spheres.mask, self._k, axis=0)  # (m*k, nv)

    @property
    def fused_solids(self) -> SolidFamily | None:
        """The one fused kernel holding every obstacle in order, or None when some shape is not a box,
        sphere, capsule, cylinder or plane."""
        return self._single if isinstance(self._single, SolidFamily) else None

    def obstacle_floors(self) -> np.ndarray:
        """(m,) a lower bound of each sphere's nearest sphere-obstacle distance over every configuration.

        A box, sphere, capsule or cylinder's signed distance is >= -(its smallest half extent) - rounding
        everywhere; a plane's is >= its height at the sphere's reach ball's centre less the ball's radius
        (:meth:`~svmpc.geometry.arm_spheres.SphereModel.reach_balls`).  -inf where no bound is known (a shape
        outside the fused family, a chain with a prismatic joint).  The braking value skips the obstacle
        samples of a state whose stop or speed term is already below this (a solver's diverged iterate).
        """
        solids = self.fused_solids
        balls = getattr(self.spheres, "reach_balls", None)
        if solids is None:
            return np.full(self._m, -np.inf)
        # -(smallest half extent) - rounding per obstacle: -inf for a plane, whose half extents are all inf
        floors = np.tile(-solids._h[:, :, 0].min(axis=1) - solids._rounding[:, 0], (self._m, 1))  # (m, k)
        planes = np.isfinite(solids._h_signed[:, 2, 0])
        if planes.any() and balls is not None:
            centres, radii = balls()  # an unbounded ball (radius inf) leaves the plane's floor at -inf
            heights = centres @ solids._r[planes][:, :, 2].T - solids._t[planes][:, 2, 0]  # (m, planes)
            floors[:, planes] = heights - radii[:, None]
        return floors.min(axis=1) - self._radii

    @property
    def pair_count(self) -> int:
        """m * k."""
        return self._m * self._k

    def pair_distances(self, q: np.ndarray) -> np.ndarray:
        """(m, k) distances d_k(c_s(q)) - r_s (m)."""
        centers = self.spheres.centers(q).T
        return np.subtract(self._family_distances(centers).T, self._radii[:, None], order="C")

    def pair_distances_along(self, configurations: np.ndarray) -> np.ndarray:
        """(T, m, k) pair distances at T configurations (T, nq), one vectorised call per obstacle family."""
        centers = self.spheres.centers_along(configurations)
        count = centers.shape[1] // self._m
        out = np.subtract(self._family_distances(centers).T, np.tile(self._radii, count)[:, None], order="C")
        return out.reshape(count, self._m, self._k)

    def pair_distances_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pair distances (m*k,) and their Jacobians d/dq (m*k, nv), sphere-major rows.

        All obstacles of a family (boxes, spheres and capsules; cylinders;
        planes) are evaluated in one batched expression, so the numpy call count
        grows with the families present, not with the obstacles.
        """
        centers, spatial = self.spheres.centers_and_spatial_jacobian(q)  # (3, m), (6, nv)
        if self._single is not None:
            distances, gradient = self._single.distance_and_gradient(centers)  # (k, m), (k, 3, m)
        else:
            distances, gradient = self._family_distances_store, self._family_gradients
            for index, family in self._families:
                distances[index], gradient[index] = family.distance_and_gradient(centers)
        # the centres' velocities v + w x c = J_lin - [c]x J_ang, per sphere (m, 3, nv), masked
        m, nv = self._m, spatial.shape[1]
        velocity = spatial[:3] - ((centers.T @ _SKEW9).reshape(3 * m, 3) @ spatial[3:]).reshape(m, 3, nv)
        velocity *= self._mask3
        rows = np.matmul(gradient.transpose(2, 0, 1), velocity).reshape(self.pair_count, nv)
        return np.subtract(distances.T, self._radii[:, None], order="C").reshape(-1), rows

    def _family_distances(self, centers: np.ndarray) -> np.ndarray:
        """(k, n) obstacle distances of points (3, n), one call per family."""
        if self._single is not None:
            return self._single.distance(centers)
        out = np.empty((self._k, centers.shape[1]))
        for index, family in self._families:
            out[index] = family.distance(centers)
        return out

    # -- the per-obstacle path (one call per obstacle), kept as the reference of the fused one ------------
    def pair_distances_and_jacobians_reference(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pair_distances_and_jacobians with one call per obstacle (the fused path's reference)."""
        centers, spatial = self.spheres.centers_and_spatial_jacobian(q)  # (3, m), (6, nv)
        buffer = np.empty((self._m, self._k, 12))
        distances = np.empty((self._m, self._k))
        for o, shape in enumerate(self.obstacles):
            distances[:, o], gradient = shape._distance_and_gradient(centers)
            buffer[:, o, :3] = gradient.T
        np.multiply(centers.T[:, None, :, None], buffer[:, :, None, :3],
                    out=buffer[:, :, 3:].reshape(self._m, self._k, 3, 3))
        contraction = np.vstack([spatial[:3], _EPS9 @ spatial[3:]])  # (12, nv)
        rows = (buffer.reshape(self.pair_count, 12) @ contraction) * self._pair_mask
        return (distances - self._radii[:, None]).reshape(-1), rows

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
