"""Obstacles that move at a bounded speed: a person as a capsule (or a sphere) with a speed bound.

A :class:`MovingObstacle` has a shape (a capsule of ``radius`` around a segment of ``2 half_length``
along ``axis`` through its position, or a sphere), a speed bound ``max_speed`` (default 1.6 m/s, the
walking speed of ISO 13855) and where it is: a scripted track (waypoints with times, piecewise
linear, held at both ends) or a live feed (:class:`MoverFeed`, updated every control period).

What the controllers may assume: at time t + s the obstacle lies within its shape at its position
observed at t grown by ``max_speed * s``.  For a capsule or a sphere that grown set is the same shape
with a larger radius, so its signed distance is the shape's distance less the growth
(:meth:`MovingObstacle.distances`): exact, not a bound.  A track whose segment moves faster than its
bound, or a feed whose observed jump does, breaks that assumption and is refused in one line.

``[[movers]]`` in an arm scenario (:func:`parse_movers`): ``name``, ``shape`` ("capsule" or
"sphere"), ``radius``, ``half_length`` and ``axis`` (capsule), ``max_speed``, and either
``waypoints = [{time = 0.0, position = [x, y, z]}, ...]`` or a ``crossing`` table that draws a
seeded straight track per study trial (:class:`MoverCrossing`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from svmpc.config.limits import MAX_MOVER_SPEED
from svmpc.config.toml_fields import read_float, read_int, read_vector, reject_unknown_keys
from svmpc.errors import ConfigError, StateError
from svmpc.geometry.solid_shapes import AXIS_EPS, Capsule, SolidShape, Sphere

DEFAULT_MAX_SPEED = 1.6  # m/s: the walking speed ISO 13855 uses for approaching people
MOVER_SHAPES = ("capsule", "sphere")
MAX_MOVERS = 8
MAX_WAYPOINTS = 1000
# a track segment may exceed its bound by this relative share (round-off of the file's decimals)
SPEED_TOLERANCE = 1e-9

Point3 = tuple[float, float, float]


@dataclass(frozen=True)
class Waypoint:
    """Where a mover is (its shape's centre, m) at ``time`` (s from the start of the task)."""

    time: float
    position: Point3


def check_track(track: Sequence[Waypoint], max_speed: float, where: str) -> None:
    """Refuse a track whose times do not increase or whose segment moves faster than ``max_speed`` (one line)."""
    for i in range(1, len(track)):
        a, b = track[i - 1], track[i]
        if not b.time > a.time:
            raise ConfigError(f"{where}[{i}].time: times must increase, got {b.time:g} s after {a.time:g} s")
        speed = math.dist(a.position, b.position) / (b.time - a.time)
        if speed > max_speed * (1.0 + SPEED_TOLERANCE):
            raise ConfigError(f"{where}[{i}]: the track moves at {speed:.4g} m/s from {a.time:g} s to {b.time:g} s, "
                              f"faster than its max_speed {max_speed:g} m/s")


def track_position(track: Sequence[Waypoint], time: float) -> np.ndarray:
    """Where ``track`` (at least one waypoint) is at ``time`` (s): piecewise linear, held at both ends."""
    if time <= track[0].time:
        return np.array(track[0].position, dtype=float)
    for a, b in zip(track, track[1:]):
        if time <= b.time:
            w = (time - a.time) / (b.time - a.time)
            return (1.0 - w) * np.array(a.position) + w * np.array(b.position)
    return np.array(track[-1].position, dtype=float)


@dataclass(frozen=True)
class MoverCrossing:
    """Seeded straight tracks across a workspace, one per study trial.

    Trial i draws (from ``seed`` and i) a heading, the track's closest approach to ``center`` (the
    robot's base axis, in the horizontal plane) within ``closest_approach``, a speed within ``speed``
    and a start time within ``start_time``; the mover waits at ``start_distance`` before its start
    time, walks the straight line through the workspace to ``start_distance`` on the other side and
    stays there.  Its centre is at height ``height``.
    """

    seed: int
    speed: tuple[float, float]
    closest_approach: tuple[float, float]
    start_distance: float
    start_time: tuple[float, float] = (0.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    height: float = 0.9

    def track(self, trial: int) -> tuple[Waypoint, ...]:
        """Trial ``trial``'s track: waiting at the start (when the walk starts after 0 s), then the walk."""
        rng = np.random.default_rng([self.seed, int(trial)])
        heading = rng.uniform(0.0, 2.0 * math.pi)
        offset = rng.uniform(*self.closest_approach) * (1.0 if rng.uniform() < 0.5 else -1.0)
        speed = rng.uniform(*self.speed)
        start = rng.uniform(*self.start_time)
        direction = np.array([math.cos(heading), math.sin(heading)])
        normal = np.array([-direction[1], direction[0]])
        half = math.sqrt(max(self.start_distance**2 - offset**2, 0.0))
        middle = np.array(self.center) + offset * normal
        a, b = middle - half * direction, middle + half * direction
        duration = 2.0 * half / speed
        point = lambda p: (float(p[0]), float(p[1]), float(self.height))  # noqa: E731
        walk = (Waypoint(start, point(a)), Waypoint(start + duration, point(b)))
        return walk if start <= 0.0 else (Waypoint(0.0, point(a)),) + walk

    def describe(self) -> dict[str, Any]:
        return {"seed": self.seed, "speed": list(self.speed), "closest_approach": list(self.closest_approach),
                "start_distance": self.start_distance, "start_time": list(self.start_time),
                "center": list(self.center), "height": self.height}


@dataclass(frozen=True)
class MovingObstacle:
    """A capsule or sphere moving at up to ``max_speed`` (m/s) along a track (see the module docstring)."""

    name: str
    shape: str
    radius: float
    max_speed: float = DEFAULT_MAX_SPEED
    half_length: float = 0.0
    axis: Point3 = (0.0, 0.0, 1.0)
    track: tuple[Waypoint, ...] = ()
    crossing: MoverCrossing | None = None

    def __post_init__(self) -> None:
        if self.shape not in MOVER_SHAPES:
            raise ConfigError(f"mover {self.name!r}: shape must be one of {', '.join(MOVER_SHAPES)}, "
                              f"got {self.shape!r}")
        for key in ("radius", "max_speed"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"mover {self.name!r}: {key} must be finite and > 0, got {value}")
        if self.max_speed > MAX_MOVER_SPEED:
            raise ConfigError(f"mover {self.name!r}: max_speed {self.max_speed:g} m/s is more than "
                              f"{MAX_MOVER_SPEED:g} m/s")
        if self.shape == "capsule" and not (math.isfinite(self.half_length) and self.half_length > 0.0):
            raise ConfigError(f"mover {self.name!r}: a capsule needs half_length > 0, got {self.half_length}")
        if self.shape == "sphere" and self.half_length != 0.0:
            raise ConfigError(f"mover {self.name!r}: a sphere has no half_length")
        norm = math.sqrt(sum(a * a for a in self.axis))
        if not (math.isfinite(norm) and norm > 0.0):
            raise ConfigError(f"mover {self.name!r}: axis must be a finite nonzero vector, got {list(self.axis)}")
        object.__setattr__(self, "axis", tuple(float(a) / norm for a in self.axis))
        if not self.track and self.crossing is None:
            raise ConfigError(f"mover {self.name!r}: needs waypoints (a scripted track) or a crossing table")
        check_track(self.track, self.max_speed, f"mover {self.name!r}: waypoints")

    # -- where it is ------------------------------------------------------------------------
    def position_at(self, time: float) -> np.ndarray:
        """The track's position at ``time`` (s): piecewise linear, held before the first and after the last."""
        if not self.track:
            raise ConfigError(f"mover {self.name!r}: no scripted track (draw one with for_trial)")
        return track_position(self.track, time)

    def for_trial(self, trial: int) -> "MovingObstacle":
        """The mover on trial ``trial``'s track: its crossing's draw, or its scripted track when it has none."""
        if self.crossing is None:
            return self
        return replace(self, track=self.crossing.track(trial))

    # -- its geometry --------------------------------------------------------------------------
    def segment(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) of the capsule's segment at ``position`` (equal for a sphere)."""
        p = np.asarray(position, dtype=float).reshape(3)
        half = self.half_length * np.array(self.axis)
        return p - half, p + half

    def shape_at(self, position: np.ndarray, growth: float = 0.0) -> SolidShape:
        """The solid shape at ``position`` grown by ``growth`` (m): everything it can reach in growth / max_speed s."""
        start, end = self.segment(position)
        radius = self.radius + float(growth)
        if self.shape == "sphere":
            return Sphere(tuple(float(c) for c in start), radius)  # type: ignore[arg-type]
        return Capsule(tuple(float(c) for c in start), tuple(float(c) for c in end), radius)  # type: ignore[arg-type]

    def distances(self, points: np.ndarray, position: np.ndarray, growth: float | np.ndarray = 0.0,
                  gradient: bool = False) -> Any:
        """Signed distances of points (3, n) to the shape at ``position`` grown by ``growth`` (scalar or (n,)),
        and with ``gradient`` their unit gradients (3, n) (on the segment: a fixed perpendicular)."""
        a, b = self.segment(position)
        e = (b - a)[:, None]
        w = np.asarray(points, dtype=float) - a[:, None]
        if self.shape == "capsule":
            t = np.clip((e[:, 0] @ w) / float(e[:, 0] @ e[:, 0]), 0.0, 1.0)
            w = w - t * e
        r = np.sqrt(np.einsum("ij,ij->j", w, w))
        distance = r - self.radius - growth
        if not gradient:
            return distance
        on_axis = r <= AXIS_EPS
        grad = w / np.where(on_axis, 1.0, r)
        if on_axis.any():
            grad[:, on_axis] = _perpendicular_of(np.array(self.axis))[:, None]
        return distance, grad

    def describe(self) -> dict[str, Any]:
        """Plain data (the scenario's ``to_dict`` and safety hash)."""
        out: dict[str, Any] = {"name": self.name, "shape": self.shape, "radius": self.radius,
                               "max_speed": self.max_speed}
        if self.shape == "capsule":
            out.update(half_length=self.half_length, axis=list(self.axis))
        if self.track:
            out["waypoints"] = [{"time": w.time, "position": list(w.position)} for w in self.track]
        if self.crossing is not None:
            out["crossing"] = self.crossing.describe()
        return out


def _perpendicular_of(axis: np.ndarray) -> np.ndarray:
    basis = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    perp = basis - basis.dot(axis) * axis
    return perp / np.linalg.norm(perp)


class MoverFeed:
    """The observed position of one mover, updated every control period (the live feed of the Python API).

    ``update(position, time)`` refuses (StateError, one line) a time that does not advance or a jump
    from the last observation faster than the mover's ``max_speed``: the controllers' grown sets are
    sound only while the bound holds.
    """

    def __init__(self, mover: MovingObstacle, position: Sequence[float], time: float = 0.0) -> None:
        self.mover = mover
        self._position = _finite_point(position, mover.name)
        self._time = _finite_time(time, mover.name)

    @property
    def position(self) -> np.ndarray:
        """The last observed position (m)."""
        return self._position.copy()

    @property
    def time(self) -> float:
        """When it was observed (s)."""
        return self._time

    def reset(self, position: Sequence[float], time: float = 0.0) -> None:
        """Start over at ``position`` (no speed check: a new rollout)."""
        self._position = _finite_point(position, self.mover.name)
        self._time = _finite_time(time, self.mover.name)

    def update(self, position: Sequence[float], time: float) -> None:
        """A new observation; refused when it jumps faster than the bound."""
        p, t = _finite_point(position, self.mover.name), _finite_time(time, self.mover.name)
        if t == self._time and np.array_equal(p, self._position):
            return
        if not t > self._time:
            raise StateError(f"mover {self.mover.name!r}: observed at {t:g} s, not after the last observation "
                             f"({self._time:g} s)")
        speed = float(np.linalg.norm(p - self._position)) / (t - self._time)
        if speed > self.mover.max_speed * (1.0 + SPEED_TOLERANCE):
            raise StateError(f"mover {self.mover.name!r}: observed jump of {speed:.4g} m/s between {self._time:g} s "
                             f"and {t:g} s, faster than its max_speed {self.mover.max_speed:g} m/s")
        self._position, self._time = p, t


def _finite_point(position: Sequence[float], name: str) -> np.ndarray:
    p = np.asarray(position, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise StateError(f"mover {name!r}: a position is 3 finite numbers, got {list(np.ravel(position))}")
    return p


def _finite_time(time: float, name: str) -> float:
    if isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time):
        raise StateError(f"mover {name!r}: a time is a finite number, got {time!r}")
    return float(time)


class MoverObservations:
    """Every mover's feed: what the MPC rows, the braking term and the SSM monitor read each control period.

    Listeners (:meth:`subscribe`) are told after every :meth:`observe` (the compiled rows copy the new
    positions then); ``version`` counts the observations (the Python rows' caches key on it).
    """

    def __init__(self, movers: Sequence[MovingObstacle]) -> None:
        movers = tuple(movers)
        if not movers:
            raise ConfigError("mover observations: need at least one mover")
        self.movers = movers
        self.feeds = tuple(MoverFeed(m, _start(m), 0.0) for m in movers)
        self.version = 0
        self._listeners: list[Any] = []

    @property
    def count(self) -> int:
        return len(self.movers)

    def speeds(self) -> np.ndarray:
        """(k,) speed bounds (m/s)."""
        return np.array([m.max_speed for m in self.movers])

    def positions(self) -> np.ndarray:
        """(k, 3) observed positions."""
        return np.array([f.position for f in self.feeds])

    @property
    def time(self) -> float:
        return self.feeds[0].time

    def subscribe(self, listener: Any) -> None:
        """Call ``listener()`` after every observation."""
        self._listeners.append(listener)

    def reset(self, movers: Sequence[MovingObstacle] | None = None, time: float = 0.0,
              positions: np.ndarray | Sequence[Sequence[float]] | None = None) -> None:
        """Start a rollout at ``time``: the movers (same shapes and bounds; e.g. another trial's tracks) at
        ``positions`` (k, 3), or where their tracks are then (a mover without a track stays where it was)."""
        if movers is not None:
            movers = tuple(movers)
            if len(movers) != len(self.movers) or any(
                    (a.shape, a.radius, a.half_length, a.axis, a.max_speed) != (b.shape, b.radius, b.half_length,
                                                                                  b.axis, b.max_speed)
                    for a, b in zip(movers, self.movers)):
                raise ConfigError("mover observations: reset with movers of other shapes or bounds")
            self.movers = movers
            self.feeds = tuple(MoverFeed(m, m.position_at(time), time) for m in movers)
        else:
            for feed in self.feeds:
                feed.reset(feed.mover.position_at(time) if feed.mover.track else feed.position, time)
        if positions is not None:
            for feed, p in zip(self.feeds, np.asarray(positions, dtype=float).reshape(len(self.feeds), 3)):
                feed.reset(p, time)
        self._notify()

    def observe(self, positions: np.ndarray | Sequence[Sequence[float]], time: float) -> None:
        """New observations (k, 3) at ``time`` (each jump checked against its bound)."""
        positions = np.asarray(positions, dtype=float).reshape(len(self.feeds), 3)
        for feed, p in zip(self.feeds, positions):
            feed.update(p, time)
        self._notify()

    def observe_tracks(self, time: float) -> None:
        """Observe every mover on its scripted track at ``time``."""
        self.observe([m.position_at(time) for m in self.movers], time)

    def _notify(self) -> None:
        self.version += 1
        for listener in self._listeners:
            listener()

    def distances(self, points: np.ndarray, growth_time: float | np.ndarray = 0.0,
                  gradient: bool = False) -> Any:
        """(k, n) signed distances of points (3, n) to every mover grown by its max_speed * ``growth_time``
        (s; scalar or per point (n,)), and with ``gradient`` the gradients (k, 3, n)."""
        time = np.asarray(growth_time, dtype=float)
        parts = [m.distances(points, f.position, m.max_speed * time, gradient) for m, f in zip(self.movers, self.feeds)]
        if not gradient:
            return np.array(parts)
        return np.array([d for d, _ in parts]), np.array([g for _, g in parts])


def _start(mover: MovingObstacle) -> np.ndarray:
    """Where a mover starts: its track's first point (trial 0's for a crossing without one)."""
    return (mover if mover.track else mover.for_trial(0)).position_at(0.0)


# -- TOML ------------------------------------------------------------------------------------------


def parse_movers(raw: Any, where: str) -> tuple[MovingObstacle, ...]:
    """``[[movers]]`` tables (see the module docstring); absent: none."""
    if raw is None:
        return ()
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_MOVERS:
        raise ConfigError(f"{where}: expected 1 to {MAX_MOVERS} [[movers]] tables")
    movers = tuple(_parse_mover(item, f"{where}[{i}]") for i, item in enumerate(raw))
    names = [m.name for m in movers]
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: mover names must differ, got {names}")
    return movers


def _parse_mover(table: Any, where: str) -> MovingObstacle:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(table, {"name", "shape", "radius", "half_length", "axis", "max_speed", "waypoints",
                                "crossing"}, where)
    name = table.get("name", "person")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name: expected a non-empty string, got {name!r}")
    shape = table.get("shape", "capsule")
    if shape not in MOVER_SHAPES:
        raise ConfigError(f"{where}.shape: expected one of {', '.join(MOVER_SHAPES)}, got {shape!r}")
    radius = read_float(table, "radius", where, strictly_positive=True)
    max_speed = read_float(table, "max_speed", where, strictly_positive=True, default=DEFAULT_MAX_SPEED)
    if shape == "capsule":
        half_length = read_float(table, "half_length", where, strictly_positive=True)
        axis = read_vector(table, "axis", where, 3, default=(0.0, 0.0, 1.0))
        if not any(axis):
            raise ConfigError(f"{where}.axis: must be nonzero")
    else:
        for key in ("half_length", "axis"):
            if key in table:
                raise ConfigError(f"{where}.{key}: a sphere has no {key}")
        half_length, axis = 0.0, (0.0, 0.0, 1.0)
    if ("waypoints" in table) == ("crossing" in table):
        raise ConfigError(f"{where}: give exactly one of waypoints (a scripted track) or crossing (seeded tracks)")
    track: tuple[Waypoint, ...] = ()
    crossing = None
    if "waypoints" in table:
        track = _parse_waypoints(table["waypoints"], f"{where}.waypoints")
        check_track(track, max_speed, f"{where}.waypoints")
    else:
        crossing = parse_crossing(table["crossing"], f"{where}.crossing", max_speed)
    return MovingObstacle(name, shape, radius, max_speed, half_length, axis, track, crossing)  # type: ignore[arg-type]


def _parse_waypoints(raw: Any, where: str) -> tuple[Waypoint, ...]:
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_WAYPOINTS:
        raise ConfigError(f"{where}: expected a list of 1 to {MAX_WAYPOINTS} {{time, position}} tables")
    out = []
    for i, item in enumerate(raw):
        w = f"{where}[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{w}: expected a table {{time = s, position = [x, y, z]}}")
        reject_unknown_keys(item, {"time", "position"}, w)
        time = read_float(item, "time", w, minimum=0.0)
        out.append(Waypoint(time, read_vector(item, "position", w, 3)))
    return tuple(out)


def _range(table: Mapping[str, Any], key: str, where: str, default: Any = None, positive: bool = False
           ) -> tuple[float, float]:
    value = read_vector(table, key, where, 2, default=default) if default is not None or key in table else None
    if value is None:
        raise ConfigError(f"{where}: missing field '{key}' ([low, high])")
    low, high = value
    if not 0.0 <= low <= high or (positive and low <= 0.0):
        raise ConfigError(f"{where}.{key}: expected [low, high] with {'0 < ' if positive else '0 <= '}low <= high, "
                          f"got {list(value)}")
    return float(low), float(high)


def parse_crossing(table: Any, where: str, max_speed: float) -> MoverCrossing:
    """A ``crossing`` table: seeded straight tracks (:class:`MoverCrossing`), ConfigError (one line) otherwise."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(table, {"seed", "speed", "closest_approach", "start_distance", "start_time", "center",
                                "height"}, where)
    speed = _range(table, "speed", where, positive=True)
    if speed[1] > max_speed * (1.0 + SPEED_TOLERANCE):
        raise ConfigError(f"{where}.speed: up to {speed[1]:g} m/s, faster than the mover's max_speed {max_speed:g} m/s")
    approach = _range(table, "closest_approach", where)
    start_distance = read_float(table, "start_distance", where, strictly_positive=True)
    if start_distance <= approach[1]:
        raise ConfigError(f"{where}.start_distance: {start_distance:g} m must exceed the closest approach's "
                          f"upper end {approach[1]:g} m")
    center = read_vector(table, "center", where, 2, default=(0.0, 0.0))
    return MoverCrossing(seed=read_int(table, "seed", where, minimum=0), speed=speed, closest_approach=approach,
                         start_distance=start_distance, start_time=_range(table, "start_time", where, (0.0, 0.0)),
                         center=(float(center[0]), float(center[1])),
                         height=read_float(table, "height", where, default=0.9))
