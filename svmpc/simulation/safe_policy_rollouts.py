"""Soundness check of a safe set by simulation: drive sampled states with the safe policy.

If V is a correct safety value function, every state with V(x) >= margin kept
under ``safe_control`` stays out of the failure set.  This module samples such
states, integrates them in a batch with a fine RK4 step and counts failures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from svmpc.safety.grid_value_function import GridValueFunction


@dataclass(frozen=True)
class SoundnessResult:
    """Outcome of a safe-policy rollout batch."""

    samples: int
    failures: int
    margin: float
    duration: float
    time_step: float
    failed_initial_states: np.ndarray
    failure_initial_values: np.ndarray

    @property
    def failure_rate(self) -> float:
        return self.failures / self.samples if self.samples else 0.0

    def summary(self) -> str:
        return (
            f"{self.failures}/{self.samples} sampled states with V >= {self.margin:g} entered the "
            f"failure set within {self.duration:g} s under the safe policy "
            f"(RK4, dt = {self.time_step:g} s): rate {100 * self.failure_rate:.2f}%"
        )


def check_safe_policy(
    vf: GridValueFunction,
    initial_states: np.ndarray,
    failure_margin: Callable[[np.ndarray], np.ndarray],
    duration: float,
    time_step: float,
    margin: float,
) -> SoundnessResult:
    """Roll every state out under ``vf.safe_controls``; count those that ever have l < 0."""
    states = np.array(initial_states, dtype=float)
    failed = failure_margin(states) < 0.0
    for _ in range(int(round(duration / time_step))):
        controls = vf.safe_controls(states)
        states = vf.system.rk4_step(states, controls, time_step)
        failed |= failure_margin(states) < 0.0
    return SoundnessResult(
        samples=len(states), failures=int(failed.sum()), margin=margin, duration=duration,
        time_step=time_step, failed_initial_states=np.asarray(initial_states)[failed],
        failure_initial_values=vf.values_at(np.asarray(initial_states)[failed], extrapolate=True),
    )
