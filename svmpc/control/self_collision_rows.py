"""The arm MPC's self-collision rows in Python (``c_self``): the K nearest sphere-pair distances >= margin.

:class:`SelfCollisionResidual` is the Python twin of the compiled ``SelfPairResidual``
(native/self_pairs.hpp, through :mod:`svmpc.control.native_arm_rows`): r(x) = scale times the
``rows`` smallest pair distances of :class:`~svmpc.geometry.self_collision.SelfCollision`,
ascending (ties in pair order), every pair in pair order when there are no more than ``rows``.
"""

from __future__ import annotations

import crocoddyl

from svmpc.control.pair_distance_rows import CollisionResidual
from svmpc.geometry.self_collision import SelfCollision

DEFAULT_SELF_ROWS = 4  # the nearest self pairs each node's QP sees (the others are >= the K-th)


class SelfCollisionResidual(CollisionResidual):
    """r(x) = scale * the ``rows`` smallest sphere-pair distances of the arm, ascending (q-dependent)."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, pairs: SelfCollision, scale: float = 1.0,
                 rows: int = DEFAULT_SELF_ROWS):
        super().__init__(state, nu, pairs, scale, rows)
