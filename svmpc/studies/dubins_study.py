"""The 4D Dubins-car study (the paper's Table I and Figure 1), run by the generic study engine.

Initial states are drawn (seeded) from the safe set {V_s >= 0} inside the
arena, and the same states are used for every method and horizon.  Each
rollout lasts the task horizon; success means the simulated state never
entered the failure set (checked after every control period).  The engine is
:mod:`svmpc.studies.scenario_study`; this module keeps the paper's scenario
format, its value artifacts and its table layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import check_trials
from svmpc.config.dubins_scenario import DubinsScenario
from svmpc.errors import ConfigError
from svmpc.execution import Executor, RecordSettings
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.studies import scenario_study
from svmpc.studies.dubins_methods import Method, generic_scenario
from svmpc.studies.scenario_study import ScenarioSource, StudyConfig, TrialOutcome, run_study  # noqa: F401

REFERENCE = Method(True, 20)


@dataclass(frozen=True)
class DubinsStudyConfig:
    """What to run: trials, horizons, seed, parallelism."""

    trials: int = 100
    horizons: tuple[int, ...] = (10, 20, 40)
    seed: int = 0
    workers: int = 2

    def __post_init__(self) -> None:
        check_trials(self.trials)
        if not self.horizons or min(self.horizons) < 2:
            raise ConfigError(f"--horizons must be integers >= 2, got {self.horizons}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")


def draw_initial_states(
    scenario: DubinsScenario, vf: GridValueFunction, count: int, seed: int
) -> np.ndarray:
    """``count`` states uniform in the arena x headings x speeds, restricted to V_s >= 0."""
    return scenario_study.draw_initial_states(generic_scenario(scenario), vf, count, seed, level=0.0)


def run_dubins_study(
    scenario: DubinsScenario,
    value_path: Path,
    config: DubinsStudyConfig,
    progress: bool = True,
    log: Callable[[str], None] = print,
    executor: Executor | None = None,
    record: RecordSettings | None = None,
) -> tuple[dict[str, Any], list[TrialOutcome]]:
    """Run every method on the same initial states; return the results and the outcomes.

    ``executor`` and ``record``: see :func:`svmpc.studies.scenario_study.run_study`.
    """
    source = ScenarioSource(generic_scenario(scenario), dubins=scenario)
    engine = StudyConfig(trials=config.trials, horizons=tuple(config.horizons), seed=config.seed,
                         workers=config.workers, reference_horizon=REFERENCE.horizon)
    results, outcomes = run_study(source, value_path, engine, progress=progress, log=log, study_name="dubins",
                                  executor=executor, record=record)
    results["scenario"] = scenario.to_dict()  # the paper's scenario format
    results["safety_hash"] = scenario.safety_hash()
    return results, outcomes
