"""compare, stress and sweep on an arm file: bad input is one line (exit 2, nothing written), and the
stress suite's adversarial goals and states are what their families say."""

from __future__ import annotations

from shipped_files import REPO_ROOT

import numpy as np
import pytest

ROOT = REPO_ROOT
KUKA = ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"
PANDA = ROOT / "examples" / "arms" / "panda_table.toml"


@pytest.mark.parametrize("verb, args, fragment", [
    ("compare", ["--controllers", "sv-mpc,lr-filter-task"], "not available on an arm"),
    ("compare", ["--controllers", "sv-mpc,pid"], "--controllers"),
    ("compare", ["--disturbance", "0,-1"], "--disturbance"),
    ("compare", ["--disturbance", "nan"], "--disturbance"),
    ("compare", ["--alpha", "0"], "--alpha"),
    ("compare", ["--mode", "sideways"], "--mode"),
    ("compare", ["--mismatch", "nan"], "--mismatch"),
    ("compare", ["--horizon", "1"], "--horizon"),
    ("compare", ["--steps", "0"], "--steps"),
    ("compare", ["--trials", "0"], "--trials"),
    ("compare", ["--cluster", "no-port"], "--cluster"),
    ("stress", ["--cluster", "ray://:1"], "--cluster"),
    ("sweep", ["--cluster", "host:0"], "--cluster"),
    ("stress", ["--families", "goal_on_the_moon"], "--families"),
    ("stress", ["--families", "jumping_goal,jumping_goal"], "twice"),
    ("stress", ["--trials", "0"], "--trials"),
    ("stress", ["--horizon", "1"], "--horizon"),
    ("stress", ["--steps", "0"], "--steps"),
    ("stress", ["--seed", "-1"], "--seed"),
    ("stress", ["--referee", "sideways"], "--referee"),
    ("sweep", ["--grid", ""], "--grid"),
    ("sweep", ["--grid", "margin=0,0"], "distinct margins"),
    ("sweep", ["--grid", "horizon=1"], "--grid horizon"),
    ("sweep", ["--grid", "horizon=10,10"], "duplicate horizon"),
    ("sweep", ["--grid", "horizon=1e400"], "not an integer"),
    ("sweep", ["--grid", "horizon=10 margin=a"], "comma-separated numbers"),
    ("sweep", ["--grid", "horizon=10 margin=2"], "--grid margin"),
    ("sweep", ["--grid", "horizon=10 margin=nan"], "--grid margin"),
    ("sweep", ["--grid", "horizon=10 margin=0,,1"], "empty item"),
    ("sweep", ["--grid", "horizon=10 speed=1"], "unknown parameter 'speed'"),
    ("sweep", ["--grid", "horizon=10 horizon=20"], "given twice"),
    ("sweep", ["--grid", "horizon=" + ",".join(str(h) for h in range(2, 70))], "cells"),
    ("sweep", ["--trials", "0"], "--trials"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, svmpc_main, verb, args, fragment):
    status, _, err = svmpc_main([verb, "--scenario", str(KUKA), *args, "--out", "out"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and fragment in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def panda():
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import arm_collision, build_arm
    from svmpc.studies.arm_stress import GoalSampler

    scenario = load_arm_scenario(PANDA)
    robot = build_arm(scenario)
    collision = arm_collision(scenario, robot)
    return scenario, robot, braking_value_function(scenario, robot), GoalSampler(scenario, robot, collision)


def test_the_goal_kinds_are_what_they_say(panda):
    from svmpc.studies.arm_trial import segment_hits_obstacle

    scenario, robot, _, sampler = panda
    rng = np.random.default_rng(3)
    start = robot.ee_position(np.array(scenario.initial_states.posture))
    for _ in range(5):
        inside, kind = sampler.inside(rng)
        assert kind == "inside" and min(float(s.signed_distance(inside.reshape(1, 3))[0])
                                        for s in scenario.obstacles) < 0.0
        far, kind = sampler.out_of_reach(rng)
        assert kind == "out_of_reach" and np.linalg.norm(far - sampler.base) >= 1.5 * sampler.reach - 1e-9
        behind, kind = sampler.behind(rng, start)
        if kind == "behind":
            assert segment_hits_obstacle(start, behind, sampler.collision)
            assert all(float(s.signed_distance(behind.reshape(1, 3))[0]) > 0.0 for s in scenario.obstacles)


def test_full_speed_state_is_faster_and_still_in_the_braking_set(panda):
    from svmpc.studies.arm_stress import full_speed_state

    scenario, robot, braking, sampler = panda
    n = robot.nq
    x = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(n)])
    goal, _ = sampler.inside(np.random.default_rng(0), near=robot.ee_position(x[:n]))
    fast = full_speed_state(x, goal, robot, braking)
    assert np.array_equal(fast[:n], x[:n]) and np.linalg.norm(fast[n:]) > 0.0
    assert braking.value(fast) >= 0.0 and np.all(np.abs(fast[n:]) <= robot.v_max + 1e-12)
    _, jacobian = robot.ee_position_jacobian(x[:n])
    assert float((jacobian @ fast[n:]) @ (goal - robot.ee_position(x[:n]))) > 0.0  # heading at the goal


def test_the_joint_limit_goal_needs_a_joint_past_its_limit(panda):
    from svmpc.studies.arm_stress import PAST_LIMIT, past_limit_goal

    scenario, robot, _, _ = panda
    q = np.array(scenario.initial_states.posture)
    goal = past_limit_goal(q, robot, np.random.default_rng(1))
    moved = [j for j in range(robot.nq) for limit in (robot.q_lower[j] - PAST_LIMIT, robot.q_upper[j] + PAST_LIMIT)
             if np.allclose(robot.ee_position(np.where(np.arange(robot.nq) == j, limit, q)), goal)]
    assert len(moved) == 1


def test_the_trials_are_seeded_and_cycle_the_families(panda):
    from svmpc.studies.arm_compare import arm_run_scenario
    from svmpc.studies.arm_stress import ARM_FAMILIES, ArmStressConfig, draw_arm_stress_trials

    scenario = arm_run_scenario(panda[0], steps=4)
    config = ArmStressConfig(trials=6, seed=2)
    first, again = draw_arm_stress_trials(scenario, config), draw_arm_stress_trials(scenario, config)
    assert first == again and [t.family for t in first] == list(ARM_FAMILIES)
    jumping = next(t for t in first if t.family == "jumping_goal")
    assert [g.step for g in jumping.goals] == [0, 1, 2, 3]  # a new goal every step


@pytest.mark.parametrize("path, joints", [(KUKA, 6), (PANDA, 7)])
def test_the_filter_model_is_any_arms(path, joints):
    from svmpc.control.filter_models import arm_filter_model
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm

    scenario = load_arm_scenario(path)
    robot = build_arm(scenario)
    model = arm_filter_model(scenario, robot)
    x = np.concatenate([np.array(scenario.initial_states.posture), np.array(scenario.initial_states.velocity)])
    drift, matrix = model.affine(x)
    assert drift.shape == (2 * joints,) and matrix.shape == (2 * joints, joints)
    assert np.allclose(model.control_upper, robot.torque_limits) and model.predict(x, np.zeros(joints)).shape == x.shape
    inverse, low, high = model.rows(x)
    assert inverse.shape == (joints, joints) and np.all(low < high)
