"""CSQP's line search and the cold-start budget (MpcSettings.line_search, merit_penalty,
cold_start_sqp_iterations; docs/performance.md, "Rejected plans")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from svmpc.control.scenario_controller import controller_for_scenario
from svmpc.config.scenario_tables import TaskConfig, ValueGridConfig
from svmpc.control import GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.arm_controllers import arm_settings
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry
from svmpc.scenarios import Scenario
from svmpc.scenarios.shipped import load_shipped
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.systems.builtin_systems import builtin_system


def _controller(**settings) -> MpcController:
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Disc((0.0, 0.0), 0.8),))
    scenario = Scenario("line-search", builtin_system("dubins4d"), failure, TaskConfig((3.0, 1.0), 1.0, 0.01),
                        ValueGridConfig((21, 21, 16, 9), 0.5, "low", 1e-3, 0.5, 0.1))
    return MpcController(SystemProblemBuilder(scenario, backend="python"), GoalDistanceCost(goal=(3.0, 1.0)),
                         MpcSettings(horizon=10, **settings))


@pytest.mark.parametrize("bad", [dict(line_search="armijo"), dict(merit_penalty=0.0),
                                 dict(merit_penalty=float("inf")), dict(merit_penalty=-1.0),
                                 dict(cold_start_sqp_iterations=0)])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ConfigError):
        MpcSettings(**bad)


def test_the_solver_gets_the_merit_line_search_and_keeps_it_after_a_reset():
    controller = _controller()
    for _ in range(2):
        solver = controller.solver
        assert solver.use_filter_line_search is False
        assert solver.mu_dynamic == solver.mu_constraint == -1.0  # CSQP: 10 x the largest multiplier
        controller.reset()
    fixed = _controller(merit_penalty=50.0).solver
    assert fixed.use_filter_line_search is False and fixed.mu_dynamic == fixed.mu_constraint == 50.0
    assert _controller(line_search="filter").solver.use_filter_line_search is True


def test_arms_keep_the_filter_their_cold_start_and_warm_start():
    settings = arm_settings(load_shipped("kuka-paper"))
    assert settings.line_search == "filter"
    assert settings.cold_start_sqp_iterations == settings.max_sqp_iterations
    assert settings.restart_after_rejection is False


def _rejecting(**settings) -> MpcController:
    """A controller whose every plan is rejected (a tolerance no plan meets)."""
    return _controller(constraint_tolerance=1e-300, max_sqp_iterations=1, cold_start_sqp_iterations=4,
                       termination_tolerance=1e-12, **settings)


def test_after_a_rejected_plan_the_next_step_starts_cold_from_the_fallback():
    start = np.array([-2.0, 0.5, 0.0, 1.0])
    controller = _rejecting()
    _, first = controller.step(start)
    assert first.used_fallback and controller.planned_states is None
    _, second = controller.step(start)  # cold again: the cold-start budget
    assert second.used_fallback and second.sqp_iterations == first.sqp_iterations > 1
    kept = _rejecting(restart_after_rejection=False)
    kept.step(start)
    assert kept.planned_states is not None  # the rejected plan is the next warm start
    _, warm = kept.step(start)
    assert warm.sqp_iterations <= 1


def test_a_cold_start_gets_its_own_iteration_budget():
    controller = _controller(max_sqp_iterations=1, cold_start_sqp_iterations=6, termination_tolerance=1e-12)
    start = np.array([-2.0, 0.5, 0.0, 1.0])
    _, first = controller.step(start)
    _, second = controller.step(start)
    assert 1 < first.sqp_iterations <= 6
    assert second.sqp_iterations <= 1
    controller.reset()  # a reset forgets the plan: cold again
    _, again = controller.step(start)
    assert again.sqp_iterations == first.sqp_iterations


def test_the_merit_line_search_does_not_cycle_where_the_filter_did():
    """The shipped Dubins car at h = 40 (the baseline, so no value grid is needed): from this start CSQP's
    filter accepted steps that bought cost with dynamics gaps from step 51 on, so that plans were rejected
    (the control group below); the merit line search converges there."""
    scenario = load_shipped("dubins")
    scenario = dataclasses.replace(scenario, mpc=dataclasses.replace(scenario.mpc, node_backend="python"))
    plant = scenario_plant(scenario)
    start = np.array([3.57404277, -4.66414425, 1.44296773, 0.52696686])
    rejected = {}
    for line_search in ("merit", "filter"):
        reference = controller_for_scenario(scenario, None, horizon=40)
        settings = dataclasses.replace(reference.settings, line_search=line_search)
        controller = MpcController(reference.builder, reference.task, settings, None)
        rollout = run_closed_loop(controller, plant, start, 56)
        assert not rollout.failed
        rejected[line_search] = rollout.fallback_count
    assert rejected["merit"] == 0
    assert rejected["filter"] > 0  # the control group: this start exercises the cycle


def test_with_settings_changes_only_the_settings():
    controller = _controller()
    filtered = controller.with_settings(line_search="filter")
    assert filtered is not controller and filtered.solver.use_filter_line_search is True
    assert (filtered.builder, filtered.task, filtered.value_function) == \
        (controller.builder, controller.task, controller.value_function)
    assert filtered.settings == dataclasses.replace(controller.settings, line_search="filter")
    assert controller.settings.line_search == "merit" and controller.solver.use_filter_line_search is False
