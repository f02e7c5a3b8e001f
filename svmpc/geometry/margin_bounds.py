"""Sound lower bounds of a failure margin l over boxes of states (for the deterministic certificate).

* A planar geometry's l is a signed distance in the plane (:mod:`svmpc.geometry.planar_shapes`):
  every shape's clearance, and their minimum, is 1-Lipschitz in (px, py).  Over a box,
  l >= l(centre) - (half-diagonal of the box's position part), less 1e-9 for the round-off of
  evaluating l at the centre (float64, coordinates of a few metres: ~1e-15).
* A user function (``FunctionFailure``) is bounded by interval arithmetic over its jax trace
  (:mod:`svmpc.systems.interval_code`); a function that cannot be translated is refused.
* A combined margin takes the minimum of its parts' bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.errors import ConfigError
from svmpc.geometry.failure_geometry import CombinedFailure, FunctionFailure, PlanarFailureGeometry

LIPSCHITZ_SLACK = 1e-12  # relative: a half-plane's normal is unit to within 4e-16
ROUND_OFF = 1e-9  # absolute, metres


class MarginBound:
    """``lower(lo, hi)``: a lower bound of l over each box [lo, hi] (N, n) -> (N,)."""

    def __init__(self, failure: Any, state_dim: int):
        self.failure = failure
        self.state_dim = state_dim
        self._parts = _parts(failure, state_dim)

    def lower(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The bound on every box."""
        return np.minimum.reduce([part(np.asarray(lo, float), np.asarray(hi, float)) for part in self._parts])


def _parts(failure: Any, state_dim: int) -> list:
    if isinstance(failure, PlanarFailureGeometry):
        return [_lipschitz_bound(failure)]
    if isinstance(failure, FunctionFailure):
        return [_interval_bound(failure, state_dim)]
    if isinstance(failure, CombinedFailure):
        return [bound for part in failure.parts for bound in _parts(part, state_dim)]
    raise ConfigError(f"the deterministic certificate cannot bound a failure margin of type "
                      f"{type(failure).__name__}: give a planar geometry or a jax.numpy function")


def _lipschitz_bound(geometry: PlanarFailureGeometry):
    a0, a1 = geometry.position_axes

    def bound(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        centre = 0.5 * (lo + hi)
        half = 0.5 * np.hypot(hi[:, a0] - lo[:, a0], hi[:, a1] - lo[:, a1])
        return geometry.margin_grid(centre) - half * (1.0 + LIPSCHITZ_SLACK) - ROUND_OFF

    return bound


def _interval_bound(failure: FunctionFailure, state_dim: int):
    from svmpc.systems.interval_code import Interval, compile_interval_function
    from svmpc.systems.scalar_code import UnsupportedTrace

    try:
        code = compile_interval_function(failure.function, [np.zeros(state_dim)], failure.name)
    except UnsupportedTrace as exc:
        raise ConfigError(f"the deterministic certificate cannot bound the failure function "
                          f"{failure.name!r}: {exc}") from None

    def bound(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        out = code([Interval(lo[:, i], hi[:, i]) for i in range(state_dim)])[0][0]
        return out.lo

    return bound
