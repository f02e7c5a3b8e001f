"""The goal's verdict (svmpc.safety.arm_goal_reach): a reachable goal's witness is a rest configuration at the
goal, inside the joint ranges, in the braking set at the asked level; a goal beyond the reach ball is proven
out of reach; a goal inside an obstacle has no witness."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import braking_value_function
from svmpc.safety.arm_goal_reach import NO_WITNESS, OUT_OF_REACH, REACHABLE, goal_witness
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm

LEVEL = 0.01  # the study's default SV-MPC terminal margin


@pytest.fixture(scope="module")
def ur5():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "ur5_shelf.toml")
    robot = build_arm(scenario)
    return scenario, robot, braking_value_function(scenario, robot), arm_collision(scenario, robot)


def test_a_reachable_goals_witness_is_a_rest_at_the_goal_in_the_braking_set(ur5):
    scenario, robot, braking, collision = ur5
    goal = np.array(scenario.task.goal)
    reach = goal_witness(robot, braking, goal, scenario.task.arrival_radius, LEVEL,
                         np.array(scenario.initial_states.posture), seed=0)
    assert reach.status == REACHABLE and reach.reachable
    q = np.array(reach.configuration)
    assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)
    assert float(np.linalg.norm(robot.ee_position(q) - goal)) <= scenario.task.arrival_radius
    value = float(braking.value(np.concatenate([q, np.zeros(robot.nq)])))
    assert value >= LEVEL and value == pytest.approx(reach.level)
    assert float(collision.pair_distances(q).min()) >= LEVEL  # at rest V_b bounds every sphere's clearance
    assert reach.to_dict()["status"] == REACHABLE


def test_a_goal_beyond_the_reach_ball_is_proven_out_of_reach(ur5):
    scenario, robot, braking, _ = ur5
    center, radius = robot.reach_sphere()
    far = np.array(center) + np.array([radius + 0.5, 0.0, 0.0])
    reach = goal_witness(robot, braking, far, scenario.task.arrival_radius, LEVEL, starts=4)
    assert reach.status == OUT_OF_REACH and not reach.reachable and reach.configuration is None
    assert "reach ball" in reach.note


def test_a_goal_inside_an_obstacle_has_no_witness(ur5):
    scenario, robot, braking, _ = ur5
    inside = np.array([0.55, 0.30, 0.02])  # the centre of the bottom board
    reach = goal_witness(robot, braking, inside, scenario.task.arrival_radius, LEVEL,
                         np.array(scenario.initial_states.posture), starts=16)
    assert reach.status == NO_WITNESS and reach.configuration is None and "not a proof" in reach.note
