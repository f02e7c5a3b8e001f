"""A conservative broad phase for the arm's collision rows: the pairs that can come near within a horizon.

Sphere s's centre moves at most D_s = sum_i rho[s, i] travel_i when every joint i moves at most travel_i
(rho: :meth:`SphereModel.reach_radii`, |dc_s/dt| <= sum_i rho[s, i] |dq_i/dt| integrated along the joint
path).  A sphere-obstacle pair whose distance at q0 exceeds D_s + threshold therefore stays farther than
``threshold`` at every configuration within that travel; :class:`BroadPhase` drops it for the step.
"""

from __future__ import annotations

import numpy as np

from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision, PairSubset


def joint_travel_bound(v0: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, horizon: int, dt: float,
                       tolerance: float) -> np.ndarray:
    """Per joint, a bound on |q_k - q_0| over the nodes k <= ``horizon`` of any plan whose rows hold.

    The plan is semi-implicit Euler (v_{k+1} = v_k + dt a_k, q_{k+1} = q_k + dt v_{k+1}) from (q_0, v0)
    with |v_k| <= v_max (k >= 1), |a_k| <= a_max and every dynamics gap, each within ``tolerance``:
    |v_j| <= min(v_max + tol, |v0| + tol + j (dt (a_max + tol) + tol)), and the gaps add tol per node.
    """
    if horizon < 1 or not dt > 0.0 or not tolerance >= 0.0:
        raise ConfigError(f"travel bound: needs horizon >= 1, dt > 0, tolerance >= 0; got {horizon}, {dt}, "
                          f"{tolerance}")
    tol = float(tolerance)
    j = np.arange(1, horizon + 1)[:, None]
    speed = np.minimum(np.asarray(v_max) + tol, np.abs(v0) + tol + j * (dt * (np.asarray(a_max) + tol) + tol))
    return (dt * speed + tol).sum(axis=0) + tol


class BroadPhase:
    """The pairs kept for this MPC step (``subset``; None keeps every pair) and the bound of the dropped ones.

    ``floor`` is a lower bound on every dropped pair's distance within the step's travel (>= threshold);
    ``version`` changes at every update (residuals key their caches on it).
    """

    def __init__(self, collision: ArmCollision, threshold: float) -> None:
        if not np.isfinite(threshold):
            raise ConfigError(f"broad phase: threshold must be finite, got {threshold}")
        self.collision = collision
        self.threshold = float(threshold)
        self._rho = collision.spheres.reach_radii()  # (m, nv)
        self.subset: PairSubset | None = None
        self.floor = np.inf
        self.version = 0

    def sphere_travel(self, travel: np.ndarray) -> np.ndarray:
        """D_s (m,): how far each sphere centre can move when joint i moves at most travel_i."""
        return self._rho @ np.abs(np.asarray(travel, dtype=float))

    def update(self, q0: np.ndarray, travel: np.ndarray) -> None:
        """Keep the pairs whose distance at q0 is <= D_s + threshold (all of them: ``subset`` None)."""
        lower = (self.collision.pair_distances(q0) - self.sphere_travel(travel)[:, None]).reshape(-1)
        dropped = lower > self.threshold
        self.version += 1
        if not np.any(dropped):
            self.subset, self.floor = None, np.inf
            return
        self.subset = self.collision.pair_subset(np.flatnonzero(~dropped))
        self.floor = float(np.min(lower[dropped]))

    def clear(self) -> None:
        """Keep every pair again."""
        self.subset, self.floor = None, np.inf
        self.version += 1
