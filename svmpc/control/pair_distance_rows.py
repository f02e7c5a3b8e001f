"""The arm MPC's nearest-pair rows in Python: the K smallest pair distances >= margin, ascending.

:class:`CollisionResidual` serves every pair set that gives ``pair_count`` and
``pair_distances_and_jacobians(q)``: the sphere-obstacle pairs of an
:class:`~svmpc.geometry.arm_collision.ArmCollision` (``c_obstacles``) and the sphere-sphere pairs of a
:class:`~svmpc.geometry.self_collision.SelfCollision` (``c_self``, :mod:`svmpc.control.self_collision_rows`).
It is the Python twin of the compiled rows (native/arm_rows.cpp, through :mod:`svmpc.control.native_arm_rows`).
A subclass changes what the pairs are (:meth:`CollisionResidual._pairs`) and what else its cache depends on
(:meth:`CollisionResidual._version`): the movers' rows (:mod:`svmpc.control.moving_obstacle_rows`).
:class:`ScalarResidual` is the one-row twin for a value V(x) and its gradient.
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
        self._key: tuple[bytes, int] | None = None
        self._cached: tuple[np.ndarray, np.ndarray] = (np.zeros(self.rows), np.zeros((self.rows, self.nq)))

    def _version(self) -> int:
        """What the pairs depend on besides q (0: nothing)."""
        return 0

    def _pairs(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every pair's distance and d/dq."""
        return self.collision.pair_distances_and_jacobians(q)

    def _evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = (q.tobytes(), self._version())
        if key != self._key:
            distances, jacobians = self._pairs(q)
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


class ScalarResidual(crocoddyl.ResidualModelAbstract):
    """r(x) = scale * v(x) (1 row), with v and dv/dx from :meth:`value_and_gradient` (evaluated once per x)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, scale: float = 1.0):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 1, nu, True, True, False)
        self.scale = float(scale)
        self._key: tuple[bytes, int] | None = None
        self._cached: tuple[float, np.ndarray] = (0.0, np.zeros(state.nx))

    def value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        raise NotImplementedError

    def _version(self) -> int:
        """What v depends on besides x (0: nothing)."""
        return 0

    def _evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        # calcDiff follows calc at the same x: evaluate v and its gradient once
        x = np.asarray(x, dtype=float)
        key = (x.tobytes(), self._version())
        if key != self._key:
            value, gradient = self.value_and_gradient(x)
            self._key, self._cached = key, (float(value), np.asarray(gradient, dtype=float))
        return self._cached

    def calc(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        data.r[0] = self.scale * self._evaluate(x)[0]

    def calcDiff(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        data.Rx = self.scale * self._evaluate(x)[1].reshape(1, -1)

    def createData(self, collector: Any) -> Any:
        return crocoddyl.ResidualDataAbstract(self, collector)
