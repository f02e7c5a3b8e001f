"""The plant among a moving agent: relative states, the agent's walk and the referee between samples."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import tiny_pursuit_scenario, tiny_pursuit_text
from svmpc.simulation.mover_plant import MoverPlant


def test_a_step_moves_the_robot_as_the_scenario_plant_and_the_agent_towards_it() -> None:
    scenario = tiny_pursuit_scenario()
    start = np.array([2.0, 0.0, 0.0, 1.0])  # 2 m east of the agent, driving east at 1 m/s
    plant = MoverPlant(scenario, 0, start)
    u = np.array([0.0, 0.5])
    relative = plant.plant().step(start, u)
    alone = scenario.system.rk4_step(start, u, 0.01, substeps=4)  # the agent starts at the origin
    assert plant.path[-1] == pytest.approx(alone, abs=1e-12)
    assert plant.agent == pytest.approx([0.01, 0.0])  # 1 m/s for 10 ms, towards where the robot was
    assert relative == pytest.approx(alone - np.array([0.01, 0.0, 0.0, 0.0]), abs=1e-12)
    assert plant.margin(relative) == pytest.approx(np.hypot(*relative[:2]) - 0.5)


WAITING = """
[mover.crossing]
seed = 0
speed = [1.0, 1.0]
closest_approach = [0.0, 0.0]
start_distance = 3.0
start_time = [5.0, 5.0]
"""


def test_the_referee_sees_a_graze_between_two_samples() -> None:
    text = tiny_pursuit_text(**{'track = "pursuit"': 'track = "crossing"'}) + WAITING
    scenario = tiny_pursuit_scenario(text)
    # the agent waits at its start for 5 s; the robot drives east past its disc's north edge, closest mid-period
    x0 = np.array([-0.01, 0.50005, 0.0, 2.0])
    samples = MoverPlant(scenario, 0, x0, referee="none").plant()
    refereed = MoverPlant(scenario, 0, x0).plant()
    x1 = samples.step(x0, np.zeros(2))
    _, along = refereed.refereed_step(x0, np.zeros(2))
    ends = min(samples.failure_margin(x0), samples.failure_margin(x1))
    assert 0.0 < along < ends - 5e-5 and along == pytest.approx(5e-5, abs=2e-6)
