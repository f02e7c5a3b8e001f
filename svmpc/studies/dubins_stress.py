"""The paper's Dubins scenario through the adversarial task suite (:mod:`svmpc.studies.stress_suite`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario
from svmpc.execution import Executor, RecordSettings
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.studies import stress_suite
from svmpc.studies.dubins_methods import generic_scenario
from svmpc.studies.scenario_study import ScenarioSource
from svmpc.studies.stress_suite import (  # noqa: F401  (the suite's vocabulary, re-exported)
    CLIENT_RAISES,
    CLIENT_RETURNS_NONE,
    FAMILIES,
    Reply,
    StressConfig,
    StressOutcome,
    StressTrial,
    stress_markdown,
)
from svmpc.tasks import TaskSpec


def adversarial_script(scenario: DubinsScenario, family: str, steps: int, rng: np.random.Generator
                       ) -> tuple[Reply, ...]:
    """The planner replies of one trial of ``family`` on the Dubins map."""
    return stress_suite.adversarial_script(generic_scenario(scenario), family, steps, rng)


def draw_stress_trials(scenario: DubinsScenario, vf: SafetyValueFunction, config: StressConfig
                       ) -> list[StressTrial]:
    """Seeded trials: families in turn, initial states from {V_s >= 0}, scripts."""
    return stress_suite.draw_stress_trials(generic_scenario(scenario), vf, config)


def run_stress_trial(scenario: DubinsScenario, method: Any, value_function: SafetyValueFunction | None,
                     trial: StressTrial, steps: int, controller: Any = None) -> StressOutcome:
    """Roll out ``method`` on ``trial`` on the Dubins map."""
    return stress_suite.run_stress_trial(generic_scenario(scenario), method, value_function, trial, steps,
                                         controller)


def run_dubins_stress(
    scenario: DubinsScenario,
    value_function: SafetyValueFunction,
    config: StressConfig,
    value_path: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] = print,
    executor: Executor | None = None,
    record: RecordSettings | None = None,
) -> tuple[dict[str, Any], list[StressOutcome]]:
    """SV-MPC and the baseline on every trial of the Dubins map; the results and the outcomes
    (``executor``, ``record``: see :func:`svmpc.studies.stress_suite.run_stress`)."""
    source = ScenarioSource(generic_scenario(scenario), dubins=scenario)
    results, outcomes = stress_suite.run_stress(source, value_function, config, value_path, progress, log,
                                                executor, record)
    results.update(study="dubins-stress", safety_hash=scenario.safety_hash())
    return results, outcomes


def run_task_rollouts(scenario: DubinsScenario, value_function: SafetyValueFunction, spec: TaskSpec,
                      initial_state: np.ndarray, horizon: int = 20, steps: int | None = None
                      ) -> dict[str, dict[str, Any]]:
    """SV-MPC and the baseline on one task from one state of the Dubins map."""
    return stress_suite.run_task_rollouts(generic_scenario(scenario), value_function, spec, initial_state,
                                          horizon, steps)
