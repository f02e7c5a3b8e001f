"""A Cartesian value grid: bounds, node counts, periodic axes, axis names."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Uniform grid over a box.

    Non-periodic axis ``i`` has nodes ``lower[i] + k * (upper[i]-lower[i])/(shape[i]-1)``
    (both ends included); a periodic axis covers ``[lower, upper)`` with
    ``shape[i]`` nodes spaced ``(upper-lower)/shape[i]`` (the end is the start).
    This matches hj_reachability's grid construction.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]
    axis_names: tuple[str, ...]

    def __post_init__(self) -> None:
        n = len(self.shape)
        if not (len(self.lower) == len(self.upper) == len(self.periodic) == len(self.axis_names) == n):
            raise ValueError("GridSpec fields must all have one entry per axis")

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def spacings(self) -> tuple[float, ...]:
        """Node spacing along each axis."""
        return tuple(
            (hi - lo) / (n if per else n - 1)
            for lo, hi, n, per in zip(self.lower, self.upper, self.shape, self.periodic)
        )

    def coordinate_vectors(self) -> list[np.ndarray]:
        """Node coordinates along each axis."""
        return [
            lo + h * np.arange(n)
            for lo, h, n in zip(self.lower, self.spacings, self.shape)
        ]

    def node_states(self) -> np.ndarray:
        """All node states, shape ``shape + (ndim,)``."""
        return np.stack(np.meshgrid(*self.coordinate_vectors(), indexing="ij"), axis=-1)

    def to_dict(self) -> dict:
        return {
            "lower": list(self.lower),
            "upper": list(self.upper),
            "shape": list(self.shape),
            "periodic": list(self.periodic),
            "axis_names": list(self.axis_names),
        }
