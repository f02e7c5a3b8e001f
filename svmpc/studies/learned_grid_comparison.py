"""A learned value of a generic system against its grid value: the agreement of the zero level sets.

The check of the generic learned-value path (e.g. on the paper's Dubins car): DeepReach
training by the HJ residual (:mod:`svmpc.safety.learned.training`) on the
:class:`~svmpc.safety.learned.problem.ControlAffineProblem` of the generic scenario,
then, on uniform states of the sampling box, how often sign(V_learned) equals
sign(V_grid), the IoU of the two safe sets {V >= 0}, and the *false-safe* share
(learned says safe where the grid says unsafe: the dangerous error).  The baseline
is the failure margin l itself as the value (what DeepReach's V(x, 0) = l starts from).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.learned.problem import scenario_problem
from svmpc.safety.learned.training import TrainingConfig, TrainingResult, train


@dataclass(frozen=True)
class ZeroSetAgreement:
    """Shares of the compared states (each in [0, 1])."""

    states: int
    sign_agreement: float
    iou_safe_sets: float
    false_safe: float  # V_learned >= 0 > V_grid
    false_unsafe: float  # V_learned < 0 <= V_grid
    grid_safe: float

    def line(self, name: str) -> str:
        return (f"| {name} | {100 * self.sign_agreement:.2f}% | {self.iou_safe_sets:.4f} | "
                f"{100 * self.false_safe:.2f}% | {100 * self.false_unsafe:.2f}% |")


def agreement(values: np.ndarray, reference: np.ndarray) -> ZeroSetAgreement:
    """How well {values >= 0} matches {reference >= 0}."""
    a, b = np.asarray(values) >= 0.0, np.asarray(reference) >= 0.0
    union = np.count_nonzero(a | b)
    return ZeroSetAgreement(int(a.size), float(np.mean(a == b)), float(np.count_nonzero(a & b) / union) if union else 1.0,
                            float(np.mean(a & ~b)), float(np.mean(~a & b)), float(b.mean()))


def train_scenario_value(scenario: Any, config: TrainingConfig,
                         progress: bool = False) -> tuple[LearnedValueFunction, TrainingResult]:
    """Train V(x, tau) of a generic scenario by the HJ residual; the value at the horizon with delta 0."""
    result = train(scenario_problem(scenario), config, progress=progress)
    return LearnedValueFunction(result.model, result.params, 0.0), result


def compare_with_grid(vf: LearnedValueFunction, scenario: Any, grid: Any, samples: int,
                      seed: int) -> dict[str, ZeroSetAgreement]:
    """Agreement with ``grid`` (the scenario's grid value) of the learned value and of the baseline l(x)."""
    lo, hi = vf.problem.state_box()
    x = np.random.default_rng(seed).uniform(lo, hi, size=(samples, lo.size))
    reference = grid.values_at(x, extrapolate=True)
    return {"learned": agreement(vf.batch_values(x), reference),
            "l(x) baseline": agreement(scenario.failure.margin_grid(x), reference)}
