"""A route in the position plane around the failure set: grid A* over the inflated failure margin.

The goal-distance cost is myopic: a goal behind an obstacle (a dead end, a
U-shaped wall) can park the MPC in a local minimum.  :class:`RoutePlanner`
turns each leg of a task (start -> waypoint -> ... -> goal) into a few
waypoints that keep a ``clearance`` from the failure set, so the cost pulls
the robot around obstacles instead of into them.  The route only shapes the
cost: the MPC's safety constraints are unchanged, and a route through a gap
the robot cannot take safely is still refused by them.

Planning is on a grid of ``resolution`` over the arena: a cell is free when
the planar failure margin l (the exact signed distance to the failure
regions, from :mod:`svmpc.geometry`) is at least ``clearance`` there;
8-connected A* with Euclidean step costs, then line-of-sight shortcutting.
A target no route reaches (inside an obstacle, enclosed, or closer to one
than the clearance) is replaced by the closest reachable point, with a
one-line note; planning never fails.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from svmpc.errors import ConfigError
from svmpc.tasks.task_spec import Target, TaskSpec

Point = tuple[float, float]
DEFAULT_CLEARANCE = 0.5  # m
DEFAULT_RESOLUTION = 0.1  # m
_NEIGHBOURS = tuple((di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0))


@dataclass(frozen=True)
class Leg:
    """One planned leg: the points to pursue in turn (the last is the leg's target) and a note if moved."""

    points: tuple[Point, ...]
    target: Point
    note: str | None = None

    @property
    def moved(self) -> bool:
        return self.note is not None


@dataclass(frozen=True)
class RoutedTask:
    """A task whose route went through the planner: the new spec and the notes of moved targets."""

    spec: TaskSpec
    notes: tuple[str, ...]
    planned_waypoints: int
    in_sight: Callable[[Point, Point], bool] | None = None  # lets a holder pass planned points early
    reroute: Callable[[TaskSpec, Point], TaskSpec] | None = None  # a new route for a task from a position


class RoutePlanner:
    """Grid A* over {p : l(p) >= clearance} inside ``bounds`` = (x_min, x_max, y_min, y_max)."""

    def __init__(self, margin: Callable[[np.ndarray], np.ndarray], bounds: Sequence[float],
                 clearance: float = DEFAULT_CLEARANCE, resolution: float = DEFAULT_RESOLUTION):
        """``margin(points)`` maps positions (..., 2) to the failure margin l (negative inside the failure set)."""
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
        if not (all(math.isfinite(b) for b in (x_min, x_max, y_min, y_max)) and x_max > x_min and y_max > y_min):
            raise ConfigError(f"route planner: bounds must be finite with min < max, got {tuple(bounds)}")
        if not (math.isfinite(clearance) and clearance >= 0.0):
            raise ConfigError(f"route planner: clearance must be finite and >= 0, got {clearance}")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ConfigError(f"route planner: resolution must be finite and > 0, got {resolution}")
        nx = int(math.floor((x_max - x_min) / resolution)) + 1
        ny = int(math.floor((y_max - y_min) / resolution)) + 1
        if nx * ny > 4_000_000:
            raise ConfigError(f"route planner: a {nx}x{ny} grid is too fine; raise the resolution")
        self.clearance = float(clearance)
        self.resolution = float(resolution)
        self.xs = x_min + resolution * np.arange(nx)
        self.ys = y_min + resolution * np.arange(ny)
        grid = np.stack(np.meshgrid(self.xs, self.ys, indexing="ij"), axis=-1)
        self._margin = margin
        self.margins = np.asarray(margin(grid), dtype=float).reshape(nx, ny)
        self.free = self.margins >= self.clearance

    @classmethod
    def for_geometry(cls, geometry, clearance: float = DEFAULT_CLEARANCE,
                     resolution: float = DEFAULT_RESOLUTION,
                     bounds: Sequence[float] | None = None) -> "RoutePlanner":
        """A planner over a :class:`~svmpc.geometry.PlanarFailureGeometry` (bounds: its arena by default)."""
        a0, a1 = geometry.position_axes
        size = max(a0, a1) + 1

        def margin(points: np.ndarray) -> np.ndarray:
            states = np.zeros(points.shape[:-1] + (size,))
            states[..., a0], states[..., a1] = points[..., 0], points[..., 1]
            return geometry.margin_grid(states)

        if bounds is None:
            if geometry.arena is None:
                raise ConfigError("route planner: a geometry without an arena needs explicit bounds")
            arena = geometry.arena
            bounds = (arena.x_min, arena.x_max, arena.y_min, arena.y_max)
        return cls(margin, bounds, clearance, resolution)

    # ------------------------------------------------------------------ planning
    def margin_at(self, point: Point) -> float:
        return float(np.asarray(self._margin(np.array([point], dtype=float)))[0])

    def plan_leg(self, start: Point, target: Point) -> Leg:
        """The points from ``start`` to ``target`` (or to the closest point a route reaches)."""
        start_cell = self._nearest_free(start, None)
        if start_cell is None:  # nothing free at all: pursue the target directly
            return Leg((tuple(map(float, target)),), tuple(map(float, target)),
                       "no free space at the route planner's clearance: going straight")
        reachable = self._reachable(start_cell)
        goal_cell = self._nearest_free(target, reachable)
        goal_point = (float(self.xs[goal_cell[0]]), float(self.ys[goal_cell[1]]))
        gap = math.dist(goal_point, target)
        note = None
        final = (float(target[0]), float(target[1]))
        if gap > self.clearance + self.resolution or self.margin_at(final) < 0.0:
            inside = (self.xs[0] <= final[0] <= self.xs[-1]) and (self.ys[0] <= final[1] <= self.ys[-1])
            margin = self.margin_at(final)
            why = ("outside the arena" if not inside else "inside an obstacle" if margin < 0.0
                   else "enclosed" if margin >= self.clearance else "too close to an obstacle")
            note = (f"target ({target[0]:g}, {target[1]:g}) is unreachable ({why}): going to the closest "
                    f"reachable point ({goal_point[0]:.2f}, {goal_point[1]:.2f}), {gap:.2f} m from it")
            final = goal_point
        cells = self._astar(start_cell, goal_cell)
        points = self._shortcut([tuple(map(float, start))] + [(float(self.xs[i]), float(self.ys[j]))
                                                              for i, j in cells] + [final])
        return Leg(tuple(points[1:]), final, note)

    def route(self, spec: TaskSpec, start: Point) -> RoutedTask:
        """``spec`` with planned waypoints before each of its targets; unreachable targets moved, with notes."""
        waypoints: list[Target] = []
        notes: list[str] = []
        position = (float(start[0]), float(start[1]))
        planned = 0
        route = spec.route
        for index, target in enumerate(route):
            leg = self.plan_leg(position, target.position)
            for point in leg.points[:-1]:
                waypoints.append(Target(point, planned=True))
                planned += 1
            final = target if not leg.moved else Target(leg.target, target.landmark)
            if leg.note:
                notes.append(f"{target.landmark}: {leg.note}" if target.landmark else leg.note)
            if index < len(route) - 1:
                waypoints.append(final)
            position = final.position
        return RoutedTask(spec.with_route(tuple(waypoints), final), tuple(notes), planned, self.in_sight,
                          self.reroute)

    def reroute(self, spec: TaskSpec, position: Point) -> TaskSpec:
        """:meth:`route`'s task alone (for a robot that stalled on its way)."""
        return self.route(spec, position).spec

    def in_sight(self, position: Point, point: Point) -> bool:
        """Whether the segment keeps half the clearance from the failure set (a route point may be passed)."""
        return self._segment_free(position, point, 0.5 * self.clearance)

    # ------------------------------------------------------------------ grid internals
    def _cell(self, point: Point) -> tuple[int, int]:
        i = int(round((point[0] - self.xs[0]) / self.resolution))
        j = int(round((point[1] - self.ys[0]) / self.resolution))
        return min(max(i, 0), len(self.xs) - 1), min(max(j, 0), len(self.ys) - 1)

    def _nearest_free(self, point: Point, allowed: np.ndarray | None) -> tuple[int, int] | None:
        mask = self.free if allowed is None else allowed
        if not mask.any():
            return None
        i, j = self._cell(point)
        if mask[i, j]:
            return i, j
        gx, gy = np.meshgrid(self.xs, self.ys, indexing="ij")
        distance = np.where(mask, np.hypot(gx - point[0], gy - point[1]), np.inf)
        flat = int(np.argmin(distance))
        return divmod(flat, len(self.ys))

    def _reachable(self, cell: tuple[int, int]) -> np.ndarray:
        from scipy import ndimage

        labels, _ = ndimage.label(self.free, structure=np.ones((3, 3), dtype=bool))
        return labels == labels[cell]

    def _astar(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
        nx, ny = self.free.shape
        free = self.free
        came: dict[tuple[int, int], tuple[int, int]] = {}
        cost = {start: 0.0}
        frontier = [(math.dist(start, goal), start)]
        while frontier:
            _, cell = heapq.heappop(frontier)
            if cell == goal:
                break
            base = cost[cell]
            for di, dj, step in _NEIGHBOURS:
                i, j = cell[0] + di, cell[1] + dj
                if not (0 <= i < nx and 0 <= j < ny) or not free[i, j]:
                    continue
                if di and dj and not (free[cell[0] + di, cell[1]] and free[cell[0], cell[1] + dj]):
                    continue  # no corner cutting
                new = base + step
                if new < cost.get((i, j), math.inf):
                    cost[(i, j)] = new
                    came[(i, j)] = cell
                    heapq.heappush(frontier, (new + math.dist((i, j), goal), (i, j)))
        path = [goal]
        while path[-1] != start:
            path.append(came[path[-1]])
        return path[::-1]

    def _segment_free(self, a: Point, b: Point, clearance: float | None = None) -> bool:
        clearance = self.clearance if clearance is None else clearance
        count = max(2, int(math.ceil(math.dist(a, b) / (0.5 * self.resolution))) + 1)
        t = np.linspace(0.0, 1.0, count)[:, None]
        points = (1.0 - t) * np.asarray(a, dtype=float) + t * np.asarray(b, dtype=float)
        return bool(np.all(np.asarray(self._margin(points)) >= clearance - 1e-9))

    def _shortcut(self, points: list[Point]) -> list[Point]:
        """Greedy line-of-sight pruning: from each kept point, jump to the farthest visible one."""
        kept = [points[0]]
        index = 0
        while index < len(points) - 1:
            nxt = len(points) - 1
            while nxt > index + 1 and not self._segment_free(points[index], points[nxt]):
                nxt -= 1
            kept.append(points[nxt])
            index = nxt
        return _dedupe(kept)


def _dedupe(points: list[Point]) -> list[Point]:
    out = [points[0]]
    for p in points[1:]:
        if math.dist(p, out[-1]) > 1e-9:
            out.append(p)
    return out
