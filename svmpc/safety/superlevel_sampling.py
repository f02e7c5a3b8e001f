"""Seeded uniform samples of a set {x in a box : accept(x)} by rejection, and of a value's superlevel set."""

from __future__ import annotations

from typing import Callable

import numpy as np

from svmpc.errors import ConfigError
from svmpc.safety.grid_value_function import GridValueFunction

MAX_BATCHES = 1000

BatchScore = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # states -> (values, accepted mask)


def sample_box_where(
    score: BatchScore, lower: np.ndarray, upper: np.ndarray, count: int, rng: np.random.Generator,
    batch: int, max_draws: int, description: str,
) -> tuple[np.ndarray, np.ndarray, int]:
    """``count`` states uniform in the box with ``score``'s mask true, their values, and the draws used.

    Draws batches of ``batch`` states; a ConfigError naming ``description`` once
    ``max_draws`` states were drawn without enough accepted.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    states: list[np.ndarray] = []
    values: list[np.ndarray] = []
    total = draws = 0
    while total < count:
        if draws >= max_draws:
            raise ConfigError(f"{description} is too small to sample {count} states ({total} in {draws} draws)")
        x = rng.uniform(lower, upper, size=(batch, lower.size))
        v, accepted = score(x)
        states.append(x[accepted])
        values.append(np.asarray(v)[accepted])
        total += int(np.count_nonzero(accepted))
        draws += batch
    return np.concatenate(states)[:count], np.concatenate(values)[:count], draws


def sample_superlevel_set(
    vf: GridValueFunction, count: int, level: float, rng: np.random.Generator,
    lower: np.ndarray | None = None, upper: np.ndarray | None = None, below: float | None = None,
    near: tuple[np.ndarray, tuple[int, int], float] | None = None,
) -> np.ndarray:
    """``count`` states uniform in the box (default: the grid) with V >= ``level`` (and V < ``below``).

    With ``below`` the states lie in the band level <= V < below, the layer along the set's boundary.
    With ``near = (points, axes, radius)`` they also lie with their position (the state's ``axes``) within
    ``radius`` of one of the (k, 2) ``points`` (e.g. the obstacles' corners).
    Rejection sampling in batches of ``4 * count`` (at most ``MAX_BATCHES``); a
    ConfigError if the set is (nearly) empty in the box.
    """
    lower = np.asarray(vf.spec.lower if lower is None else lower, dtype=float)
    upper = np.asarray(vf.spec.upper if upper is None else upper, dtype=float)

    def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = vf.values_at(x)
        mask = (v >= level) if below is None else (v >= level) & (v < below)
        if near is not None:
            points, (a0, a1), radius = near
            gaps = np.hypot(x[:, a0, None] - points[None, :, 0], x[:, a1, None] - points[None, :, 1])
            mask = mask & (gaps.min(axis=1) <= radius)
        return v, mask

    described = f"{{V >= {level:g}}}" if below is None else f"the band {{{level:g} <= V < {below:g}}}"
    if near is not None:
        described += f" within {near[2]:g} of a corner"
    states, _, _ = sample_box_where(score, lower, upper, count, rng, 4 * count, MAX_BATCHES * 4 * count,
                                    f"the safe set {described} in this box")
    return states
