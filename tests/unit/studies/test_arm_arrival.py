"""Arm trials end on arrival (the end effector within the task's radius of the goal, every joint under its
speed); the study's and the stress suite's tables report the reach rate and the time to goal; the study
records the goal's verdict."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_arrival import ArrivalWatch
from svmpc.studies.arm_study import format_table, run_study, write_outputs
from svmpc.studies.arm_trial import run_trial

ARMS = REPO_ROOT / "examples" / "arms"


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario(ARMS / "panda_table.toml")
    return scenario, build_arm(scenario)


def test_a_trial_that_starts_at_rest_at_its_goal_ends_after_one_step(panda):
    scenario, robot = panda
    q = np.array(scenario.initial_states.posture)
    x0 = np.concatenate([q, np.zeros(robot.nq)])
    goal = tuple(float(c) for c in robot.ee_position(q))
    task = replace(scenario.task.with_steps(50), goal=goal, route="none")
    here = replace(scenario, task=task)
    braking = braking_value_function(here, robot)
    result = run_trial("sv-mpc-braking", 0, x0, here, robot, braking, arm_settings(here))
    assert result.arrived and result.arrival_time == pytest.approx(task.time_step) and result.reached
    assert len(result.ee_path) == 2 and len(result.solve_times) == 1  # it stopped there, not after 50 steps


def test_a_trial_that_does_not_arrive_runs_to_its_timeout(panda):
    scenario, robot = panda
    task = replace(scenario.task.with_steps(3), route="none")
    here = replace(scenario, task=task)
    braking = braking_value_function(here, robot)
    q = np.array(scenario.initial_states.posture)
    result = run_trial("baseline", 0, np.concatenate([q, np.zeros(robot.nq)]), here, robot, None, arm_settings(here))
    assert not result.arrived and result.arrival_time is None and not result.reached
    assert len(result.solve_times) == 3 and braking.value(np.concatenate([q, np.zeros(robot.nq)])) > 0


def test_the_watch_arrives_only_within_the_radius_and_at_rest(panda):
    scenario, robot = panda
    q = np.array(scenario.initial_states.posture)
    goal = robot.ee_position(q)
    watch = ArrivalWatch(replace(scenario.task, goal=tuple(goal)), robot.ee_position, robot.nq)
    moving = np.concatenate([q, np.full(robot.nq, 2 * scenario.task.arrival_speed)])
    assert not watch.stop_when(4, moving) and watch.arrival_step is None
    assert watch.stop_when(5, np.concatenate([q, np.zeros(robot.nq)])) and watch.arrival_step == 5


def test_the_study_table_reports_reach_and_time_to_goal_and_the_goals_verdict(panda, tmp_path):
    scenario, _ = panda
    result = run_study(scenario, trials=1, steps=3, referee="none", log=lambda _: None)
    table = format_table(result)
    header = table.splitlines()[0]
    assert "| reach |" in header and "time to goal" in header
    assert f"Goal {list(scenario.task.goal)}: reachable" in table
    write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["goal"]["status"] == "reachable" and data["goal"]["arrival_radius_m"] == scenario.task.arrival_radius
    assert {"arrived", "arrival_time"} <= set(data["trials"]["baseline"][0])


def test_the_stress_table_reports_reached_of_reachable_goals(panda):
    from svmpc.studies.arm_stress import ArmStressConfig, arm_stress_markdown, run_arm_stress

    scenario, _ = panda
    results = run_arm_stress(replace(scenario, task=scenario.task.with_steps(3)),
                             ArmStressConfig(trials=1, families=("goal_in_obstacle", "goal_out_of_reach"),
                                             referee="none", workers=1), progress=False, log=lambda _: None)
    text = arm_stress_markdown(results)
    assert "reached / reachable goals" in text and "time to goal median s" in text
    for row in results["families"]:  # a goal inside an obstacle or beyond the reach ball has no witness
        assert row["reachable_goals"] == 0 and row["reached"] == 0


def test_the_step_after_a_rejected_plan_gets_the_retry_qp_budget(panda):
    from types import SimpleNamespace

    from svmpc.studies.arm_arrival import RETRY_QP_ITERATIONS

    scenario, robot = panda
    watch = ArrivalWatch(scenario.task, robot.ee_position, robot.nq)
    x = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(robot.nq)])
    controller = SimpleNamespace(solver=SimpleNamespace(max_qp_iters=0), settings=arm_settings(scenario),
                                 records=[], set_task=lambda task: None)
    watch.before_step(0, x, controller)
    assert controller.solver.max_qp_iters == controller.settings.max_qp_iterations
    controller.records.append(SimpleNamespace(used_fallback=True))
    watch.before_step(1, x, controller)
    assert controller.solver.max_qp_iters == RETRY_QP_ITERATIONS > controller.settings.max_qp_iterations
    controller.records.append(SimpleNamespace(used_fallback=False))
    watch.before_step(2, x, controller)
    assert controller.solver.max_qp_iters == controller.settings.max_qp_iterations


def test_the_stress_suite_counts_self_collisions_where_the_scenario_checks_them():
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.studies.arm_stress import ArmStressConfig, arm_stress_markdown, run_arm_stress

    from shipped_files import REPO_ROOT

    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_self.toml")
    results = run_arm_stress(replace(scenario, task=scenario.task.with_steps(3)),
                             ArmStressConfig(trials=1, families=("jumping_goal",), referee="mesh", workers=1),
                             progress=False, log=lambda _: None)
    for row in results["table"]:
        assert row["self_collisions"] == 0 and row["mesh_self_collisions"] == 0  # 3 steps from a safe start
    assert all(r["self_collided"] is False for r in results["rollouts"])
    text = arm_stress_markdown(results)
    assert "self-collisions (spheres, meshes)" in text and "self-collisions (two checked spheres" in text
