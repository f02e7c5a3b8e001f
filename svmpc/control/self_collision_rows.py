"""The arm MPC's self-collision rows in Python (``c_self``): the K nearest sphere-pair distances >= margin.

:class:`SelfCollisionResidual` is the Python twin of the compiled ``SelfPairResidual``
(native/self_pairs.hpp, through :mod:`svmpc.control.native_arm_rows`): r(x) = scale times the
``rows`` smallest pair distances of :class:`~svmpc.geometry.self_collision.SelfCollision`,
ascending (ties in pair order), every pair in pair order when there are no more than ``rows``.
"""

from __future__ import annotations

from typing import Any

import crocoddyl
import numpy as np

from svmpc.geometry.self_collision import SelfCollision

DEFAULT_SELF_ROWS = 4  # the nearest self pairs each node's QP sees (the others are >= the K-th)


class SelfCollisionResidual(crocoddyl.ResidualModelAbstract):
    """r(x) = scale * the ``rows`` smallest sphere-pair distances of the arm, ascending (q-dependent)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, pairs: SelfCollision, scale: float = 1.0,
                 rows: int = DEFAULT_SELF_ROWS):
        self.pairs = pairs.pair_count
        self.rows = max(1, min(int(rows), self.pairs))
        crocoddyl.ResidualModelAbstract.__init__(self, state, self.rows, nu, True, False, False)
        self.scale = float(scale)
        self.collision = pairs
        self.nq = state.nq
        self._key: bytes | None = None
        self._cached: tuple[np.ndarray, np.ndarray] = (np.zeros(self.rows), np.zeros((self.rows, self.nq)))

    def _evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = q.tobytes()
        if key != self._key:
            distances, jacobians = self.collision.pair_distances_and_jacobians(q)
            if self.rows < self.pairs:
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
