"""Planar failure regions with exact signed distances and their gradients.

Every shape describes a FAILURE region in the plane.  ``clearance(p)`` is the
signed distance from p to that region: the exact Euclidean distance to the
region when p lies outside it (> 0), minus the exact distance to the region's
boundary when p lies inside it (< 0), and 0 on the boundary.

Each shape offers a batched evaluation (``clearance``, for value grids) that is
generic over the array namespace (``xp=numpy`` by default, or ``jax.numpy``:
traceable and differentiable, one code for both), and a scalar ``math``
evaluation with gradient (``clearance_and_gradient``, for MPC nodes).  Where
the distance is not differentiable (a disc's centre, a medial axis, a polygon
vertex) the scalar gradient is a valid one-sided gradient of unit length; jax's
gradient of the batched form is finite there but may differ (not of unit length,
e.g. at a disc's centre).  Shapes do not validate points: NaN in, NaN (or an
arbitrary finite value in the scalar path) out; the failure geometry checks
states before calling them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

import numpy as np

from svmpc.config.toml_fields import read_float, read_vector, reject_unknown_keys
from svmpc.errors import ConfigError, StateError

Point = tuple[float, float]
_INF = math.inf


def finite_point(value: Any, name: str, size: int = 2) -> tuple[float, ...]:
    """A finite ``size``-vector (a planar point by default) as a tuple of floats, or ConfigError naming ``name``."""
    try:
        coordinates = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        coordinates = ()
    if len(coordinates) != size:
        raise ConfigError(f"{name}: expected {size} numbers, got {value!r}")
    if not all(math.isfinite(c) for c in coordinates):
        raise ConfigError(f"{name}: must be finite, got {value!r}")
    return coordinates


def finite_number(value: Any, name: str, positive: bool = False) -> float:
    """A finite (optionally > 0) float, or ConfigError naming ``name``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(number) or (positive and number <= 0.0):
        raise ConfigError(f"{name}: must be finite{' and > 0' if positive else ''}, got {number}")
    return number


def _xy(points: Any, xp: Any = np) -> tuple[Any, Any]:
    """(x, y) of points (..., 2) in namespace ``xp``: float64 for numpy, floating dtype kept for jax."""
    if xp is np:
        points = np.asarray(points, dtype=float)
    else:
        points = xp.asarray(points)
        if not xp.issubdtype(points.dtype, xp.floating):
            points = points.astype(xp.result_type(float))
    if points.ndim == 0 or points.shape[-1] != 2:
        raise StateError(f"points: expected shape (..., 2), got {points.shape}")
    return points[..., 0], points[..., 1]


def _closed(points: list[Point] | np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    return np.vstack([points, points[:1]])


def _snap_to_degrees(angle: float) -> tuple[float, float]:
    """(a, d) with a == math.radians(d) and a within one ulp of ``angle``.

    Not every float angle is math.radians of a float, so a Box snaps its angle
    (by at most one ulp) to one that is: ``angle_deg`` then round-trips exactly.
    """
    d = math.degrees(angle)
    if not math.isfinite(d):
        raise ConfigError(f"box.angle: too large, got {angle}")
    candidates = [d]
    for direction in (_INF, -_INF):  # d and its 4 neighbours on each side
        c = d
        for _ in range(4):
            c = math.nextafter(c, direction)
            candidates.append(c)
    best = min(candidates, key=lambda c: (abs(math.radians(c) - angle), abs(c - d)))
    return math.radians(best), best


@dataclass(frozen=True)
class Disc:
    """Closed disc of ``radius`` around ``center``."""

    kind: ClassVar[str] = "disc"
    center: Point
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", finite_point(self.center, "disc.center"))
        object.__setattr__(self, "radius", finite_number(self.radius, "disc.radius", True))

    def clearance(self, points: Any, xp: Any = np) -> Any:
        """Signed distance to the disc, batched over points (..., 2), in namespace ``xp``."""
        px, py = _xy(points, xp)
        return xp.hypot(px - self.center[0], py - self.center[1]) - self.radius

    def clearance_and_gradient(self, px: float, py: float) -> tuple[float, float, float]:
        """(d, dd/dpx, dd/dpy) at one point; gradient (1, 0) at the centre."""
        dx, dy = px - self.center[0], py - self.center[1]
        r = math.hypot(dx, dy)
        if r == 0.0:
            return -self.radius, 1.0, 0.0
        return r - self.radius, dx / r, dy / r

    def bounding_box(self) -> tuple[float, float, float, float]:
        (cx, cy), r = self.center, self.radius
        return (cx - r, cx + r, cy - r, cy + r)

    def boundary_polyline(self, n: int = 64) -> np.ndarray:
        t = np.linspace(0.0, 2.0 * math.pi, max(int(n), 3), endpoint=False)
        pts = np.column_stack([np.cos(t), np.sin(t)]) * self.radius + self.center
        return _closed(pts)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": list(self.center), "radius": self.radius}


@dataclass(frozen=True)
class Box:
    """Rectangle of ``half_extents`` around ``center``, rotated by ``angle`` (rad, CCW).

    The angle is snapped by at most one ulp so that ``to_dict``'s ``angle_deg`` round-trips.
    """

    kind: ClassVar[str] = "box"
    center: Point
    half_extents: Point
    angle: float = 0.0
    _deg: float = field(init=False, repr=False, compare=False)
    _cos: float = field(init=False, repr=False, compare=False)
    _sin: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", finite_point(self.center, "box.center"))
        hx, hy = finite_point(self.half_extents, "box.half_extents")
        hx, hy = finite_number(hx, "box.half_extents[0]", True), finite_number(hy, "box.half_extents[1]", True)
        object.__setattr__(self, "half_extents", (hx, hy))
        angle, degrees = _snap_to_degrees(finite_number(self.angle, "box.angle"))
        object.__setattr__(self, "angle", angle)
        object.__setattr__(self, "_deg", degrees)
        object.__setattr__(self, "_cos", math.cos(self.angle))
        object.__setattr__(self, "_sin", math.sin(self.angle))

    def clearance(self, points: Any, xp: Any = np) -> Any:
        """Signed distance to the rectangle, batched over points (..., 2), in namespace ``xp``."""
        px, py = _xy(points, xp)
        dx, dy = px - self.center[0], py - self.center[1]
        ux = xp.abs(self._cos * dx + self._sin * dy) - self.half_extents[0]
        uy = xp.abs(-self._sin * dx + self._cos * dy) - self.half_extents[1]
        outside = xp.hypot(xp.maximum(ux, 0.0), xp.maximum(uy, 0.0))
        return outside + xp.minimum(xp.maximum(ux, uy), 0.0)

    def clearance_and_gradient(self, px: float, py: float) -> tuple[float, float, float]:
        """(d, dd/dpx, dd/dpy) at one point (scalar code)."""
        c, s = self._cos, self._sin
        dx, dy = px - self.center[0], py - self.center[1]
        qx, qy = c * dx + s * dy, -s * dx + c * dy
        sx = 1.0 if qx >= 0.0 else -1.0
        sy = 1.0 if qy >= 0.0 else -1.0
        ux, uy = abs(qx) - self.half_extents[0], abs(qy) - self.half_extents[1]
        if ux > 0.0 or uy > 0.0:
            wx, wy = max(ux, 0.0), max(uy, 0.0)
            d = math.hypot(wx, wy)
            gx, gy = sx * wx / d, sy * wy / d
        elif ux >= uy:
            d, gx, gy = ux, sx, 0.0
        else:
            d, gx, gy = uy, 0.0, sy
        return d, c * gx - s * gy, s * gx + c * gy

    def corners(self) -> np.ndarray:
        """The four corners, counter-clockwise, shape (4, 2)."""
        hx, hy = self.half_extents
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        rot = np.array([[self._cos, -self._sin], [self._sin, self._cos]])
        return local @ rot.T + self.center

    def bounding_box(self) -> tuple[float, float, float, float]:
        (x0, y0), (x1, y1) = self.corners().min(axis=0), self.corners().max(axis=0)
        return (float(x0), float(x1), float(y0), float(y1))

    def boundary_polyline(self, n: int = 64) -> np.ndarray:
        return _closed(self.corners())

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "center": list(self.center),
            "half_extents": list(self.half_extents),
            "angle_deg": self._deg,
        }


@dataclass(frozen=True)
class ConvexPolygon:
    """Convex polygon; either orientation is accepted, stored counter-clockwise.

    Straight-through (collinear) vertices are allowed; repeated vertices,
    zero area, reflex vertices and self-intersection are rejected.
    """

    kind: ClassVar[str] = "polygon"
    vertices: tuple[Point, ...]
    # per edge: (x0, y0, ex, ey, 1/|e|^2, nx, ny, n.v0) with n the outward unit normal
    _edges: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            raw = list(self.vertices)
        except TypeError:
            raise ConfigError("polygon.vertices: expected a list of [x, y] points") from None
        if len(raw) < 3:
            raise ConfigError(f"polygon.vertices: need at least 3 vertices, got {len(raw)}")
        v = [finite_point(p, f"polygon.vertices[{i}]") for i, p in enumerate(raw)]
        n = len(v)
        for i in range(n):
            if v[i] == v[i - 1]:
                raise ConfigError(f"polygon.vertices: vertex {i} repeats vertex {(i - 1) % n}")
        area2 = sum(v[i][0] * v[i - n + 1][1] - v[i - n + 1][0] * v[i][1] for i in range(n))
        scale2 = max((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 for a, b in zip(v, v[1:] + v[:1]))
        if abs(area2) <= 1e-12 * scale2:
            raise ConfigError("polygon.vertices: polygon has zero area")
        flipped = area2 < 0.0
        if flipped:
            v.reverse()
        edges, turning = [], 0.0
        for i in range(n):
            (x0, y0), (x1, y1), (x2, y2) = v[i], v[(i + 1) % n], v[(i + 2) % n]
            ex, ey, fx, fy = x1 - x0, y1 - y0, x2 - x1, y2 - y1
            length = math.hypot(ex, ey)
            cross, dot = ex * fy - ey * fx, ex * fx + ey * fy
            if cross < -1e-12 * length * math.hypot(fx, fy) or (cross <= 0.0 and dot <= 0.0):
                k = (i + 1) % n
                k = n - 1 - k if flipped else k
                raise ConfigError(f"polygon.vertices: not convex at vertex {k}")
            turning += math.atan2(cross, dot)
            nx, ny = ey / length, -ex / length
            edges.append((x0, y0, ex, ey, 1.0 / (length * length), nx, ny, nx * x0 + ny * y0))
        if abs(turning - 2.0 * math.pi) > 1e-6:
            raise ConfigError("polygon.vertices: polygon is self-intersecting")
        object.__setattr__(self, "vertices", tuple(v))
        object.__setattr__(self, "_edges", tuple(edges))

    def clearance(self, points: Any, xp: Any = np) -> Any:
        """Signed distance to the polygon, batched over points (..., 2), in namespace ``xp``.

        Outside: the distance to the nearest edge; inside: the largest (negative) edge offset.
        The square root only sees positive squares (jax gradients stay finite on the boundary);
        a point exactly on an edge but outside by rounding gets that rounding-sized offset.
        """
        px, py = _xy(points, xp)
        dist2 = depth = None
        for x0, y0, ex, ey, inv, nx, ny, b in self._edges:
            rx, ry = px - x0, py - y0
            t = xp.clip((rx * ex + ry * ey) * inv, 0.0, 1.0)
            d2 = (rx - t * ex) ** 2 + (ry - t * ey) ** 2
            s = nx * px + ny * py - b
            dist2 = d2 if dist2 is None else xp.minimum(dist2, d2)
            depth = s if depth is None else xp.maximum(depth, s)
        outside = (depth > 0.0) & (dist2 > 0.0)
        return xp.where(outside, xp.sqrt(xp.where(outside, dist2, 1.0)), depth)

    def clearance_and_gradient(self, px: float, py: float) -> tuple[float, float, float]:
        """(d, dd/dpx, dd/dpy) at one point (scalar code, a loop over edges)."""
        best2, bx, by = _INF, 0.0, 0.0
        depth, gx, gy = -_INF, 1.0, 0.0
        for x0, y0, ex, ey, inv, nx, ny, b in self._edges:
            rx, ry = px - x0, py - y0
            t = min(max((rx * ex + ry * ey) * inv, 0.0), 1.0)
            wx, wy = rx - t * ex, ry - t * ey
            d2 = wx * wx + wy * wy
            if d2 < best2:
                best2, bx, by = d2, wx, wy
            s = nx * px + ny * py - b
            if s > depth:
                depth, gx, gy = s, nx, ny
        if depth <= 0.0:
            return depth, gx, gy
        d = math.sqrt(best2)
        return (d, bx / d, by / d) if d > 0.0 else (0.0, gx, gy)

    def bounding_box(self) -> tuple[float, float, float, float]:
        xs, ys = zip(*self.vertices)
        return (min(xs), max(xs), min(ys), max(ys))

    def boundary_polyline(self, n: int = 64) -> np.ndarray:
        return _closed(list(self.vertices))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "vertices": [list(p) for p in self.vertices]}


@dataclass(frozen=True)
class HalfPlane:
    """Failure region {p : normal . p > offset}; normal (and offset) normalised at construction."""

    kind: ClassVar[str] = "half_plane"
    normal: Point
    offset: float

    def __post_init__(self) -> None:
        nx, ny = finite_point(self.normal, "half_plane.normal")
        offset = finite_number(self.offset, "half_plane.offset")
        norm = math.hypot(nx, ny)
        if norm == 0.0:
            raise ConfigError("half_plane.normal: must be nonzero")
        if abs(norm - 1.0) > 4e-16:  # leave (nearly) unit normals untouched: to_dict round-trips
            nx, ny, offset = nx / norm, ny / norm, offset / norm
        object.__setattr__(self, "normal", (nx, ny))
        object.__setattr__(self, "offset", offset)

    def clearance(self, points: Any, xp: Any = np) -> Any:
        """offset - n . p, batched over points (..., 2), in namespace ``xp``."""
        px, py = _xy(points, xp)
        return self.offset - (self.normal[0] * px + self.normal[1] * py)

    def clearance_and_gradient(self, px: float, py: float) -> tuple[float, float, float]:
        """(d, dd/dpx, dd/dpy) at one point; the gradient is -normal everywhere."""
        nx, ny = self.normal
        return self.offset - (nx * px + ny * py), -nx, -ny

    def bounding_box(self) -> tuple[float, float, float, float]:
        """Infinite except along an axis-aligned normal, where one side is the boundary."""
        box = [-_INF, _INF, -_INF, _INF]
        nx, ny = self.normal
        if ny == 0.0:
            box[0 if nx > 0 else 1] = self.offset / nx
        elif nx == 0.0:
            box[2 if ny > 0 else 3] = self.offset / ny
        return tuple(box)

    def boundary_polyline(self, n: int = 64) -> None:
        return None

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "normal": list(self.normal), "offset": self.offset}


@dataclass(frozen=True)
class Arena:
    """Axis-aligned box the robot must stay INSIDE; the failure region is its complement."""

    kind: ClassVar[str] = "arena"
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        for name in ("x_min", "x_max", "y_min", "y_max"):
            object.__setattr__(self, name, finite_number(getattr(self, name), f"arena.{name}"))
        if not self.x_min < self.x_max:
            raise ConfigError(f"arena: need x_min < x_max, got {self.x_min} >= {self.x_max}")
        if not self.y_min < self.y_max:
            raise ConfigError(f"arena: need y_min < y_max, got {self.y_min} >= {self.y_max}")

    def clearance(self, points: Any, xp: Any = np) -> Any:
        """Distance to the nearest wall inside; minus the distance to the box outside (namespace ``xp``)."""
        px, py = _xy(points, xp)
        wx = xp.maximum(self.x_min - px, px - self.x_max)
        wy = xp.maximum(self.y_min - py, py - self.y_max)
        outside = xp.hypot(xp.maximum(wx, 0.0), xp.maximum(wy, 0.0))
        return -(outside + xp.minimum(xp.maximum(wx, wy), 0.0))

    def clearance_and_gradient(self, px: float, py: float) -> tuple[float, float, float]:
        """(d, dd/dpx, dd/dpy) at one point (scalar code)."""
        lo_x, hi_x, lo_y, hi_y = self.x_min - px, px - self.x_max, self.y_min - py, py - self.y_max
        wx, sx = (lo_x, 1.0) if lo_x >= hi_x else (hi_x, -1.0)  # sx: gradient of -wx
        wy, sy = (lo_y, 1.0) if lo_y >= hi_y else (hi_y, -1.0)
        if wx > 0.0 or wy > 0.0:
            ox, oy = max(wx, 0.0), max(wy, 0.0)
            d = math.hypot(ox, oy)
            return -d, sx * ox / d, sy * oy / d
        if wx >= wy:
            return -wx, sx, 0.0
        return -wy, 0.0, sy

    def bounding_box(self) -> tuple[float, float, float, float]:
        """The failure region (the outside) is unbounded: all infinities."""
        return (-_INF, _INF, -_INF, _INF)

    def boundary_polyline(self, n: int = 64) -> np.ndarray:
        x0, x1, y0, y1 = self.x_min, self.x_max, self.y_min, self.y_max
        return _closed([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "x_min": self.x_min, "x_max": self.x_max,
                "y_min": self.y_min, "y_max": self.y_max}


PlanarShape = Disc | Box | ConvexPolygon | HalfPlane | Arena
SHAPE_KINDS = ("disc", "box", "polygon", "half_plane", "arena")


def shape_corners(shape: Any) -> np.ndarray:
    """The convex corners of an obstacle, shape (k, 2): a box's four, a polygon's vertices; none for a disc or
    a half-plane (their boundaries have no corner)."""
    if isinstance(shape, Box):
        return shape.corners()
    if isinstance(shape, ConvexPolygon):
        return np.array(shape.vertices, dtype=float).reshape(-1, 2)
    return np.zeros((0, 2))


def _read_points(table: Mapping[str, Any], key: str, where: str) -> list[Point]:
    value = table.get(key)
    if not isinstance(value, list):
        raise ConfigError(f"{where}.{key}: expected a list of [x, y] points, got {value!r}")
    names = [f"{key}[{i}]" for i in range(len(value))]
    return [read_vector({name: p}, name, where, 2) for name, p in zip(names, value)]


def shape_from_table(table: Mapping[str, Any], where: str) -> PlanarShape:
    """Parse one shape from its TOML table (``kind`` selects the fields).

    - ``kind = "disc"``: ``center = [x, y]``, ``radius``.
    - ``kind = "box"``: ``center``, and either ``half_extents = [hx, hy]`` or
      ``size = [width, height]`` (full widths), optional ``angle_deg``
      (rotation about the centre in DEGREES, counter-clockwise; default 0).
    - ``kind = "polygon"``: ``vertices = [[x, y], ...]`` (convex, >= 3).
    - ``kind = "half_plane"``: ``normal = [nx, ny]``, ``offset``; failure is n.p > offset.
    - ``kind = "arena"``: ``x_min``, ``x_max``, ``y_min``, ``y_max`` (stay inside).
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    kind = table.get("kind")
    if kind not in SHAPE_KINDS:
        raise ConfigError(f"{where}.kind: expected one of {', '.join(SHAPE_KINDS)}, got {kind!r}")
    try:
        if kind == "disc":
            reject_unknown_keys(table, {"kind", "center", "radius"}, where)
            return Disc(read_vector(table, "center", where, 2),
                        read_float(table, "radius", where, strictly_positive=True))
        if kind == "box":
            allowed = {"kind", "center", "half_extents", "size", "angle_deg"}
            reject_unknown_keys(table, allowed, where)
            if ("half_extents" in table) == ("size" in table):
                raise ConfigError(f"{where}: give exactly one of 'half_extents' or 'size'")
            key = "half_extents" if "half_extents" in table else "size"
            extents = read_vector(table, key, where, 2)
            if min(extents) <= 0.0:
                raise ConfigError(f"{where}.{key}: must be > 0, got {list(extents)}")
            scale = 1.0 if key == "half_extents" else 0.5
            angle = read_float(table, "angle_deg", where, default=0.0)
            return Box(read_vector(table, "center", where, 2),
                       (extents[0] * scale, extents[1] * scale), math.radians(angle))
        if kind == "polygon":
            reject_unknown_keys(table, {"kind", "vertices"}, where)
            return ConvexPolygon(tuple(_read_points(table, "vertices", where)))
        if kind == "half_plane":
            reject_unknown_keys(table, {"kind", "normal", "offset"}, where)
            return HalfPlane(read_vector(table, "normal", where, 2),
                             read_float(table, "offset", where))
        reject_unknown_keys(table, {"kind", "x_min", "x_max", "y_min", "y_max"}, where)
        return Arena(*(read_float(table, k, where) for k in ("x_min", "x_max", "y_min", "y_max")))
    except ConfigError as exc:
        message = str(exc)
        if message.startswith(f"{kind}.") or message.startswith(f"{kind}:"):
            message = where + message[len(kind):]
        raise ConfigError(message if message.startswith(where) else f"{where}: {message}") from None
