"""Any fixed-base arm from its URDF: joints, locking, limits, kinematic bounds, the step-end rows."""

from __future__ import annotations

import crocoddyl
import numpy as np
import pytest

from svmpc.control.arm_problem import StepEndAcceleration
from svmpc.errors import ConfigError, StateError
from svmpc.systems.fixed_base_arm import ArmSpec, FixedBaseArm
from svmpc.systems.robot_descriptions import robot_description

from derivative_checks import numeric_residual_derivatives

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


@pytest.fixture(scope="module")
def panda() -> FixedBaseArm:
    d = robot_description("panda")
    return FixedBaseArm(ArmSpec(urdf_path=d.urdf_path, package_dirs=d.package_dirs, joints=PANDA_JOINTS,
                                locked={"panda_finger_joint1": 0.02}, end_effector="panda_hand",
                                tool_offset=(0.0, 0.0, 0.1)))


def test_panda_has_seven_joints_and_urdf_limits(panda: FixedBaseArm) -> None:
    assert panda.nq == 7 and panda.state_dim == 14 and panda.joint_names == PANDA_JOINTS
    np.testing.assert_allclose(panda.torque_limits, [87, 87, 87, 87, 12, 12, 12])
    assert np.all(panda.q_lower < panda.q_upper) and np.all(panda.v_max > 0)


def test_limit_overrides_replace_the_urdf() -> None:
    d = robot_description("ur5")
    arm = FixedBaseArm(ArmSpec(urdf_path=d.urdf_path, end_effector="tool0", torque=(100.0,) * 6,
                               velocity=(1.0,) * 6))
    np.testing.assert_allclose(arm.torque_limits, 100.0)
    np.testing.assert_allclose(arm.v_max, 1.0)
    with pytest.raises(ConfigError, match="expected 6"):
        FixedBaseArm(ArmSpec(urdf_path=d.urdf_path, end_effector="tool0", torque=(1.0,) * 5))


@pytest.mark.parametrize("spec, message", [
    (dict(joints=("panda_joint1", "nope")), "not in the URDF"),
    (dict(joints=PANDA_JOINTS, locked={"panda_joint1": 0.0}), "both controlled and locked"),
    (dict(joints=PANDA_JOINTS, end_effector="nowhere"), "end effector"),
    (dict(joints=PANDA_JOINTS, locked={"panda_finger_joint1": float("nan")}), "finite"),
    (dict(joints=PANDA_JOINTS, locked={"panda_finger_joint1": 100.0}), r"value 100 is outside its URDF range \[0, 0.04\]"),
])
def test_bad_arm_specs_are_config_errors(spec: dict, message: str) -> None:
    d = robot_description("panda")
    with pytest.raises(ConfigError, match=message):
        FixedBaseArm(ArmSpec(urdf_path=d.urdf_path, package_dirs=d.package_dirs, **spec))


def test_missing_urdf_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="URDF not found"):
        FixedBaseArm(ArmSpec(urdf_path="/does/not/exist.urdf"))


def test_states_are_checked(panda: FixedBaseArm) -> None:
    with pytest.raises(StateError):
        panda.check_state(np.zeros(12))
    with pytest.raises(StateError):
        panda.check_state(np.full(14, np.nan))


def test_reach_radii_bound_the_end_effector_speed(panda: FixedBaseArm) -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(panda.q_lower, panda.q_upper)
        v = rng.uniform(-1.0, 1.0, 7)
        _, jac = panda.ee_position_jacobian(q)
        assert np.linalg.norm(jac @ v) <= panda.reach_radii @ np.abs(v) + 1e-12


def test_zoh_torque_realises_the_mean_acceleration(panda: FixedBaseArm) -> None:
    q = np.array([0.1, 0.3, 0.0, -1.8, 0.0, 2.1, 0.7])
    v = np.array([1.0, -0.3, 0.2, 0.4, -0.5, 0.3, 0.1])
    a = np.array([-2.0, 1.0, 0.5, -1.0, 2.0, -1.5, 1.0])
    tau = panda.zoh_torque(q, v, a, 0.01, 10)
    _, vs = panda.flow(q, v, tau, 0.01, 10)
    np.testing.assert_allclose((vs[-1] - v) / 0.01, a, atol=0.05)


def test_step_end_acceleration_rows_match_finite_differences(panda: FixedBaseArm) -> None:
    state = crocoddyl.StateMultibody(panda.model)
    residual = StepEndAcceleration(state, 7, panda, 0.01, np.linspace(0.5, 2.0, 7))
    data = residual.createData(crocoddyl.DataCollectorMultibody(panda.model.createData()))
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-1, 1, 7) * 0.5 + np.array([0, 0.3, 0, -1.8, 0, 2.1, 0.7]),
                        rng.uniform(-1, 1, 7)])
    u = rng.uniform(-10, 10, 7)
    residual.calc(data, x, u)
    residual.calcDiff(data, x, u)
    rx, ru = np.array(data.Rx), np.array(data.Ru)
    fx, fu = numeric_residual_derivatives(residual, data, x, u, step=1e-6)
    np.testing.assert_allclose(rx, fx, atol=1e-4 * max(1.0, np.abs(rx).max()))
    np.testing.assert_allclose(ru, fu, atol=1e-4 * max(1.0, np.abs(ru).max()))
