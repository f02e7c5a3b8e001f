"""How a plant draws its bounded rate disturbance: constant, random, or worst case.

The disturbance is held over each control period (like the control) and
added to every rate of the plant's RK4 substeps.  Three models, each a pure
function of its seed so every controller of a study meets the same draws:

- ``constant``: one vertex of the box per rollout (a steady push, e.g. wind);
- ``random``: a new uniform draw from the box every control period;
- ``worst-case``: the minimiser of grad V(x) . d over the box, with V an
  *adversary value* (the robust value of the scenario in the studies): the
  disturbance the robust value was solved against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import MAX_DISTURBANCE_LEVEL
from svmpc.errors import ConfigError, StateError
from svmpc.simulation.closed_loop import Plant
from svmpc.systems.rate_disturbance import RateDisturbance

DISTURBANCE_MODES = ("worst-case", "random", "constant")
MAX_DISTURBANCE_LEVELS = 16  # bounds (or scales) of one sweep: each multiplies the study's rollouts


def check_disturbance_levels(levels: tuple[float, ...], option: str) -> tuple[float, ...]:
    """1-MAX_DISTURBANCE_LEVELS distinct finite levels >= 0 (bounds or scales of a sweep), else ConfigError."""
    if not all(np.isfinite(b) and b >= 0.0 for b in levels):
        raise ConfigError(f"{option}: every bound must be a finite number >= 0, got {list(levels)!r:.80}")
    if max(levels, default=0.0) > MAX_DISTURBANCE_LEVEL:  # 1e300 diverged the rollouts to non-finite states
        raise ConfigError(f"{option}: every bound must be at most {MAX_DISTURBANCE_LEVEL:g}, got {list(levels)!r:.80}")
    if not levels or len(set(levels)) != len(levels) or len(levels) > MAX_DISTURBANCE_LEVELS:
        raise ConfigError(f"{option}: expected 1-{MAX_DISTURBANCE_LEVELS} distinct bounds, got {list(levels)!r:.80}")
    return levels


def parse_disturbance_levels(text: str, option: str) -> tuple[float, ...]:
    """Comma-separated disturbance levels (see :func:`check_disturbance_levels`), else ConfigError."""
    try:
        levels = tuple(float(part.strip()) for part in str(text).split(","))
    except ValueError:
        raise ConfigError(f"{option}: expected comma-separated numbers, got {text!r:.80}") from None
    return check_disturbance_levels(levels, option)


@dataclass(frozen=True)
class DisturbanceDraw:
    """One plant disturbance: the box (already scaled), how it is drawn, and its seed."""

    disturbance: RateDisturbance
    mode: str
    seed: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        if self.mode not in DISTURBANCE_MODES:
            raise ConfigError(f"disturbance mode must be one of {', '.join(DISTURBANCE_MODES)}, got {self.mode!r}")

    def sampler(self, adversary: Any | None) -> Callable[[np.ndarray], np.ndarray]:
        """A fresh ``d(x)`` for one rollout (the random stream restarts from the seed)."""
        bound = self.disturbance.bound_vector
        rng = np.random.default_rng(list(self.seed))
        if self.mode == "constant":
            push = bound * rng.choice([-1.0, 1.0], size=bound.size)
            return lambda x: push
        if self.mode == "random":
            return lambda x: rng.uniform(-bound, bound)
        if adversary is None:
            raise ConfigError("the worst-case disturbance needs an adversary value function")

        def worst(x: np.ndarray) -> np.ndarray:
            try:
                _, gradient = adversary.value_and_gradient(x, extrapolate=True)
            except StateError:  # a state the value cannot read (already failed): no push
                return np.zeros_like(bound)
            return self.disturbance.worst_case(gradient)

        return worst


def disturbed_plant(plant_step: Callable[..., np.ndarray], failure_margin: Callable[[np.ndarray], float],
                    draw: DisturbanceDraw, adversary: Any | None, description: str,
                    refereed_step: Callable[..., tuple[np.ndarray, float]] | None = None,
                    referee: str = "") -> Plant:
    """A :class:`Plant` whose step applies ``draw``'s disturbance: ``plant_step(x, u, disturbance=d)``.

    ``refereed_step(x, u, disturbance=d)`` (optional) is the same step with the referee's verdict.
    """
    sample = draw.sampler(adversary)
    bounds = draw.disturbance.bound_vector

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return plant_step(x, u, disturbance=sample(x))

    judged = None
    if refereed_step is not None:
        def judged(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float]:
            return refereed_step(x, u, disturbance=sample(x))

    text = ", ".join(f"{b:g}" for b in bounds)
    return Plant(step=step, failure_margin=failure_margin,
                 description=f"{description}; {draw.mode} rate disturbance |d| <= ({text})",
                 refereed_step=judged, referee=referee)
