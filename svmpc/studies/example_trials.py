"""Choose what Figure 1 shows: an informative example trial and the trajectories per method."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def pick_example_trial(outcomes: Sequence, reference_key: str) -> int:
    """The trial where the reference succeeds and the most other methods fail (ties: lowest index)."""
    trials = sorted({o.trial for o in outcomes})
    best, best_failures = trials[0], -1
    for trial in trials:
        rows = [o for o in outcomes if o.trial == trial]
        reference_ok = any(o.method == reference_key and not o.failed for o in rows)
        failures = sum(o.failed for o in rows)
        if reference_ok and failures > best_failures:
            best, best_failures = trial, failures
    return best


def example_rollouts(outcomes: Sequence, trial: int) -> dict[str, tuple[np.ndarray, bool]]:
    return {o.method: (o.states, o.failed) for o in outcomes if o.trial == trial}


def rollouts_of(outcomes: Sequence, keys: Sequence[str]) -> dict[str, list[tuple[np.ndarray, bool]]]:
    return {key: [(o.states, o.failed) for o in outcomes if o.method == key] for key in keys}
