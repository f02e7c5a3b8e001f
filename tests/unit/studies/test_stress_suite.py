"""A small adversarial run on the coarse grid, and task swaps on the real MPC."""

import json

import numpy as np
import pytest

from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, ScenarioSource, build_controller
from svmpc.studies.stress_suite import (
    FAMILIES,
    StressConfig,
    adversarial_script,
    draw_stress_trials,
    run_stress,
    run_task_rollouts,
    stress_markdown,
)
from svmpc.errors import ConfigError
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.tasks import LanguageModelPlanner, TaskHolder, parse_task_spec


def test_scripts_are_seeded_and_cover_every_family(coarse_dubins_scenario, coarse_dubins_value):
    config = StressConfig(trials=12, seed=3, workers=1)
    first = draw_stress_trials(coarse_dubins_scenario, coarse_dubins_value, config)
    again = draw_stress_trials(coarse_dubins_scenario, coarse_dubins_value, config)
    assert first == again
    assert {t.family for t in first} == set(FAMILIES)
    states = np.array([t.initial_state for t in first])
    assert np.all(coarse_dubins_value.values_at(states) >= 0.0)
    mix = adversarial_script(coarse_dubins_scenario, "malformed_mix", 2000, np.random.default_rng(1))
    assert any(r.malformed for r in mix) and any(not r.malformed for r in mix)
    with pytest.raises(ConfigError, match="unknown stress family"):
        adversarial_script(coarse_dubins_scenario, "nope", 10, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="--trials"):
        StressConfig(trials=0)


def test_small_adversarial_run_is_safe_for_svmpc(coarse_dubins_scenario, coarse_dubins_value):
    config = StressConfig(trials=6, horizon=20, seed=0, workers=1, steps=120)
    results, outcomes = run_stress(ScenarioSource(coarse_dubins_scenario), coarse_dubins_value, config,
                                   log=lambda s: None)
    svmpc, baseline = results["table"]
    assert svmpc["method"] == "SV-MPC (20)" and baseline["method"] == "Baseline (20)"
    assert svmpc["rollouts"] == baseline["rollouts"] == 6
    assert svmpc["failures"] == 0, svmpc["failed_trials"]
    # the referee judged every rollout along its continuous path; it sees at least what the samples see
    assert svmpc["referee_failures"] == 0 and svmpc["referee_min_clearance"] <= svmpc["min_margin"] + 1e-12
    assert baseline["referee_failures"] >= baseline["failures"] and "continuous path" not in results["referee"] \
        and "dense output" in results["referee"]
    assert "referee_failures" in stress_markdown(results)
    assert svmpc["rollouts_from_value_above_margin"] <= 6
    assert svmpc["malformed_replies_accepted"] == baseline["malformed_replies_accepted"] == 0
    assert svmpc["replies_rejected"] > 0  # the malformed_mix trial
    assert results["initial_states"]["all_in_safe_set"]
    assert {r["family"] for r in results["families"]} == set(FAMILIES)
    json.dumps(results)  # JSON-compatible
    assert stress_markdown(results).startswith("'dubins-coarse-test' adversarial task suite")


def test_task_swap_mid_rollout_never_touches_constraints(coarse_dubins_scenario, coarse_dubins_value):
    scenario = coarse_dubins_scenario
    controller = build_controller(scenario, Method(True, 20), coarse_dubins_value)
    bounds = [(m.g_lb.copy(), m.g_ub.copy()) for m in (*controller.models.running, controller.models.terminal)]
    landmarks = scenario.landmark_positions()
    holder = TaskHolder(controller, parse_task_spec({"goal": "dock"}, landmarks))
    replies = iter(['{"goal": "pillar", "weights": {"distance": 100000, "control": 1e-5}}', "not json",
                    '{"goal": [-30, 0]}'])
    planner = LanguageModelPlanner(lambda prompt: next(replies), landmarks)
    goals = []

    def before_step(k, x, _):
        if k in (10, 20, 30):
            holder.offer_command(planner, "go", step=k)
        goals.append(controller.task.goal)

    result = run_closed_loop(controller, scenario_plant(scenario), np.array([2.5, 0.0, np.pi, 1.5]), 40,
                             before_step=before_step)
    assert goals[9] == (4.0, 0.0) and goals[10] == goals[29] == (0.0, 0.0) and goals[30] == (-30.0, 0.0)
    assert holder.rejected_count == 1 and controller.task.goal == (-30.0, 0.0)
    assert not result.failed
    for model, (lb, ub) in zip((*controller.models.running, controller.models.terminal), bounds):
        assert np.array_equal(model.g_lb, lb) and np.array_equal(model.g_ub, ub)
    assert controller.models.terminal.value_constraint is not None


def test_run_task_rollouts_reports_both_methods(coarse_dubins_scenario, coarse_dubins_value):
    spec = parse_task_spec({"goal": "dock", "waypoints": [[3.0, -1.0]], "waypoint_radius": 0.6},
                           coarse_dubins_scenario.landmark_positions())
    runs = run_task_rollouts(coarse_dubins_scenario, coarse_dubins_value, spec, np.array([2.4, -1.0, 0.0, 1.5]),
                             horizon=10, steps=60)
    assert set(runs) == {"SV-MPC (10)", "Baseline (10)"}
    assert runs["SV-MPC (10)"]["targets_pursued"][:2] == [[3.0, -1.0], [4.0, 0.0]]
    assert runs["SV-MPC (10)"]["states"].shape == (61, 4)
