"""The arm MPC's rows against a mover: node k sees it grown by v k dt, the terminal node its braking term."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import arm_settings, make_arm_controller
from svmpc.control.moving_obstacle_rows import MoverRowSet
from svmpc.errors import ConfigError
from svmpc.geometry.moving_obstacles import MoverObservations
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm


@pytest.fixture(scope="module")
def case():  # type: ignore[no-untyped-def]
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    observations = MoverObservations(scenario.movers)
    spheres = arm_collision(scenario, robot).spheres
    settings = arm_settings(scenario)
    controllers = {
        "sv-mpc": make_arm_controller(scenario, braking, settings, robot,
                                      movers=MoverRowSet(observations, spheres, grow=True, braking=braking)),
        "baseline": make_arm_controller(scenario, None, settings, robot,
                                        movers=MoverRowSet(observations, spheres, grow=False)),
    }
    return scenario, robot, observations, controllers


def _hold(controller, robot, x):  # type: ignore[no-untyped-def]
    """The plan of holding still at x (gravity torques), its violation by the controller's own check."""
    h = controller.settings.horizon
    xs, us = np.tile(x, (h + 1, 1)), np.tile(robot.gravity(x[: robot.nq]), (h, 1))
    controller.problem.x0 = x
    return controller._check_plan(xs, us)[0]


def _put_at_clearance(observations, robot, spheres_of, x, clearance):  # type: ignore[no-untyped-def]
    """Observe the person on the ray from the base through the hand where the arm at rest at x clears it by
    ``clearance`` (bisection)."""
    hand = robot.ee_position(x[: robot.nq])
    direction = np.array([hand[0], hand[1], 0.0]) / np.hypot(hand[0], hand[1])
    near, far = 0.0, 5.0
    for _ in range(50):
        middle = 0.5 * (near + far)
        observations.feeds[0].reset(middle * direction + [0.0, 0.0, 0.9], 0.0)
        near, far = (middle, far) if spheres_of(x[: robot.nq]) < clearance else (near, middle)
    position = far * direction + [0.0, 0.0, 0.9]
    observations.feeds[0].reset(position, 0.0)
    observations.observe([position], 0.0)  # (no move: tells the rows)


def test_a_plan_whose_node_enters_the_grown_set_is_rejected(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, observations, controllers = case
    sv, baseline = controllers["sv-mpc"], controllers["baseline"]
    x = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(robot.nq)])
    clearance = sv.builder.movers.clearance
    spheres_of = lambda q: float(clearance.pair_distances(q).min())  # noqa: E731
    tolerance = sv.settings.constraint_tolerance
    observations.feeds[0].reset([10.0, -1.0, 0.9], 0.0)
    observations.observe([[10.0, -1.0, 0.9]], 0.0)
    assert _hold(sv, robot, x) <= tolerance and _hold(baseline, robot, x) <= tolerance
    # 0.1 m away at rest: node k is clear of the person grown by 1.6 k dt only up to k = 5 (0.08 m + the 0.01 margin)
    _put_at_clearance(observations, robot, spheres_of, x, 0.1)
    dt, h, v = sv.settings.time_step, sv.settings.horizon, scenario.movers[0].max_speed
    worst_node = 0.1 - v * (h - 1) * dt - 0.01  # the last running node's row (the terminal one is the braking term's)
    violation = _hold(sv, robot, x)
    assert violation > tolerance
    assert violation >= -worst_node - 1e-6
    assert _hold(baseline, robot, x) <= tolerance  # the baseline sees the person where it is: 0.1 m away
    # 0.4 m away every node's grown set is clear, and the braking term at rest too (0.4 - 1.6 * 0.155 > 0.01)
    _put_at_clearance(observations, robot, spheres_of, x, 0.4)
    assert _hold(sv, robot, x) <= tolerance


def test_compiled_and_python_rows_agree(case) -> None:  # type: ignore[no-untyped-def]
    """The compiled rows (each node's own compiled obstacles, moved after every observation) equal the Python ones."""
    from svmpc.control import native_build
    from svmpc.control.arm_problem import ArmGoalTask, ArmProblemBuilder
    from svmpc.control.mpc_controller import MpcController

    try:
        native_build.arm_rows_module()
    except native_build.NativeBuildError as exc:
        pytest.skip(f"compiled arm rows not buildable here: {exc}")
    scenario, robot, observations, controllers = case
    braking = controllers["sv-mpc"].value_function
    spheres = arm_collision(scenario, robot).spheres
    task = ArmGoalTask(goal=scenario.task.goal)
    settings = controllers["sv-mpc"].settings
    built = {}
    for backend in ("native", "python"):
        builder = ArmProblemBuilder.from_scenario(scenario, robot, backend=backend,
                                                  movers=MoverRowSet(observations, spheres, grow=True, braking=braking))
        built[backend] = MpcController(builder, task, settings, braking)
    assert built["native"].builder.compiled_rows and not built["python"].builder.compiled_rows
    rng = np.random.default_rng(0)
    x = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(robot.nq)])
    h = settings.horizon
    for step in range(3):
        position = [0.7 + 0.05 * step, -0.5, 0.9]
        observations.feeds[0].reset(position, 0.0)
        observations.observe([position], 0.0)  # the compiled rows move here
        xs = np.tile(x, (h + 1, 1)) + rng.normal(0.0, 0.02, (h + 1, x.size))
        us = np.tile(robot.gravity(x[: robot.nq]), (h, 1))
        violations = []
        for c in built.values():
            c.problem.x0 = xs[0]
            violations.append(c._check_plan(xs, us)[0])
        assert violations[0] > 0.0 and abs(violations[0] - violations[1]) <= 1e-9 * max(1.0, violations[0])
        rows = [np.concatenate([np.asarray(d.g) for d in c.problem.runningDatas]) for c in built.values()]
        np.testing.assert_allclose(rows[0], rows[1], atol=1e-10)


def test_a_scenario_with_movers_needs_their_rows(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, _, _ = case
    with pytest.raises(ConfigError, match=r"\[\[movers\]\] need the moving-obstacle rows"):
        make_arm_controller(scenario, None, arm_settings(scenario), robot)
