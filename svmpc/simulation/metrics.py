"""Metrics of the paper's tables.

* rollout success rate: share of trials whose simulated state never entered the
  failure set during the task horizon;
* "% trajectories with higher cost compared to" a reference method: among the
  trials where both the row's method and the reference succeed, the share where
  the row's cost exceeds the reference's.  "Exceeds" means by more than a
  relative 1e-9: two methods that execute the same trajectory (no constraint
  active) differ only by floating-point noise, which must not count.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np

COST_RELATIVE_TOLERANCE = 1e-9


def success_rate(failed: Sequence[bool]) -> float:
    """Fraction of trials that never entered the failure set."""
    failed = np.asarray(failed, dtype=bool)
    return float(np.mean(~failed)) if failed.size else float("nan")


def higher_cost_share(
    costs: Sequence[float], failed: Sequence[bool],
    reference_costs: Sequence[float], reference_failed: Sequence[bool],
) -> tuple[float, int]:
    """Share of jointly successful trials where ``costs`` exceed the reference, and their count."""
    both = ~np.asarray(failed, bool) & ~np.asarray(reference_failed, bool)
    count = int(both.sum())
    if count == 0:
        return float("nan"), 0
    reference = np.asarray(reference_costs, float)[both]
    higher = np.asarray(costs, float)[both] > reference * (1.0 + COST_RELATIVE_TOLERANCE)
    return float(np.mean(higher)), count


def percentiles_ms(seconds: Sequence[float]) -> dict[str, float]:
    """Median, p95, p99 and max of durations given in seconds, in milliseconds."""
    values = 1e3 * np.asarray(seconds, dtype=float)
    if values.size == 0:
        return {"median": float("nan"), "p95": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
    }


def referee_verdict(outcomes: Iterable[Any]) -> tuple[int | None, float | None]:
    """The referee's collisions and smallest clearance over rollouts with ``referee_min_margin`` and
    ``referee_failure_step`` (None, None when none was refereed)."""
    judged = [o for o in outcomes if o.referee_min_margin is not None]
    if not judged:
        return None, None
    return (sum(1 for o in judged if o.referee_failure_step is not None),
            float(min(o.referee_min_margin for o in judged)))


def referee_cell(collisions: int | None, clearance: float | None) -> str:
    """A table cell "collisions / min clearance", or "-" when not refereed."""
    return "-" if collisions is None else f"{collisions} / {clearance:.4f}"
