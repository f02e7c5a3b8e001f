"""The joint route (svmpc.tasks.arm_joint_route): straight when free, around an obstacle when not (a disc in
the plane, and the UR5's side panel), every checked configuration free; the pursuit moves forward."""

from __future__ import annotations

import numpy as np

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import braking_value_function
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.studies.arm_arrival import ROUTE_JOINT_MARGIN, trial_route
from svmpc.studies.arm_trial import initial_states
from svmpc.tasks.arm_joint_route import DEFAULT_CLEARANCE, JointRoutePursuit, plan_joint_route, segment_free

LOWER, UPPER = np.array([-2.0, -2.0]), np.array([2.0, 2.0])


def _outside_disc(configurations: np.ndarray) -> np.ndarray:
    return np.linalg.norm(configurations, axis=1) >= 0.5


def _dense(route: list[np.ndarray], resolution: float) -> np.ndarray:
    """Every route configuration at most ``resolution`` apart (per joint)."""
    points = [route[0]]
    for a, b in zip(route[:-1], route[1:]):
        count = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        points += [a + (b - a) * (i / count) for i in range(1, count + 1)]
    return np.array(points)


def test_a_free_straight_segment_is_the_route():
    start, goal = np.array([-1.0, 1.0]), np.array([1.0, 1.0])
    route = plan_joint_route(_outside_disc, start, goal, LOWER, UPPER)
    assert route is not None and len(route) == 2


def test_the_route_goes_around_a_disc_that_blocks_the_straight_way():
    start, goal = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    assert not segment_free(_outside_disc, start, goal, 0.05)
    route = plan_joint_route(_outside_disc, start, goal, LOWER, UPPER, seed=3)
    assert route is not None and len(route) > 2
    assert np.array_equal(route[0], start) and np.array_equal(route[-1], goal)
    assert np.all(_outside_disc(_dense(route, 0.01)))
    pursuit = JointRoutePursuit(route)
    carrot = pursuit.carrot(start)
    assert np.linalg.norm(carrot - start) > 0.1 and not pursuit.at_end(start)
    assert pursuit.at_end(goal) and np.array_equal(pursuit.carrot(goal), goal)


def test_the_ur5_route_keeps_every_sphere_clear_of_the_shelf():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "ur5_shelf.toml")
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    collision = arm_collision(scenario, robot)
    x0 = initial_states(scenario, robot, braking, 1)[0]
    reach, pursuit = trial_route(scenario.task, robot, collision, braking, x0[: robot.nq], 0.01)
    assert reach.reachable and pursuit is not None
    route = pursuit.route
    assert np.allclose(route[0], x0[: robot.nq]) and np.allclose(route[-1], reach.configuration)
    dense = _dense(route, 0.01)
    # every configuration on the way is collision free and inside the joint ranges; the route's inner
    # nodes keep the clearance (its ends, the start and the witness, may lie closer)
    assert float(collision.pair_distances_along(dense).min()) >= 0.0
    assert np.all(dense >= robot.q_lower - 1e-9) and np.all(dense <= robot.q_upper + 1e-9)
    if len(route) > 2:
        assert float(collision.pair_distances_along(np.array(route[1:-1])).min()) >= DEFAULT_CLEARANCE
    assert all(np.all(node >= robot.q_lower + ROUTE_JOINT_MARGIN - 1e-9) for node in route[1:-1])
