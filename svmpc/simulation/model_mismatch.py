"""Model mismatch on the plant: what the controllers' model gets wrong.

``--mismatch K`` (K >= 0, each unit 10 %):

- grid systems: the plant's actuators saturate at (1 - 0.1 K) times the model's
  control box (:func:`weakened_actuators`): for the Dubins car both the
  acceleration and the turn-rate bounds are K x 10 % lower than the model's;
- the arm: every link's mass and rotational inertia is (1 + 0.1 K) times the
  model's (:func:`svmpc.studies.arm_compare.compare_plant`): the same torque
  accelerates the arm less, so braking takes longer than the value assumes.
"""

from __future__ import annotations

import math

import numpy as np

from svmpc.errors import ConfigError
from svmpc.simulation.closed_loop import Plant

MISMATCH_UNIT = 0.1  # one unit of --mismatch: 10 %
MAX_MISMATCH = 9.0  # K = 10 would leave a grid plant no actuator at all


def check_mismatch(mismatch: float, option: str = "--mismatch") -> float:
    """K as a float in [0, MAX_MISMATCH], else ConfigError."""
    if not (isinstance(mismatch, (int, float)) and math.isfinite(mismatch) and 0.0 <= mismatch <= MAX_MISMATCH):
        raise ConfigError(f"{option} must be a finite number in [0, {MAX_MISMATCH:g}], got {mismatch}")
    return float(mismatch)


def weakened_actuators(plant: Plant, lower: np.ndarray, upper: np.ndarray, mismatch: float) -> Plant:
    """``plant`` whose controls are clipped to (1 - 0.1 K) x the box [lower, upper] (K = 0: unchanged)."""
    factor = 1.0 - MISMATCH_UNIT * check_mismatch(mismatch)
    if factor == 1.0:
        return plant
    low, high = factor * np.asarray(lower, dtype=float), factor * np.asarray(upper, dtype=float)
    base_step, base_refereed = plant.step, plant.refereed_step
    judged = None if base_refereed is None else (lambda x, u: base_refereed(x, np.clip(u, low, high)))
    return Plant(step=lambda x, u: base_step(x, np.clip(u, low, high)), failure_margin=plant.failure_margin,
                 description=f"{plant.description}; actuators saturate at {factor:g} x the model's control box",
                 refereed_step=judged, referee=plant.referee)
