"""A task on any scenario, SV-MPC and the baseline, each until done or timed out.

The route planner (:mod:`svmpc.tasks.route_planner`) first turns the task's
targets into a route around the scenario's planar failure geometry (the same
route for both methods); each method then runs
:func:`svmpc.tasks.task_run.run_planar_task` from the same state.  Without a
planar geometry (a pure user failure function) the task is pursued as given,
with a note.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller
from svmpc.tasks import TaskSpec
from svmpc.tasks.route_planner import DEFAULT_CLEARANCE, RoutedTask, RoutePlanner
from svmpc.tasks.task_run import run_planar_task


def route_planner(scenario: Scenario, clearance: float = DEFAULT_CLEARANCE) -> RoutePlanner | None:
    """The scenario's route planner over its planar failure geometry (None without one or without an arena)."""
    geometry = scenario.planar_geometry
    if geometry is None or geometry.arena is None:
        return None
    return RoutePlanner.for_geometry(geometry, clearance=clearance)


def plan_task(scenario: Scenario, spec: TaskSpec, initial_state: np.ndarray, use_route: bool = True,
              clearance: float = DEFAULT_CLEARANCE, planner: RoutePlanner | None = None) -> RoutedTask:
    """``spec`` with a planned route from the initial position (or as given, when not planning)."""
    if not use_route:
        return RoutedTask(spec, (), 0)
    planner = planner or route_planner(scenario, clearance)
    if planner is None:
        return RoutedTask(spec, ("no planar failure geometry with an arena: no route planned",), 0)
    a0, a1 = scenario.system.position_axes
    x0 = np.asarray(initial_state, dtype=float)
    return planner.route(spec, (float(x0[a0]), float(x0[a1])))


def run_scenario_task(scenario: Scenario, value_function: SafetyValueFunction | None, spec: TaskSpec,
                      initial_state: np.ndarray, method: Method, routed: RoutedTask | None = None,
                      timeout: float | None = None) -> dict[str, Any]:
    """One method on one (routed) task until done or timed out: outcome, states and counters."""
    routed = routed or RoutedTask(spec, (), 0)
    system = scenario.system
    controller = build_controller(scenario, method, value_function if method.uses_value else None)
    speed = system.speed if getattr(system, "velocity_axes", ()) else None
    start = time.perf_counter()
    run = run_planar_task(controller, scenario_plant(scenario), routed.spec, initial_state,
                          scenario.task.time_step, system.position_axes, speed, routed.notes, timeout,
                          routed.in_sight, routed.reroute)
    result, outcome = run.result, run.outcome
    return {
        "key": method.key, "failed": result.failed, "failure_step": result.failure_step,
        "min_margin": result.min_margin, "fallback_steps": result.fallback_count,
        "final_state": result.states[-1].tolist(), "final_distance_to_goal": outcome.remaining_distance,
        "targets_pursued": [list(t) for t in outcome.targets_pursued], "wall_s": time.perf_counter() - start,
        "reroutes": run.extras["reroutes"], "outcome": outcome.to_dict(), "summary": outcome.summary(),
        "status_line": outcome.summary(with_notes=False), "states": result.states,
    }


def run_task_rollouts(scenario: Scenario, value_function: SafetyValueFunction, spec: TaskSpec,
                      initial_state: np.ndarray, horizon: int = 20, timeout: float | None = None,
                      use_route: bool = True, clearance: float = DEFAULT_CLEARANCE,
                      ) -> tuple[RoutedTask, dict[str, dict[str, Any]]]:
    """The routed task, and SV-MPC and the baseline on it from one state (name -> outcome)."""
    routed = plan_task(scenario, spec, initial_state, use_route, clearance)
    runs = {}
    for method in (Method(True, horizon), Method(False, horizon)):
        runs[method.name] = run_scenario_task(scenario, value_function, spec, initial_state, method, routed, timeout)
    return routed, runs
