"""The benchmarks' shared set-up: the shipped Dubins scenario, its cached value and seeded starts."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.scenario import Scenario
from svmpc.scenarios.shipped import load_shipped
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import draw_initial_states, goal_distance_cost


def load_planar(path: str | None) -> Scenario:
    """The scenario of ``--scenario`` (a planar scenario file), default the shipped ``dubins``."""
    if path is None:
        return load_shipped("dubins")
    from svmpc.scenarios import load_scenario

    return load_scenario(path)


@dataclass(frozen=True)
class DubinsBench:
    """What a paired benchmark on the Dubins car shares between its controllers."""

    scenario: Scenario
    vf: Any
    steps: int
    starts: np.ndarray
    plant: Plant
    cost: Callable[[np.ndarray, np.ndarray], float]


def dubins_bench(rollouts: int, seed: int, steps: int = 0) -> DubinsBench:
    """The scenario, its value (cache/), ``rollouts`` starts from {V >= 0}, the plant and the running cost.

    ``steps`` 0 is the task's own length.
    """
    scenario = load_shipped("dubins")
    vf, _ = resolve_value(scenario, None, Path("cache"), log=print)
    starts = draw_initial_states(scenario, vf, rollouts, seed, level=0.0)
    return DubinsBench(scenario, vf, steps or scenario.task.steps, starts, scenario_plant(scenario),
                       goal_distance_cost(scenario))
