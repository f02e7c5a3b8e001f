"""Task rollouts until done: arrival at rest (and its time), timeout (with the distance left), and a goal no
route reaches (moved to the closest reachable point, with a note, never an error)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svmpc.studies.scenario_study import Method
from svmpc.studies.task_rollouts import plan_task, run_scenario_task
from svmpc.tasks import LandmarkPlanner, parse_task_spec
from svmpc.tasks.task_run import ARRIVED, TIMED_OUT, timeout_steps

START = np.array([-1.5, 1.0, math.pi, 1.0])  # heading west, 2.7 m from the west gate
SV_MPC = Method(True, 20)


@pytest.fixture(scope="module")
def scenario(coarse_dubins_scenario):
    return coarse_dubins_scenario


def _run(scenario, value, data, start=START, timeout=None, use_route=True):
    spec = parse_task_spec(data, scenario.landmark_positions())
    routed = plan_task(scenario, spec, start, use_route)
    return routed, run_scenario_task(scenario, value, spec, start, SV_MPC, routed, timeout)


def test_arrives_at_rest_and_stops_the_rollout(scenario, coarse_dubins_value):
    _, run = _run(scenario, coarse_dubins_value, {"goal": "west_gate"})
    outcome = run["outcome"]
    assert outcome["status"] == ARRIVED and not run["failed"]
    assert outcome["remaining_distance"] <= 0.3 and outcome["final_speed"] <= 0.1
    assert 0.5 < outcome["arrival_time_s"] < 10.0
    assert run["states"].shape[0] - 1 == round(outcome["arrival_time_s"] / 0.01)  # ended on arrival
    assert run["summary"].startswith(f"arrived in {outcome['arrival_time_s']:.2f} s")


def test_a_task_that_passes_its_goal_is_done_on_reaching_it(scenario, coarse_dubins_value):
    _, stop = _run(scenario, coarse_dubins_value, {"goal": "west_gate"})
    _, passing = _run(scenario, coarse_dubins_value, {"goal": "west_gate", "stop_at_goal": False})
    assert passing["outcome"]["status"] == ARRIVED
    assert passing["outcome"]["arrival_time_s"] < stop["outcome"]["arrival_time_s"]
    assert passing["outcome"]["final_speed"] > 0.1


def test_times_out_with_the_remaining_distance(scenario, coarse_dubins_value):
    _, run = _run(scenario, coarse_dubins_value, {"goal": "dock", "timeout": 0.5})
    outcome = run["outcome"]
    assert outcome["status"] == TIMED_OUT and outcome["arrival_time_s"] is None
    assert run["states"].shape[0] - 1 == timeout_steps(0.5, 0.01) == 50
    assert outcome["remaining_distance"] > 3.0
    assert run["summary"].startswith(f"timed out after 0.5 s, {outcome['remaining_distance']:.2f} m from the goal")


def test_goal_inside_an_obstacle_goes_to_the_closest_reachable_point(scenario, coarse_dubins_value):
    routed, run = _run(scenario, coarse_dubins_value, {"goal": "pillar"})  # centre of the disc r = 1 at 0
    assert len(routed.notes) == 1 and "pillar" in routed.notes[0] and "inside an obstacle" in routed.notes[0]
    moved = routed.spec.goal.position
    assert math.hypot(*moved) == pytest.approx(1.0 + 0.5, abs=0.15)  # radius + clearance
    assert not run["failed"] and run["outcome"]["status"] == ARRIVED
    assert "note: pillar: target (0, 0) is unreachable" in run["summary"]


def test_landmark_command_route_reaches_both_targets(scenario, coarse_dubins_value):
    spec = LandmarkPlanner(scenario.landmark_positions()).plan("go to the north bay, then the west gate")
    start = np.array([1.5, -3.5, math.pi / 2, 0.0])
    routed = plan_task(scenario, spec, start)
    run = run_scenario_task(scenario, coarse_dubins_value, spec, start, SV_MPC, routed)
    pursued = [tuple(t) for t in run["targets_pursued"]]
    assert (0.0, 4.0) in pursued and pursued[-1] == (-4.0, 0.0)
    assert run["outcome"]["status"] == ARRIVED and not run["failed"]


def test_a_generic_system_arrives_at_rest_by_its_velocity_axes():
    from svmpc.config.scenario_tables import Landmark, TaskConfig, ValueGridConfig
    from svmpc.geometry import Arena, Box, PlanarFailureGeometry
    from svmpc.scenarios import Scenario
    from svmpc.systems.builtin_systems import builtin_system

    system = builtin_system("double_integrator2d")  # speed = |(vx, vy)|
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Box((0.0, 3.0), (0.3, 0.5)),))
    scenario = Scenario("di-open", system, failure, TaskConfig((3.0, 0.0), 1.0, 0.01),
                        ValueGridConfig((9, 9, 5, 5), 0.5, "low", 1e-3, 0.5, 0.1),
                        landmarks=(Landmark("east", (3.0, 0.0)),))
    start = np.array([-3.0, 0.0, 0.0, 0.0])
    spec = parse_task_spec({"goal": "east", "timeout": 15.0}, scenario.landmark_positions())
    routed = plan_task(scenario, spec, start)
    run = run_scenario_task(scenario, None, spec, start, Method(False, 20), routed)  # the baseline: no value
    assert run["outcome"]["status"] == ARRIVED and not run["failed"]
    assert run["outcome"]["final_speed"] == pytest.approx(math.hypot(*run["final_state"][2:]))
    assert run["outcome"]["final_speed"] <= 0.1


class _StillController:
    """A controller whose robot never moves (records the costs it is given)."""

    def __init__(self):
        self.records, self.tasks = [], []

    def reset(self):
        self.records = []

    def set_task(self, task):
        self.tasks.append(task)

    def step(self, state):
        return np.zeros(2), None


def test_a_stalled_robot_is_rerouted_from_where_it_stands():
    from svmpc.simulation.closed_loop import Plant
    from svmpc.tasks import Target
    from svmpc.tasks.task_run import run_planar_task

    plant = Plant(step=lambda x, u: x, failure_margin=lambda x: 1.0)
    spec = parse_task_spec({"goal": [3.0, 0.0], "waypoints": [[0.0, 2.0]], "timeout": 2.5}, {})
    routed = spec.with_route((Target((-1.0, 1.0), planned=True), *spec.waypoints), spec.goal)
    asked = []

    def reroute(task, position):
        asked.append((task, position))
        return task.with_route((Target((-2.0, 0.5), planned=True), *task.waypoints), task.goal)

    run = run_planar_task(_StillController(), plant, routed, np.array([-2.0, 0.0, 0.0, 0.0]), 0.01, (0, 1),
                          reroute=reroute)
    assert run.outcome.status == TIMED_OUT and run.extras["reroutes"] == 2  # after 1 s and 2 s
    remaining, position = asked[0]
    assert position == (-2.0, 0.0)
    assert [t.position for t in remaining.route] == [(0.0, 2.0), (3.0, 0.0)]  # planned points dropped
    assert run.outcome.targets_pursued[:2] == ((-1.0, 1.0), (-2.0, 0.5))
