"""A planar study's rollout outcome (:class:`TrialOutcome`), from a closed loop's result (:func:`outcome_of`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from svmpc.simulation.metrics import percentiles_ms


@dataclass(frozen=True)
class TrialOutcome:
    """One rollout of one method from one initial state."""

    trial: int
    method: str
    failed: bool
    failure_step: int | None
    min_margin: float
    cost: float
    fallback_steps: int
    rejected_plan: bool
    solve_times: np.ndarray
    qp_iterations: np.ndarray
    states: np.ndarray
    # the referee's (l along the continuous path; None: not refereed)
    referee_min_margin: float | None = None
    referee_failure_step: int | None = None
    # among a moving agent ([mover], svmpc.studies.mover_trials): the arrival time (None: not arrived), and
    # the plans whose first step SV-MPC's one-period check refused
    arrival_time: float | None = None
    one_step_overrides: int = 0

    def summary(self) -> dict[str, Any]:
        timing = percentiles_ms(self.solve_times)
        return {
            "trial": self.trial, "method": self.method, "success": not self.failed,
            "failure_step": self.failure_step, "min_margin": self.min_margin, "cost": self.cost,
            "referee_min_margin": self.referee_min_margin, "referee_failure_step": self.referee_failure_step,
            "fallback_steps": self.fallback_steps, "rejected_plan": self.rejected_plan,
            "solve_ms_median": timing["median"], "solve_ms_max": timing["max"],
            "qp_iterations_median": float(np.median(self.qp_iterations)) if self.qp_iterations.size else 0.0,
            "arrival_time": self.arrival_time, "one_step_overrides": self.one_step_overrides,
        }


def outcome_of(result: Any, trial: int, method: Any, **extra: Any) -> TrialOutcome:
    """The :class:`TrialOutcome` of ``method`` (its ``key``) from a rollout's :class:`~svmpc.simulation.closed_loop.RolloutResult`."""
    records = result.records
    return TrialOutcome(
        trial=trial, method=method.key, failed=result.failed, failure_step=result.failure_step,
        min_margin=result.min_margin, cost=result.cost, fallback_steps=result.fallback_count,
        rejected_plan=result.fallback_count > 0,
        solve_times=np.array([r.solve_time for r in records]),
        qp_iterations=np.array([r.qp_iterations for r in records]), states=result.states,
        referee_min_margin=result.referee_min_margin, referee_failure_step=result.referee_failure_step, **extra,
    )
