"""The arm's task loop on any arm: it runs until the end effector is at rest near the goal, or times out.

Migrated from the iiwa-only reach task: the paper's iiwa is the shipped arm file kuka.toml, built as
any arm (FixedBaseArm), and the workspace is the arm's own reach ball and obstacles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_rollout import draw_start
from svmpc.studies.arm_task_run import (STOP_RADIUS, arm_goal_cost, arm_workspace, inside_obstacle, run_arm_task,
                                        stop_velocity_weight)
from svmpc.tasks import TaskError
from svmpc.tasks.arm_task_spec import ArmTarget, ArmTaskSpec, parse_arm_goal, parse_arm_task
from svmpc.tasks.task_run import ARRIVED, TIMED_OUT

ROOT = REPO_ROOT
KUKA = ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"
ARMS = [KUKA, ROOT / "examples" / "arms" / "panda_table.toml", ROOT / "examples" / "arms" / "ur5_shelf.toml"]


@pytest.fixture(scope="module")
def kuka():
    scenario = load_arm_scenario(KUKA)
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    return scenario, robot, braking, draw_start(scenario, robot, braking)


def _reach(scenario, timeout):
    return ArmTaskSpec(goal=ArmTarget(scenario.task.goal), timeout=timeout)


def test_reach_arrives_at_rest_and_ends_the_rollout(kuka):
    scenario, robot, braking, x0 = kuka
    task = _reach(scenario, 5.0)
    run = run_arm_task("sv-mpc", scenario, robot, braking, arm_settings(scenario), x0, task=task)
    assert run.outcome.status == ARRIVED and run.result.success
    assert run.outcome.remaining_distance <= task.arrival_radius
    assert run.extras["final_joint_speed_rad_s"] <= task.arrival_speed
    assert len(run.result.ee_path) - 1 == round(run.outcome.arrival_time / scenario.task.time_step)
    assert run.outcome.arrival_time < 5.0 and run.extras["task_applied_step"] == 0 and run.requests == ()


def test_reach_times_out_with_the_distance_left(kuka):
    scenario, robot, braking, x0 = kuka
    run = run_arm_task("sv-mpc", scenario, robot, braking, arm_settings(scenario), x0, task=_reach(scenario, 10.0),
                       timeout=0.1)  # the override wins over the task's own
    assert run.outcome.status == TIMED_OUT and len(run.result.ee_path) == 11
    assert run.outcome.remaining_distance == pytest.approx(np.linalg.norm(np.array(run.result.ee_path[-1])
                                                                          - np.array(scenario.task.goal)))
    assert run.outcome.summary().startswith("timed out after 0.1 s")


def test_a_waypoint_is_the_first_target_on_the_panda():
    scenario = load_arm_scenario(ARMS[1])
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    places = scenario.place_positions()
    spec = parse_arm_task({"goal": "table", "waypoints": ["home"]}, places, arm_workspace(scenario, robot))
    run = run_arm_task("sv-mpc", scenario, robot, braking, arm_settings(scenario),
                       draw_start(scenario, robot, braking), task=spec, timeout=0.05)
    assert run.outcome.status == TIMED_OUT and run.result.success and len(run.result.ee_path) == 6
    assert run.extras["targets"] == [list(places["home"]), list(places["table"])]
    assert run.extras["task"]["waypoints"] == ["home"]


def test_stop_weight_acts_only_near_the_goal():
    assert stop_velocity_weight(1e-3, 0.5, 0.0) == pytest.approx(1e-3 + 0.5)
    assert stop_velocity_weight(1e-3, 0.5, 5 * STOP_RADIUS) == pytest.approx(1e-3, abs=1e-5)
    spec = ArmTaskSpec(goal=ArmTarget((0.4, 0.5, 0.5)))
    assert arm_goal_cost(spec, spec.goal, 0.0, final=False).velocity_weight == pytest.approx(1e-3)
    assert arm_goal_cost(spec, spec.goal, 0.0, final=True).velocity_weight == pytest.approx(1e-3 + 0.5)
    assert arm_goal_cost(spec, spec.goal, math.inf, final=True).velocity_weight == pytest.approx(1e-3)


@pytest.mark.parametrize("path", ARMS, ids=lambda p: p.stem)
def test_the_reach_ball_holds_every_sampled_configuration(path):
    scenario = load_arm_scenario(path)
    robot = build_arm(scenario)
    center, radius = robot.reach_sphere()
    rng = np.random.default_rng(0)
    distances = [math.dist(robot.ee_position(q), center)
                 for q in rng.uniform(robot.q_lower, robot.q_upper, size=(1000, robot.nq))]
    assert max(distances) <= radius + 1e-9  # an outer bound: a reachable point is never refused
    assert max(distances) > 0.7 * radius  # and not a vacuous one
    workspace = arm_workspace(scenario, robot)
    for name, position in scenario.place_positions().items():
        assert workspace.problem(position) is None, name


def test_the_iiwa_reach_ball_is_tight_stretched_up():
    scenario = load_arm_scenario(KUKA)
    robot = build_arm(scenario)
    center, radius = robot.reach_sphere()
    assert math.dist(robot.ee_position(np.zeros(robot.nq)), center) == pytest.approx(radius, abs=1e-6)


@pytest.mark.parametrize("text, message", [
    ("0.52,0.0,0.5", "inside the obstacle"),
    ("3,0,0.5", "out of reach"),
    ("nan,0,0.5", "3 finite numbers"),
    ("0.4,0.5", "3 finite numbers"),
    ("0.4,x,0.5", "3 finite numbers"),
    ("kitchen", "unknown place 'kitchen' (known: bin, home, shelf, tray)"),
])
def test_bad_goals_are_one_line_task_errors(text, message):
    scenario = load_arm_scenario(KUKA)
    workspace = arm_workspace(scenario, build_arm(scenario))
    with pytest.raises(TaskError) as caught:
        parse_arm_goal(text, scenario.place_positions(), workspace)
    assert message in str(caught.value) and "\n" not in str(caught.value)
    assert inside_obstacle(scenario, (0.52, 0.0, 0.5)) and not inside_obstacle(scenario, (0.42, 0.52, 0.55))
    assert parse_arm_goal(" shelf ", scenario.place_positions(), workspace).place == "shelf"
