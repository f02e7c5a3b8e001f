"""Failure regions in 3-D with exact signed distances and gradients, vectorised over points.

Every shape describes a FAILURE region (an obstacle, or a table: everything
below its top surface).  ``signed_distance(points)`` takes points of shape
(n, 3) and returns (n,): the exact Euclidean distance to the region outside
it, minus the exact distance to its boundary inside it (negative inside, 0 on
the boundary).  ``signed_distance_and_gradient(points)`` also returns the
(n, 3) gradients, of unit length everywhere; where the distance is not
differentiable (a centre, an axis, a medial surface) the gradient returned is
a valid one-sided one.  Shapes do not validate points (NaN in, NaN out); the
callers check states first.

``describe()`` gives a plain dict for artifacts and figures, and
``solid_shape_from_table`` parses one shape from a TOML table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

import numpy as np

from svmpc.config.toml_fields import read_float, read_vector, reject_unknown_keys
from svmpc.errors import ConfigError
from svmpc.geometry.planar_shapes import finite_number, finite_point

Vector3 = tuple[float, float, float]
_AXES = np.arange(3)[:, None]
Matrix3 = tuple[Vector3, Vector3, Vector3]
AXIS_EPS = 1e-12  # below this radial distance the radial direction is undefined 
ROTATION_TOLERANCE = 1e-9  # |R^T R - I| and |det R - 1| allowed for a given rotation matrix


def _unit(value: Any, name: str) -> tuple[Vector3, float]:
    """(value / |value|, |value|) for a finite nonzero 3-vector."""
    v = finite_point(value, name, 3)
    norm = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if norm == 0.0:
        raise ConfigError(f"{name}: must be nonzero")
    if abs(norm - 1.0) <= 4e-16:  # leave (nearly) unit vectors untouched: describe() round-trips
        return v, 1.0
    return (v[0] / norm, v[1] / norm, v[2] / norm), norm


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A fixed unit vector perpendicular to ``axis``: x projected out of it (y when axis is near x)."""
    basis = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    perp = basis - basis.dot(axis) * axis
    return perp / np.linalg.norm(perp)


def _columns(points: np.ndarray) -> np.ndarray:
    """Points (n, 3) as a (3, n) view: the shapes work on coordinate rows (fast elementwise numpy)."""
    return np.asarray(points, dtype=float).reshape(-1, 3).T


class _Shape:
    """Public (n, 3) API over the (3, n) column kernels ``_distance`` and ``_distance_and_gradient``."""

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (n,) of points (n, 3); negative inside the failure region."""
        return self._distance(_columns(points))

    def signed_distance_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (n,) and unit gradients (n, 3) of points (n, 3)."""
        distance, gradient = self._distance_and_gradient(_columns(points))
        return distance, gradient.T

    def _distance(self, p: np.ndarray) -> np.ndarray:
        return self._distance_and_gradient(p)[0]


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> Matrix3:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (the URDF convention), as nested tuples."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def _rotation(value: Any, name: str) -> Matrix3:
    """A proper rotation matrix (3x3, orthonormal, det +1 within ROTATION_TOLERANCE)."""
    try:
        rows = [list(r) for r in value]
    except TypeError:
        raise ConfigError(f"{name}: expected a 3x3 matrix, got {value!r}") from None
    if len(rows) != 3:
        raise ConfigError(f"{name}: expected a 3x3 matrix, got {len(rows)} rows")
    matrix = tuple(finite_point(r, f"{name}[{i}]", 3) for i, r in enumerate(rows))
    r = np.array(matrix)
    if np.abs(r.T @ r - np.eye(3)).max() > ROTATION_TOLERANCE or abs(np.linalg.det(r) - 1.0) > ROTATION_TOLERANCE:
        raise ConfigError(f"{name}: not a rotation matrix (orthonormal with determinant +1)")
    return matrix


@dataclass(frozen=True)
class Sphere(_Shape):
    """Closed ball of ``radius`` around ``center``."""

    kind: ClassVar[str] = "sphere"
    center: Vector3
    radius: float
    _c: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", finite_point(self.center, "sphere.center", 3))
        object.__setattr__(self, "radius", finite_number(self.radius, "sphere.radius", True))
        object.__setattr__(self, "_c", np.array(self.center)[:, None])

    def _distance(self, p: np.ndarray) -> np.ndarray:
        w = p - self._c
        return np.sqrt(np.einsum("ij,ij->j", w, w)) - self.radius

    def _distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """||p - c|| - r, gradient (p - c) / ||p - c||; (1, 0, 0) at the centre."""
        w = p - self._c
        r = np.sqrt(np.einsum("ij,ij->j", w, w))
        at_centre = r <= AXIS_EPS
        grad = w / np.where(at_centre, 1.0, r)
        if at_centre.any():
            grad[:, at_centre] = ((1.0,), (0.0,), (0.0,))
        return r - self.radius, grad

    def describe(self) -> dict[str, Any]:
        return {"type": self.kind, "center": list(self.center), "radius": self.radius}


@dataclass(frozen=True)
class OrientedBox(_Shape):
    """Box of ``half_extents`` along the columns of ``rotation`` (box axes in the world), around ``center``."""

    kind: ClassVar[str] = "box"
    center: Vector3
    half_extents: Vector3
    rotation: Matrix3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _r: np.ndarray = field(init=False, repr=False, compare=False)
    _h: np.ndarray = field(init=False, repr=False, compare=False)
    _rt: np.ndarray = field(init=False, repr=False, compare=False)
    _rtc: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", finite_point(self.center, "box.center", 3))
        half = finite_point(self.half_extents, "box.half_extents", 3)
        object.__setattr__(self, "half_extents",
                           tuple(finite_number(h, f"box.half_extents[{i}]", True) for i, h in enumerate(half)))
        object.__setattr__(self, "rotation", _rotation(self.rotation, "box.rotation"))
        object.__setattr__(self, "_c", np.array(self.center))
        object.__setattr__(self, "_r", np.array(self.rotation))
        object.__setattr__(self, "_h", np.array(self.half_extents)[:, None])
        object.__setattr__(self, "_rt", self._r.T.copy())
        object.__setattr__(self, "_rtc", (self._r.T @ self._c)[:, None])

    def _distance(self, p: np.ndarray) -> np.ndarray:
        excess = np.abs(self._rt @ p - self._rtc) - self._h
        positive = np.maximum(excess, 0.0)
        return np.sqrt(np.einsum("ij,ij->j", positive, positive)) + np.minimum(excess.max(axis=0), 0.0)

    def _distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outside: the distance to the nearest surface point; inside: the normal of the nearest face."""
        local = self._rt @ p - self._rtc
        excess = np.abs(local) - self._h
        positive = np.maximum(excess, 0.0)
        outside = np.sqrt(np.einsum("ij,ij->j", positive, positive))
        nearest = excess.argmax(axis=0)
        inside = outside == 0.0
        grad = np.where(inside, _AXES == nearest, positive / np.where(inside, 1.0, outside))
        return np.where(inside, excess.max(axis=0), outside), self._r @ np.copysign(grad, local)

    def corners(self) -> np.ndarray:
        """The eight corners in the world, shape (8, 3)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return (signs * np.array(self.half_extents)) @ self._r.T + np.array(self.center)

    def describe(self) -> dict[str, Any]:
        return {"type": self.kind, "center": list(self.center), "half_extents": list(self.half_extents),
                "rotation": [list(row) for row in self.rotation]}


@dataclass(frozen=True)
class Capsule(_Shape):
    """Points within ``radius`` of the segment from ``start`` to ``end`` (start != end)."""

    kind: ClassVar[str] = "capsule"
    start: Vector3
    end: Vector3
    radius: float
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _e: np.ndarray = field(init=False, repr=False, compare=False)
    _inv: float = field(init=False, repr=False, compare=False)
    _perp: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", finite_point(self.start, "capsule.start", 3))
        object.__setattr__(self, "end", finite_point(self.end, "capsule.end", 3))
        object.__setattr__(self, "radius", finite_number(self.radius, "capsule.radius", True))
        a, e = np.array(self.start), np.array(self.end) - np.array(self.start)
        length2 = float(e.dot(e))
        if length2 == 0.0:
            raise ConfigError("capsule: start and end coincide (use a sphere)")
        object.__setattr__(self, "_a", a[:, None])
        object.__setattr__(self, "_e", e[:, None])
        object.__setattr__(self, "_inv", 1.0 / length2)
        object.__setattr__(self, "_perp", _perpendicular(e / math.sqrt(length2))[:, None])

    def _distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the segment minus the radius; on the segment, a fixed perpendicular gradient."""
        w = p - self._a
        t = np.clip((self._e[:, 0] @ w) * self._inv, 0.0, 1.0)
        w -= t * self._e
        r = np.sqrt(np.einsum("ij,ij->j", w, w))
        on_axis = r <= AXIS_EPS
        grad = w / np.where(on_axis, 1.0, r)
        if on_axis.any():
            grad[:, on_axis] = self._perp
        return r - self.radius, grad

    def describe(self) -> dict[str, Any]:
        return {"type": self.kind, "start": list(self.start), "end": list(self.end), "radius": self.radius}


@dataclass(frozen=True)
class Cylinder(_Shape):
    """Solid cylinder: |(p - center) . axis| <= half_length and radial distance <= radius (any axis).

    The distance is the paper's iiwa cylinder distance (radial and
    axial excesses d_r, d_z: hypot of both outside both, their max otherwise).
    """

    kind: ClassVar[str] = "cylinder"
    center: Vector3
    axis: Vector3
    radius: float
    half_length: float
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _minus_a: np.ndarray = field(init=False, repr=False, compare=False)
    _perp: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", finite_point(self.center, "cylinder.center", 3))
        object.__setattr__(self, "axis", _unit(self.axis, "cylinder.axis")[0])
        object.__setattr__(self, "radius", finite_number(self.radius, "cylinder.radius", True))
        object.__setattr__(self, "half_length", finite_number(self.half_length, "cylinder.half_length", True))
        object.__setattr__(self, "_c", np.array(self.center)[:, None])
        object.__setattr__(self, "_a", np.array(self.axis)[:, None])
        object.__setattr__(self, "_minus_a", -self._a)
        object.__setattr__(self, "_perp", _perpendicular(np.array(self.axis))[:, None])

    @classmethod
    def vertical(cls, center_xy: tuple[float, float], radius: float, z_min: float, z_max: float) -> "Cylinder":
        """The cylinder {||p_xy - center_xy|| <= radius, z_min <= z <= z_max} (axis +z)."""
        try:
            x, y = (float(c) for c in center_xy)
        except (TypeError, ValueError):
            raise ConfigError(f"cylinder.center: expected 2 numbers, got {center_xy!r}") from None
        z_lo, z_hi = float(z_min), float(z_max)
        if not (math.isfinite(z_lo) and math.isfinite(z_hi)):
            raise ConfigError(f"cylinder: z_min and z_max must be finite, got {z_min}, {z_max}")
        if not z_lo < z_hi:
            raise ConfigError(f"cylinder: need z_min < z_max, got {z_lo} >= {z_hi}")
        return cls((x, y, 0.5 * (z_lo + z_hi)), (0.0, 0.0, 1.0), radius, 0.5 * (z_hi - z_lo))

    def _distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Radial and axial excesses combined; on the axis the radial direction is a fixed perpendicular."""
        w = p - self._c
        s = (self._a[:, 0] @ w)
        w -= s * self._a
        rho = np.sqrt(np.einsum("ij,ij->j", w, w))
        off_axis = rho > AXIS_EPS
        g_r = np.where(off_axis, w / np.where(off_axis, rho, 1.0), self._perp)
        d_r = rho - self.radius
        d_z = np.abs(s) - self.half_length
        g_z = np.where(s >= 0.0, self._a, self._minus_a)  # ties go to +axis
        corner = np.minimum(d_r, d_z) > 0.0
        distance = np.where(corner, np.hypot(d_r, d_z), np.maximum(d_r, d_z))
        grad = np.where(corner, (d_r * g_r + d_z * g_z) / np.where(corner, distance, 1.0),
                        np.where(d_r >= d_z, g_r, g_z))
        return distance, grad

    def describe(self) -> dict[str, Any]:
        return {"type": self.kind, "center": list(self.center), "axis": list(self.axis),
                "radius": self.radius, "half_length": self.half_length}


@dataclass(frozen=True)
class HalfSpace(_Shape):
    """Failure region {p : normal . p <= offset} (a table: failure is below its top); normal stored unit."""

    kind: ClassVar[str] = "plane"
    normal: Vector3
    offset: float
    _n: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        normal, norm = _unit(self.normal, "plane.normal")
        try:
            offset = float(self.offset)
        except (TypeError, ValueError):
            raise ConfigError(f"plane.offset: expected a number, got {self.offset!r}") from None
        if not math.isfinite(offset):
            raise ConfigError(f"plane.offset: must be finite, got {offset}")
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "offset", offset / norm)
        object.__setattr__(self, "_n", np.array(normal)[:, None])

    @classmethod
    def table_top(cls, height: float) -> "HalfSpace":
        """Everything at or below z = height."""
        return cls((0.0, 0.0, 1.0), height)

    def _distance(self, p: np.ndarray) -> np.ndarray:
        return (self._n[:, 0] @ p) - self.offset

    def _distance_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """normal . p - offset, gradient the normal everywhere."""
        return (self._n[:, 0] @ p) - self.offset, np.broadcast_to(self._n, p.shape).copy()

    def describe(self) -> dict[str, Any]:
        return {"type": self.kind, "normal": list(self.normal), "offset": self.offset}


SolidShape = Sphere | OrientedBox | Capsule | Cylinder | HalfSpace
SOLID_SHAPE_TYPES = ("sphere", "box", "capsule", "cylinder", "plane")


def solid_shape_from_table(table: Mapping[str, Any], where: str) -> SolidShape:
    """Parse one 3-D failure shape from its TOML table (``type`` selects the fields).

    - ``type = "sphere"``: ``center = [x, y, z]``, ``radius``.
    - ``type = "box"``: ``center``, exactly one of ``half_extents = [hx, hy, hz]``
      or ``size = [wx, wy, wz]`` (full widths), optional ``rpy = [roll, pitch, yaw]``
      in RADIANS (URDF convention R = Rz Ry Rx; default: axis-aligned).
    - ``type = "capsule"``: ``start``, ``end`` (3-vectors, distinct), ``radius``.
    - ``type = "cylinder"``: ``radius`` and either ``center = [x, y, z]``, ``axis``,
      ``half_length`` (any axis) or ``center = [x, y]``, ``z_min``, ``z_max`` (vertical).
    - ``type = "plane"``: ``normal``, ``offset``; failure is normal . p <= offset
      (a table top at height h: normal = [0, 0, 1], offset = h).
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    kind = table.get("type")
    if kind not in SOLID_SHAPE_TYPES:
        raise ConfigError(f"{where}.type: expected one of {', '.join(SOLID_SHAPE_TYPES)}, got {kind!r}")
    try:
        return _parse(kind, table, where)
    except ConfigError as exc:
        message = str(exc)
        if message.startswith(f"{kind}.") or message.startswith(f"{kind}:"):
            message = where + message[len(kind):]
        raise ConfigError(message if message.startswith(where) else f"{where}: {message}") from None


def _parse(kind: str, table: Mapping[str, Any], where: str) -> SolidShape:
    if kind == "sphere":
        reject_unknown_keys(table, {"type", "center", "radius"}, where)
        return Sphere(read_vector(table, "center", where, 3),
                      read_float(table, "radius", where, strictly_positive=True))
    if kind == "box":
        reject_unknown_keys(table, {"type", "center", "half_extents", "size", "rpy"}, where)
        if ("half_extents" in table) == ("size" in table):
            raise ConfigError(f"{where}: give exactly one of 'half_extents' or 'size'")
        key = "half_extents" if "half_extents" in table else "size"
        extents = read_vector(table, key, where, 3)
        if min(extents) <= 0.0:
            raise ConfigError(f"{where}.{key}: must be > 0, got {list(extents)}")
        scale = 1.0 if key == "half_extents" else 0.5
        rotation = rotation_from_rpy(*read_vector(table, "rpy", where, 3)) if "rpy" in table else None
        box_args = (read_vector(table, "center", where, 3), tuple(e * scale for e in extents))
        return OrientedBox(*box_args) if rotation is None else OrientedBox(*box_args, rotation)
    if kind == "capsule":
        reject_unknown_keys(table, {"type", "start", "end", "radius"}, where)
        return Capsule(read_vector(table, "start", where, 3), read_vector(table, "end", where, 3),
                       read_float(table, "radius", where, strictly_positive=True))
    if kind == "cylinder":
        reject_unknown_keys(table, {"type", "center", "axis", "radius", "half_length", "z_min", "z_max"}, where)
        vertical = "z_min" in table or "z_max" in table
        if vertical and ("axis" in table or "half_length" in table):
            raise ConfigError(f"{where}: give either z_min and z_max (vertical) or axis and half_length")
        radius = read_float(table, "radius", where, strictly_positive=True)
        if vertical:
            z_min, z_max = read_float(table, "z_min", where), read_float(table, "z_max", where)
            return Cylinder.vertical(read_vector(table, "center", where, 2), radius, z_min, z_max)
        return Cylinder(read_vector(table, "center", where, 3), read_vector(table, "axis", where, 3), radius,
                        read_float(table, "half_length", where, strictly_positive=True))
    reject_unknown_keys(table, {"type", "normal", "offset"}, where)
    return HalfSpace(read_vector(table, "normal", where, 3), read_float(table, "offset", where))
