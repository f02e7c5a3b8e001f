"""The study and the rollout of either kind of scenario: ``svmpc.run_study`` and ``svmpc.run_rollout``.

Each picks the kind from the scenario, as :func:`~svmpc.scenarios.scenario_kinds.load_any_scenario`
does for a file: a planar scenario goes to :mod:`svmpc.studies.scenario_study`, an arm scenario to
:mod:`svmpc.studies.arm_study` (the study) and :mod:`svmpc.studies.arm_trial` (one rollout), both
studies on the one engine of :mod:`svmpc.studies.study_engine`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.execution import Executor, RecordSettings
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.studies.study_engine import StudyReport, run_study_kind


def run_any_study(scenario: Any, value: Any = None, config: Any = None, *, executor: Executor | None = None,
                  record: RecordSettings | None = None, cache: str | Path = "cache",
                  log: Callable[[str], None] = print) -> StudyReport:
    """SV-MPC against the baseline on seeded trials, for either kind of scenario.

    A planar scenario (or its :class:`~svmpc.studies.scenario_study.ScenarioSource`): ``value`` is the
    path of its saved value (default: ``cache``'s, computed if missing), ``config`` a
    :class:`~svmpc.studies.scenario_study.StudyConfig`.  An arm scenario: ``value`` names SV-MPC's value
    (``"braking"``, the default, ``"extended"``, ``"learned"``...), ``config`` an
    :class:`~svmpc.studies.arm_study.ArmStudyConfig`.  The report's ``table`` is table.md;
    ``report.write(out)`` writes results.json and table.md there."""
    if isinstance(scenario, ArmScenario):
        from svmpc.studies.arm_study import ArmStudy, ArmStudyConfig

        config = ArmStudyConfig() if config is None else config
        if not isinstance(config, ArmStudyConfig):
            raise TypeError(f"an arm scenario's study takes an ArmStudyConfig, not {type(config).__name__}")
        if value is not None:
            config = replace(config, value=str(value))
        return run_study_kind(ArmStudy(scenario, config), executor=executor, workers=config.workers,
                              record=record, log=log, progress=False)
    from svmpc.studies.scenario_study import PlanarStudy, ScenarioSource, StudyConfig

    source = scenario if isinstance(scenario, ScenarioSource) else ScenarioSource(scenario)
    config = StudyConfig() if config is None else config
    if not isinstance(config, StudyConfig):
        raise TypeError(f"a planar scenario's study takes a StudyConfig, not {type(config).__name__}")
    if value is None:
        from svmpc.safety.scenario_value import resolve_value

        _, value = resolve_value(source.scenario, None, Path(cache), log=log)
    if not isinstance(value, (str, Path)):
        raise TypeError("a planar study's value is the path of a saved value (svmpc.save_value_function), "
                        f"not {type(value).__name__}: its workers load the file")
    return run_study_kind(PlanarStudy(source, Path(value), config), executor=executor, workers=config.workers,
                          record=record, log=log)


def run_any_rollout(scenario: Any, value_function: Any, initial_state: Any, horizon: int = 20,
                    steps: int | None = None, uses_value: bool = True) -> Any:
    """One closed-loop rollout of SV-MPC (``uses_value``) or the baseline from ``initial_state``.

    A planar scenario: :func:`~svmpc.studies.scenario_study.run_rollout` on its RK4 plant (a
    :class:`~svmpc.simulation.closed_loop.RolloutResult`).  An arm scenario (its task's horizon;
    ``horizon`` is the planar one): the study's :class:`~svmpc.studies.arm_trial.TrialResult` (success,
    collided, min_distance, cost, fallbacks...) on the arm's plant."""
    if isinstance(scenario, ArmScenario):
        return _arm_rollout(scenario, value_function if uses_value else None, initial_state, steps)
    from svmpc.studies.scenario_study import run_rollout

    return run_rollout(scenario, value_function, initial_state, horizon, steps, uses_value)


def _arm_rollout(scenario: Any, value_function: Any, initial_state: Any, steps: int | None) -> Any:
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_rollout import parse_start, with_steps
    from svmpc.studies.arm_trial import run_trial

    scenario = with_steps(scenario, steps)
    robot = build_arm(scenario)
    x0 = parse_start(",".join(repr(float(v)) for v in np.asarray(initial_state, dtype=float).ravel()), robot)
    method = "baseline" if value_function is None else "sv-mpc"
    return run_trial(method, 0, x0, scenario, robot, value_function, arm_settings(scenario))
