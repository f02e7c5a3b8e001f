"""Seeded uniform samples of a value function's superlevel set {V >= level} inside a box."""

from __future__ import annotations

import numpy as np

from svmpc.errors import ConfigError
from svmpc.safety.grid_value_function import GridValueFunction

MAX_BATCHES = 1000


def sample_superlevel_set(
    vf: GridValueFunction, count: int, level: float, rng: np.random.Generator,
    lower: np.ndarray | None = None, upper: np.ndarray | None = None,
) -> np.ndarray:
    """``count`` states uniform in the box (default: the grid) with V >= ``level``.

    Rejection sampling in batches of ``4 * count``; a ConfigError if the set is
    (nearly) empty in the box.
    """
    lower = np.asarray(vf.spec.lower if lower is None else lower, dtype=float)
    upper = np.asarray(vf.spec.upper if upper is None else upper, dtype=float)
    accepted: list[np.ndarray] = []
    total = 0
    for _ in range(MAX_BATCHES):
        batch = rng.uniform(lower, upper, size=(4 * count, lower.size))
        keep = batch[vf.values_at(batch) >= level]
        accepted.append(keep)
        total += len(keep)
        if total >= count:
            return np.concatenate(accepted)[:count]
    raise ConfigError(f"could only sample {total} of {count} states with V >= {level:g}: "
                      f"is the safe set empty in this box?")
