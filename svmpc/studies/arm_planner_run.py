"""A command through a language-model planner on any arm, SV-MPC and the baseline, while the arm moves.

The arm starts at once with a *hold* task (bring the end effector to rest where
it is: a drawn initial state moves fast towards an obstacle); the command goes
to the planner at step 0 in a background thread
(:class:`~svmpc.tasks.BackgroundPlanner`), and the model's
:class:`~svmpc.tasks.arm_task_spec.ArmTaskSpec` -- over the scenario's
``[[places]]``, its targets checked against :func:`arm_workspace` (outside every
obstacle, within the arm's reach ball) -- replaces the hold task at the first
step after its reply.  The loop is :func:`~svmpc.studies.arm_task_run.run_arm_task`:
it ends when the task is done, when the task's timeout has passed since it was
applied, on a failure, or -- no request having produced a valid task -- with
status ``no task``.  As on the planar path (:mod:`svmpc.studies.planner_rollouts`)
the first method asks the live client and the others get its replies replayed
with the same latency.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from svmpc.control.settings import MpcSettings
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.studies.arm_task_run import ArmTaskRollout, arm_workspace, run_arm_task
from svmpc.studies.planner_rollouts import RecordingClient, ReplayClient
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.tasks.arm_language_model_planner import ArmLanguageModelPlanner
from svmpc.tasks.background_planner import BackgroundPlanner

MAX_DESCRIBED_OBSTACLES = 6  # the prompt describes this many obstacles in words (the rest: counted)


def _numbers(values: Any) -> str:
    return "[" + ", ".join(f"{float(c):.3g}" for c in values) + "]"


def obstacle_words(scenario: ArmScenario) -> str:
    """The scenario's obstacles in a few sentences of the prompt."""
    parts = []
    for shape in scenario.obstacles[:MAX_DESCRIBED_OBSTACLES]:
        d = shape.describe()
        kind = d["type"]
        if kind == "sphere":
            parts.append(f"a sphere at {_numbers(d['center'])} m, radius {d['radius']:g} m")
        elif kind == "box":
            parts.append(f"a box at {_numbers(d['center'])} m, half extents {_numbers(d['half_extents'])} m")
        elif kind == "cylinder":
            parts.append(f"a cylinder at {_numbers(d['center'])} m, axis {_numbers(d['axis'])}, radius "
                         f"{d['radius']:g} m, half length {d['half_length']:g} m")
        elif kind == "capsule":
            parts.append(f"a capsule from {_numbers(d['start'])} to {_numbers(d['end'])} m, radius {d['radius']:g} m")
        else:
            parts.append(f"the half-space n . p <= {d['offset']:g} m with n = {_numbers(d['normal'])} "
                         f"(e.g. below a table top)")
    more = len(scenario.obstacles) - MAX_DESCRIBED_OBSTACLES
    tail = f", and {more} more" if more > 0 else ""
    return f"Obstacles (the arm never enters them): {'; '.join(parts)}{tail}."


def run_arm_live_task(method: str, scenario: ArmScenario, robot: FixedBaseArm,
                      value_function: SafetyValueFunction | None, settings: MpcSettings,
                      background: BackgroundPlanner, command: str, initial_state: np.ndarray,
                      timeout: float | None = None, realtime: bool = True) -> ArmTaskRollout:
    """One method with its task from ``background`` (module docstring); ``timeout`` overrides the task's."""
    return run_arm_task(method, scenario, robot, value_function, settings, initial_state, background=background,
                        command=command, timeout=timeout, realtime=realtime)


def run_arm_planner_rollouts(scenario: ArmScenario, robot: FixedBaseArm,
                             methods: dict[str, SafetyValueFunction | None], settings: MpcSettings,
                             client: Callable[[str], str], command: str, initial_state: np.ndarray,
                             deadline: float, timeout: float | None = None, notes: str = "",
                             realtime: bool = True) -> dict[str, ArmTaskRollout]:
    """Each method (name -> value function, None: the baseline) on the command; the first asks ``client``."""
    recording = RecordingClient(client)
    places, workspace = scenario.place_positions(), arm_workspace(scenario, robot)
    runs: dict[str, ArmTaskRollout] = {}
    for index, (name, value_function) in enumerate(methods.items()):
        source: Any = recording if index == 0 else ReplayClient(recording.log, 2.0 * deadline)
        planner = ArmLanguageModelPlanner(source, places, workspace, notes)
        runs[name] = run_arm_live_task(name, scenario, robot, value_function, settings,
                                       BackgroundPlanner(planner, deadline), command, initial_state, timeout,
                                       realtime)
    return runs
