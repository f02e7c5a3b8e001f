"""A bounded additive disturbance on chosen state rates.

x' = f(x) + G(x) u + d with |d_i| <= b_i on the disturbed axes and d_i = 0 on
the others.  The grid value treats d as an adversary that minimises the value
(the robust avoid game); the plant samples it (see
:mod:`svmpc.simulation.disturbance_models`).  On a saturated axis (a speed
limit) the total rate is blocked at the limit like the control's, so neither
player can push the state past it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svmpc.errors import ConfigError


@dataclass(frozen=True)
class RateDisturbance:
    """|d_i| <= bounds[k] on state axis ``axes[k]``; zero elsewhere."""

    axes: tuple[int, ...]
    bounds: tuple[float, ...]
    state_dim: int

    def __post_init__(self) -> None:
        if len(self.axes) != len(self.bounds):
            raise ConfigError("disturbance: one bound per disturbed axis")
        if len(set(self.axes)) != len(self.axes):
            raise ConfigError("disturbance: an axis is listed twice")
        for axis, bound in zip(self.axes, self.bounds):
            if not 0 <= axis < self.state_dim:
                raise ConfigError(f"disturbance: axis {axis} outside the {self.state_dim} state axes")
            if not (np.isfinite(bound) and bound >= 0.0):
                raise ConfigError(f"disturbance: the bound on axis {axis} must be finite and >= 0, got {bound}")

    @property
    def bound_vector(self) -> np.ndarray:
        """b as a full state-size vector (0 on undisturbed axes)."""
        b = np.zeros(self.state_dim)
        b[list(self.axes)] = self.bounds
        return b

    @property
    def is_zero(self) -> bool:
        return not any(b > 0.0 for b in self.bounds)

    def scaled(self, factor: float) -> "RateDisturbance":
        """The same axes with every bound multiplied by ``factor`` (>= 0)."""
        if not (np.isfinite(factor) and factor >= 0.0):
            raise ConfigError(f"disturbance scale must be finite and >= 0, got {factor}")
        return RateDisturbance(self.axes, tuple(float(b) * factor for b in self.bounds), self.state_dim)

    def worst_case(self, gradient: np.ndarray) -> np.ndarray:
        """The disturbance minimising grad V . d over the box (vectorised over leading axes).

        Ties (a zero gradient component) take +b, as hj_reachability's box does.
        """
        gradient = np.asarray(gradient, dtype=float)
        b = self.bound_vector
        return np.where(gradient > 0.0, -b, b)

    def describe(self, state_names: tuple[str, ...]) -> dict[str, float]:
        """{axis name: bound} (what the safety hash and the results record)."""
        return {state_names[a]: float(b) for a, b in zip(self.axes, self.bounds)}


def disturbance_from_bounds(bounds: dict[str, float], state_names: tuple[str, ...], where: str) -> RateDisturbance:
    """A :class:`RateDisturbance` from {state axis name: bound}; ConfigError naming ``where`` otherwise."""
    axes, values = [], []
    for name, bound in bounds.items():
        if name not in state_names:
            raise ConfigError(f"{where}.{name}: not a state axis of this system ({', '.join(state_names)})")
        axes.append(state_names.index(name))
        values.append(float(bound))
    order = np.argsort(axes)
    try:
        return RateDisturbance(tuple(int(axes[i]) for i in order), tuple(values[i] for i in order), len(state_names))
    except ConfigError as error:
        raise ConfigError(f"{where}: {error}") from None
