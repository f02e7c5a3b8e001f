"""The arm MPC's nearest-pair rows in Python: the K smallest pair distances >= margin, ascending.

:class:`CollisionResidual` serves every pair set that gives ``pair_count`` and
``pair_distances_and_jacobians(q)``: the sphere-obstacle pairs of an
:class:`~svmpc.geometry.arm_collision.ArmCollision` (``c_obstacles``) and the sphere-sphere pairs of a
:class:`~svmpc.geometry.self_collision.SelfCollision` (``c_self``, :mod:`svmpc.control.self_collision_rows`).
It is the Python twin of the compiled rows (native/arm_rows.cpp, through :mod:`svmpc.control.native_arm_rows`).
"""

from __future__ import annotations

from typing import Any

import crocoddyl
import numpy as np


class CollisionResidual(crocoddyl.ResidualModelAbstract):
    """r(x) = the ``rows`` smallest pair distances of ``collision``, ascending (q-dependent): sphere-obstacle
    pairs of an :class:`ArmCollision`, or sphere-sphere pairs of a
    :class:`~svmpc.geometry.self_collision.SelfCollision` (both give ``pair_count`` and
    ``pair_distances_and_jacobians``)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, collision: Any, scale: float = 1.0,
                 rows: int = 8):
        self.pairs = collision.pair_count
        self.rows = max(1, min(int(rows), self.pairs))
        crocoddyl.ResidualModelAbstract.__init__(self, state, self.rows, nu, True, False, False)
        self.scale = float(scale)
        self.collision = collision
        self.nq = state.nq
        self._key: bytes | None = None
        self._cached: tuple[np.ndarray, np.ndarray] = (np.zeros(self.rows), np.zeros((self.rows, self.nq)))

    def _evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = q.tobytes()
        if key != self._key:
            distances, jacobians = self.collision.pair_distances_and_jacobians(q)
            if self.rows < self.pairs:  # ties in pair order, as the compiled rows
                nearest = np.argsort(distances, kind="stable")[: self.rows]
                distances, jacobians = distances[nearest], jacobians[nearest]
            self._key, self._cached = key, (distances, jacobians)
        return self._cached

    def calc(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        data.r[:] = self.scale * self._evaluate(np.asarray(x[: self.nq], dtype=float))[0]

    def calcDiff(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        jac = self._evaluate(np.asarray(x[: self.nq], dtype=float))[1]
        rx = np.zeros((self.rows, 2 * self.nq))
        rx[:, : self.nq] = self.scale * jac
        data.Rx = rx

    def createData(self, collector: Any) -> Any:
        return crocoddyl.ResidualDataAbstract(self, collector)
