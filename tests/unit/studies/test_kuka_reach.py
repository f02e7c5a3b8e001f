"""The arm's reach task: it runs until the end effector is at rest near the goal, or times out."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.errors import ConfigError
from svmpc.studies.kuka_reach import ReachTask, run_reach
from svmpc.studies.arm_study import initial_states
from svmpc.systems.kuka_iiwa import KukaIiwa
from svmpc.tasks.task_run import ARRIVED, TIMED_OUT


@pytest.fixture(scope="module")
def arm():
    scenario = load_kuka_scenario(None)
    robot = KukaIiwa(scenario.arm.tool_offset)
    braking = braking_value_function(scenario, robot)
    return scenario, robot, braking, initial_states(scenario, robot, braking, 1)[0]


def test_reach_arrives_at_rest_and_ends_the_rollout(arm):
    scenario, robot, braking, x0 = arm
    task = ReachTask(goal=scenario.task.goal, timeout=5.0)
    result, outcome = run_reach("sv-mpc", 0, x0, scenario, robot, braking, arm_settings(scenario), task)
    assert outcome.status == ARRIVED and result.success
    assert outcome.remaining_distance <= task.arrival_radius
    assert len(result.ee_path) - 1 == round(outcome.arrival_time / scenario.task.time_step)
    assert outcome.arrival_time < 5.0


def test_reach_times_out_with_the_distance_left(arm):
    scenario, robot, braking, x0 = arm
    result, outcome = run_reach("sv-mpc", 0, x0, scenario, robot, braking, arm_settings(scenario),
                                ReachTask(goal=scenario.task.goal, timeout=0.1))
    assert outcome.status == TIMED_OUT and len(result.ee_path) == 11
    assert outcome.remaining_distance == pytest.approx(np.linalg.norm(np.array(result.ee_path[-1])
                                                                      - np.array(scenario.task.goal)))
    assert outcome.summary().startswith("timed out after 0.1 s")


def test_stop_weight_acts_only_near_the_goal():
    task = ReachTask(goal=(0.4, 0.5, 0.5))
    assert task.velocity_weight(1e-3, 0.0) == pytest.approx(1e-3 + task.stop_weight)
    assert task.velocity_weight(1e-3, 0.5) == pytest.approx(1e-3, abs=1e-5)


@pytest.mark.parametrize("field, value", [("timeout", 0.0), ("arrival_radius", -1.0), ("stop_weight", float("nan"))])
def test_reach_settings_are_validated(field, value):
    with pytest.raises(ConfigError):
        ReachTask(goal=(0.4, 0.5, 0.5), **{field: value})
