"""The plan check's per-row tolerances: the arm's acceleration rows are held to half their back-off from the
box (their scale, ~diag M(q), is ~0.01 on a wrist joint, where CSQP's residual is 0.01-0.02 rad/s^2), every
other row to the controller's ``constraint_tolerance``; a plant that needs the looser rows arrives."""

from __future__ import annotations

import numpy as np
from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.mpc_controller import check_scales
from svmpc.control.problem_builder import NodeModels
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.studies.arm_trial import initial_states
from svmpc.studies.arm_trial_batch import ArmStudyWorkload, run_arm_trial
from shipped_files import REPO_ROOT


def test_check_scales_hold_each_row_to_its_own_tolerance():
    models = NodeModels(running=(), terminal=None, row_scales=(np.array([2.0, 0.01]), np.array([10.0])),
                        row_tolerances=(np.array([0.0, 0.05]), np.array([0.0])))
    scales = check_scales(models, 5e-3)
    np.testing.assert_allclose(scales, [2.0, 0.01 * 10.0, 10.0])
    # a scaled excess of 4e-4 on the wrist row is 0.04 unscaled: inside its 0.05, reported as 0.004 <= 5e-3
    assert 4e-4 / scales[1] <= 5e-3
    assert 6e-4 / scales[1] > 5e-3
    untouched = NodeModels(running=(), terminal=None, row_scales=(np.array([2.0, 0.01]),))
    np.testing.assert_array_equal(check_scales(untouched, 5e-3), [2.0, 0.01])


def test_the_arm_rows_carry_the_acceleration_tolerance_and_nothing_else():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_table.toml")
    robot = build_arm(scenario)
    controller = make_arm_controller(scenario, braking_value_function(scenario, robot), arm_settings(scenario),
                                     robot)
    models, n = controller.models, robot.nq
    box = np.maximum(np.abs(scenario.acceleration_lower), np.abs(scenario.acceleration_upper))
    expected = 0.5 * (1.0 - 0.97) * box
    node0, node1 = models.row_tolerances[0], models.row_tolerances[1]
    # node 0: the step-start and the step-end acceleration rows, then the torque rows
    np.testing.assert_allclose(node0[:2 * n], np.concatenate([expected, expected]))
    assert not np.any(node0[2 * n:])
    np.testing.assert_allclose(node1[:n], expected)
    assert not np.any(node1[n:])  # torque, collision, limits
    assert not np.any(models.row_tolerances[-1])  # the terminal value row keeps the strict tolerance
    assert all(t.shape == s.shape for t, s in zip(models.row_tolerances, models.row_scales))


def test_the_arm_that_held_still_beside_a_person_now_resumes():
    """panda_people's trial 179 (seed 0): every plan sat on the acceleration box 0.003-0.02 rad/s^2 above the
    strict tolerance, so SV-MPC braked and held still for all 8 s (796 fallback steps, 0.81 m from the goal)."""
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    settings = arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking_value_function(scenario, robot), 200)
    workload = ArmStudyWorkload(scenario, "braking", settings, None, False, "none")
    result = run_arm_trial(workload.build(), ("sv-mpc-braking", 179, x0s[179]))
    assert result.arrived and not result.collided and not result.mover_collided
    assert result.fallbacks < 400
