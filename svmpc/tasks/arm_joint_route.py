"""A route in joint space from the arm's configuration to a goal configuration, around the obstacles.

The end-effector goal cost is myopic: with a panel between the tool and its goal, the MPC presses
the arm against the panel, where the distance to the goal has a local minimum (docs/arms.md,
"Where SV-MPC stalled").  A route of configurations that keep every collision sphere ``clearance``
from the obstacles lets the cost pull the whole arm around instead (:class:`JointRoutePursuit`).
The route only shapes the cost: the MPC's rows and SV-MPC's braking certificate are unchanged, and
a route the arm cannot follow safely is still refused by them.

Planning: the straight segment if it is free, else the shortest of ``ROUTE_TRIES`` seeded
RRT-Connect searches (Kuffner & LaValle 2000), each shortcut, that sample the joint ranges within
``SAMPLE_SPREAD`` rad of the box spanned by the two ends (a route that stays near them: an RRT over
the whole ranges wanders), segments checked every ``resolution`` rad.  A route that is not found
within ``max_samples`` a try is None (the cost stays the plain goal distance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

DEFAULT_CLEARANCE = 0.03  # m between every sphere and every obstacle along the route
DEFAULT_RESOLUTION = 0.05  # rad: the largest joint move between two checked configurations
DEFAULT_MAX_SAMPLES = 2000
DEFAULT_STEP = 0.4  # rad: the RRT's extension step (Euclidean, joint space)
ROUTE_TRIES = 4  # RRT-Connect searches; the shortest route is kept
SAMPLE_SPREAD = 1.0  # rad beyond the box of the two ends that the searches sample


# free(Q): for configurations Q (m, n), whether each is free (m booleans); one batched call per segment
FreeTest = Callable[[np.ndarray], np.ndarray]


def segment_free(free: FreeTest, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    """Whether every configuration on a -> b (checked every ``resolution`` rad, per joint) is free."""
    count = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / resolution)))
    return bool(np.all(free(a + (b - a) * (np.arange(1, count + 1)[:, None] / count))))


def _free_one(free: FreeTest, q: np.ndarray) -> bool:
    return bool(free(q[None, :])[0])


def route_length(route: list[np.ndarray]) -> float:
    """The route's length in joint space (rad, Euclidean)."""
    return float(sum(np.linalg.norm(b - a) for a, b in zip(route[:-1], route[1:])))


def plan_joint_route(free: FreeTest, start: np.ndarray, goal: np.ndarray,
                     lower: np.ndarray, upper: np.ndarray, resolution: float = DEFAULT_RESOLUTION,
                     max_samples: int = DEFAULT_MAX_SAMPLES, step: float = DEFAULT_STEP,
                     seed: int = 0, tries: int = ROUTE_TRIES,
                     end_free: FreeTest | None = None) -> list[np.ndarray] | None:
    """The shortest of ``tries`` routes start, ..., goal whose segments are free (``free(Q)``), or None.

    An end that is not free (the arm may start, or rest at its goal, closer than the clearance) keeps
    one segment, which must end in free space and pass ``end_free`` (a weaker test, say collision free)
    all along; without ``end_free`` only that segment's far end is checked."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    low = np.maximum(np.asarray(lower, dtype=float), np.minimum(start, goal) - SAMPLE_SPREAD)
    high = np.minimum(np.asarray(upper, dtype=float), np.maximum(start, goal) + SAMPLE_SPREAD)
    best: list[np.ndarray] | None = None
    for attempt in range(tries):
        route = _connect(free, start, goal, low, high, resolution, max_samples, step, seed + attempt, end_free)
        if route is not None and len(route) == 2:
            return route  # the straight segment
        if route is not None and (best is None or route_length(route) < route_length(best)):
            best = route
    return best


def _connect(free: FreeTest, start: np.ndarray, goal: np.ndarray,
             lower: np.ndarray, upper: np.ndarray, resolution: float, max_samples: int, step: float,
             seed: int, end_free: FreeTest | None = None) -> list[np.ndarray] | None:
    """One RRT-Connect search: configurations start, ..., goal whose segments are free, or None.

    The ends themselves need not be free (the arm may start, or rest at its goal, closer than the
    clearance): a segment from an end that is not must end in free space and pass ``end_free`` on
    the way (every configuration but its first, without ``end_free``)."""
    start_ok, goal_ok = _free_one(free, start), _free_one(free, goal)

    def link(a: np.ndarray, b: np.ndarray, from_start: bool) -> bool:
        root, ok = (start, start_ok) if from_start else (goal, goal_ok)
        if not ok and np.array_equal(a, root):
            return _free_one(free, b) and (end_free is None or segment_free(end_free, a, b, resolution))
        return segment_free(free, a, b, resolution)

    if start_ok and goal_ok and segment_free(free, start, goal, resolution):
        return [start, goal]
    rng = np.random.default_rng(seed)
    trees = ([start], [-1]), ([goal], [-1])  # nodes, parents: from the start, from the goal

    def extend(tree: tuple[list, list], target: np.ndarray, from_start: bool) -> int | None:
        nodes, parents = tree
        near = int(np.argmin([float(np.linalg.norm(n - target)) for n in nodes]))
        delta = target - nodes[near]
        length = float(np.linalg.norm(delta))
        new = target if length <= step else nodes[near] + delta * (step / length)
        if not link(nodes[near], new, from_start):
            return None
        nodes.append(new)
        parents.append(near)
        return len(nodes) - 1

    def path(tree: tuple[list, list], index: int) -> list[np.ndarray]:
        nodes, parents = tree
        out = []
        while index != -1:
            out.append(nodes[index])
            index = parents[index]
        return out

    for sample in range(max_samples):
        grow, other = (0, 1) if sample % 2 == 0 else (1, 0)
        target = rng.uniform(lower, upper)
        added = extend(trees[grow], target, grow == 0)
        if added is None:
            continue
        new = trees[grow][0][added]
        while True:  # connect: the other tree steps towards the new node until it reaches it or is blocked
            reached = extend(trees[other], new, other == 0)
            if reached is None:
                break
            if np.array_equal(trees[other][0][reached], new):
                first, second = (path(trees[0], added), path(trees[1], reached)) if grow == 0 else \
                    (path(trees[0], reached), path(trees[1], added))
                return shortcut(free, first[::-1] + second[1:], resolution, start_ok, goal_ok)
    return None


def shortcut(free: FreeTest, route: list[np.ndarray], resolution: float,
             start_ok: bool = True, goal_ok: bool = True) -> list[np.ndarray]:
    """The route with every node dropped whose neighbours see each other (greedy, from the start); an
    end that is not free keeps its one segment."""
    out = [route[0]]
    i = 0
    while i < len(route) - 1:
        j = len(route) - 1
        while j > i + 1:
            if (i > 0 or start_ok) and (j < len(route) - 1 or goal_ok) and \
                    segment_free(free, route[i], route[j], resolution):
                break
            j -= 1
        out.append(route[j])
        i = j
    return out


@dataclass
class JointRoutePursuit:
    """Follows a joint route: the configuration ``lookahead`` rad ahead of the closest point of the route.

    ``carrot(q)`` is that configuration (the route's end once within ``lookahead`` of it); the
    progress along the route never goes back."""

    route: list[np.ndarray]
    lookahead: float = 0.6  # rad
    _segment: int = 0

    def carrot(self, q: np.ndarray) -> np.ndarray:
        route = self.route
        best, best_s, best_d = self._segment, 0.0, math.inf
        for i in range(self._segment, len(route) - 1):
            a, b = route[i], route[i + 1]
            d = b - a
            s = float(np.clip(np.dot(q - a, d) / max(float(np.dot(d, d)), 1e-12), 0.0, 1.0))
            dist = float(np.linalg.norm(a + s * d - q))
            if dist < best_d:
                best, best_s, best_d = i, s, dist
        self._segment = best
        left = self.lookahead
        point, i = route[best] + best_s * (route[best + 1] - route[best]) if len(route) > 1 else route[0], best
        while i < len(route) - 1:
            span = float(np.linalg.norm(route[i + 1] - point))
            if span >= left:
                return point + (route[i + 1] - point) * (left / max(span, 1e-12))
            left -= span
            point, i = route[i + 1], i + 1
        return route[-1].copy()

    def at_end(self, q: np.ndarray) -> bool:
        """Whether the route's end is the carrot (within ``lookahead`` of q along the route)."""
        return bool(np.array_equal(self.carrot(q), self.route[-1]))
