"""The fallback's tail guard (MpcSettings.tail_guard): the last plan's tail is dropped when V at the actual
state is in [0, terminal level), and the safe policy takes over for good; below 0 the tail is kept."""

from __future__ import annotations

import numpy as np

from svmpc.control.arm_controllers import arm_settings
from svmpc.control.fallback import FeasiblePlanFallback
from svmpc.control.settings import MpcSettings
from svmpc.control.step_record import ControlSource
from svmpc.scenarios.shipped import load_shipped


class _Value:
    """V(x) = x[0]; its safe policy returns -1."""

    state_dim = 1

    def value(self, x: np.ndarray) -> float:
        return float(x[0])

    def safe_control(self, x: np.ndarray) -> np.ndarray:
        return np.array([-1.0])


def _fallback() -> FeasiblePlanFallback:
    fallback = FeasiblePlanFallback(_Value())  # type: ignore[arg-type]
    fallback.accept(np.array([[0.0], [1.0], [2.0], [3.0]]))
    return fallback


def test_the_tail_runs_while_the_state_keeps_the_level_then_the_safe_policy():
    fallback = _fallback()
    control, source = fallback.next_control(np.array([0.5]), guard_level=0.1)
    assert source is ControlSource.PLAN_TAIL and control[0] == 1.0
    control, source = fallback.next_control(np.array([0.05]), guard_level=0.1)  # drifted below the level
    assert source is ControlSource.SAFE_CONTROL and control[0] == -1.0
    _, source = fallback.next_control(np.array([0.5]), guard_level=0.1)  # the dropped tail does not come back
    assert source is ControlSource.SAFE_CONTROL and fallback.tail_left == 0


def test_outside_the_set_the_tail_is_kept():
    """Below V = 0 braking is not certified: a plan passing outside {V >= 0} (a swerve its rows keep clear) goes
    on; braking there drove the Panda into the table from boundary-band starts (6 of 300 on the nominal plant)."""
    fallback = _fallback()
    sources = [fallback.next_control(np.array([x]), guard_level=0.1)[1] for x in (-0.02, -0.01, 0.03)]
    assert sources == [ControlSource.PLAN_TAIL, ControlSource.PLAN_TAIL, ControlSource.SAFE_CONTROL]


def test_a_band_start_that_braked_into_the_table_arrives():
    """panda_table, --starts band, trial 1 of 300 (seed 0): with the tail dropped below V = 0 the braking policy
    left the set and the arm hit the table (27 mm deep by its spheres); keeping the tail there it arrives."""
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_trial import initial_states, run_trial

    from shipped_files import REPO_ROOT

    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_table.toml")
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    x0 = initial_states(scenario, robot, braking, 2, "band")[1]
    assert 0.0 <= braking.value(x0) < 0.02
    result = run_trial("sv-mpc-braking", 1, x0, scenario, robot, braking, arm_settings(scenario))
    assert result.success and not result.collided and result.min_distance > 0.0


def test_without_a_level_the_tail_runs_out_first():
    fallback = _fallback()
    sources = [fallback.next_control(np.array([-5.0]))[1] for _ in range(4)]
    assert sources == [ControlSource.PLAN_TAIL] * 3 + [ControlSource.SAFE_CONTROL]


def test_the_guard_is_on_for_arms_and_off_for_planar_systems():
    assert arm_settings(load_shipped("kuka-paper")).tail_guard
    assert not MpcSettings().tail_guard


def test_outside_the_set_the_tail_is_told_to_follow_the_plan_as_planned():
    seen = []

    def tail_control(state, planned, planned_next, control, time_step, as_planned):
        seen.append(as_planned)
        return control

    fallback = FeasiblePlanFallback(_Value(), tail_control, 0.01)  # type: ignore[arg-type]
    fallback.accept(np.zeros((4, 1)), np.zeros((5, 1)))
    for x in (0.5, -0.01, 0.2):
        fallback.next_control(np.array([x]))
    assert seen == [False, True, False]


def test_a_perturbed_plant_that_braked_into_an_obstacle_from_outside_the_set_arrives(monkeypatch):
    """panda_people at +/-10 % with the observer, trial 267 of 300 (seed 0): the tail, started outside the
    braking set, shrank the plan's accelerations to keep the held torque's drift in the box, ended 0.058 m
    outside the set and braked into a static obstacle (45 mm deep by its spheres, 7 mm by the meshes).  Realised as
    planned it arrives.  On the compiled nodes, as the study ran it (the Python nodes' round-off gives
    another rollout, which arrives either way)."""
    monkeypatch.setenv("SVMPC_NODE_BACKEND", "native")
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_trial import PlantError, initial_states
    from svmpc.studies.arm_trial_batch import ArmStudyWorkload, run_arm_trial

    from shipped_files import REPO_ROOT

    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    x0 = initial_states(scenario, robot, braking_value_function(scenario, robot), 300, "uniform")[267]
    workload = ArmStudyWorkload(scenario, "braking", arm_settings(scenario), PlantError(0.0, 0.0, 0.1), False,
                                "mesh", True, "svmpc", False)
    result = run_arm_trial(workload.build(), ("sv-mpc-braking", 267, x0))
    assert not result.collided and result.min_distance > 0.0 and not result.mesh_collided
    assert result.arrived
