"""The cold start's warm start: an open-loop rollout that diverges is replaced by the state held."""

from __future__ import annotations

import numpy as np

from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped
from svmpc.studies.arm_trial import initial_states


def test_a_long_horizon_arm_starts_from_the_state_held_when_its_fall_diverges():
    """kuka-paper at h = 200 (within [2, 1000]): zero torques for 2 s let the arm fall until the terminal
    braking row refused the state ('state must be 2n finite numbers', a traceback from `svmpc study
    --horizon 200`). The first step now plans from the state held at every node."""
    scenario = load_shipped("kuka-paper")
    robot = build_arm(scenario)
    value = braking_value_function(scenario, robot)
    controller = make_arm_controller(scenario, value, arm_settings(scenario, horizon=200), robot)
    x0 = initial_states(scenario, robot, value, 1)[0]
    xs, us = controller._warm_start(x0)
    assert len(xs) == 201 and len(us) == 200 and np.all(np.isfinite(np.array(xs)))
    control, record = controller.step(x0)
    assert np.all(np.isfinite(control)) and record.solver_error is None
