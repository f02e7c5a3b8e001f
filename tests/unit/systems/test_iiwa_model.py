"""The paper's iiwa (the shipped arm file kuka.toml): the model, the file's validation, the cylinder residual."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svmpc.config.toml_fields import read_toml
from svmpc.errors import ConfigError
from svmpc.geometry.solid_shapes import Cylinder
from svmpc.scenarios.arm_scenario import ArmScenario, parse_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped, shipped_path
from svmpc.systems.fixed_base_arm import FixedBaseArm

from derivative_checks import check_gradient, numeric_residual_derivatives


@pytest.fixture(scope="module")
def scenario() -> ArmScenario:
    return load_shipped("kuka-paper")


@pytest.fixture(scope="module")
def robot(scenario: ArmScenario) -> FixedBaseArm:
    return build_arm(scenario)


def test_model_has_six_dof_and_datasheet_limits(robot: FixedBaseArm) -> None:
    assert robot.model.nq == 6 and robot.model.nv == 6
    np.testing.assert_allclose(robot.torque_limits, [320, 320, 176, 176, 110, 40])
    np.testing.assert_allclose(np.degrees(robot.q_upper), [170, 120, 170, 120, 170, 120])
    np.testing.assert_allclose(np.degrees(robot.q_lower), [-170, -120, -170, -120, -170, -120])
    np.testing.assert_allclose(np.degrees(robot.v_max), [85, 85, 100, 75, 130, 135])
    # upright arm: the end effector sits on the base axis at the summed link heights
    p = robot.ee_position(np.zeros(6))
    assert abs(p[0]) < 1e-9 and abs(p[1]) < 1e-9 and p[2] == pytest.approx(1.261, abs=1e-3)


def test_fk_jacobian_matches_finite_differences(robot: FixedBaseArm) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        _, jac = robot.ee_position_jacobian(q)
        check_gradient(robot.ee_position, jac, q, rtol=1e-7, atol=1e-6, step=1e-6)


def test_cylinder_signed_distance_and_gradient(scenario: ArmScenario) -> None:
    (cyl,) = scenario.obstacles
    assert isinstance(cyl, Cylinder) and cyl.axis == (0.0, 0.0, 1.0)
    cx, cy, _ = cyl.center
    z_max = cyl.center[2] + cyl.half_length

    def distance(p: np.ndarray) -> float:
        return float(cyl.signed_distance(p[None])[0])

    assert distance(np.array([cx + cyl.radius + 0.1, cy, 0.5])) == pytest.approx(0.1)
    assert distance(np.array([cx, cy, 0.5])) < 0.0
    above = np.array([cx + cyl.radius + 0.3, cy, z_max + 0.4])
    assert distance(above) == pytest.approx(0.5)
    rng = np.random.default_rng(2)
    for _ in range(20):
        p = np.array([cx, cy, 0.5]) + rng.uniform(-0.5, 0.5, 3)
        _, g = cyl.signed_distance_and_gradient(p[None])
        check_gradient(distance, g[0], p, rtol=1e-7, atol=1e-5, step=1e-7)


def test_collision_residual_derivatives_match_finite_differences(scenario: ArmScenario, robot: FixedBaseArm) -> None:
    import crocoddyl

    from svmpc.control.arm_problem import CollisionResidual
    from svmpc.scenarios.arm_setup import arm_collision

    state = crocoddyl.StateMultibody(robot.model)
    residual = CollisionResidual(state, 6, arm_collision(scenario, robot), scale=10.0)
    collector = crocoddyl.DataCollectorMultibody(robot.model.createData())
    data = residual.createData(collector)
    x = np.array([-0.3, 0.6, 0.1, -1.2, 0.1, 0.8, 0.5, 0, 0, 0, 0, 0])
    residual.calc(data, x, np.zeros(6))
    residual.calcDiff(data, x, np.zeros(6))
    rx = np.array(data.Rx).reshape(-1)
    fd, _ = numeric_residual_derivatives(residual, data, x, np.zeros(6), step=1e-6)
    np.testing.assert_allclose(rx, fd.reshape(-1), atol=1e-5)


def test_scenario_defaults_and_validation(scenario: ArmScenario) -> None:
    s = scenario
    assert s.task.duration == 1.0 and s.task.time_step == 0.01 and s.task.planning_horizon == 15
    assert s.task.steps == 100
    raw = read_toml(shipped_path("kuka-paper"))
    raw["robot"]["limits"]["torque"] = [-320.0, 320, 176, 176, 110, 40]
    with pytest.raises(ConfigError, match="torque"):
        parse_arm_scenario(raw)
    raw = read_toml(shipped_path("kuka-paper"))
    raw["obstacles"][0]["colour"] = "red"
    with pytest.raises(ConfigError, match="unknown field"):
        parse_arm_scenario(raw)
    raw = read_toml(shipped_path("kuka-paper"))
    raw["acceleration"]["lower"][0] = 1.0
    with pytest.raises(ConfigError, match="lower < 0 < upper"):
        parse_arm_scenario(raw)
    assert math.isfinite(s.obstacles[0].radius)


def test_zoh_torque_realises_the_mean_acceleration(robot: FixedBaseArm) -> None:
    """Held for a step, RNEA(q, v, a) misses the mean acceleration a; the corrected torque meets it."""
    rng = np.random.default_rng(11)
    dt, sub = 0.01, 10
    rnea_err, zoh_err = [], []
    for _ in range(10):
        q = rng.uniform(0.8 * robot.q_lower, 0.8 * robot.q_upper)
        v = rng.uniform(-0.9 * robot.v_max, 0.9 * robot.v_max)
        a = rng.uniform(-4.0, 4.0, 6)
        for tau, errs in ((robot.inverse_dynamics(q, v, a), rnea_err), (robot.zoh_torque(q, v, a, dt, sub), zoh_err)):
            _, vs = robot.flow(q, v, tau, dt, sub)
            errs.append(np.max(np.abs((vs[-1] - v) / dt - a)))
    # measured: RNEA misses by up to ~1.5 rad/s^2, the two-correction torque by ~2e-3
    assert max(zoh_err) < 1e-2 * max(rnea_err)
    assert max(zoh_err) < 5e-3


def test_step_is_the_last_substep_of_flow(robot: FixedBaseArm) -> None:
    x = np.concatenate([np.full(6, 0.3), np.full(6, -0.5)])
    tau = robot.gravity(x[:6])
    qs, vs = robot.flow(x[:6], x[6:], tau, 0.01, 10)
    np.testing.assert_allclose(robot.step(x, tau, 0.01, 10), np.concatenate([qs[-1], vs[-1]]))


def test_tail_tracking_keeps_the_plant_on_the_plans_speeds(scenario: ArmScenario, robot: FixedBaseArm) -> None:
    """A 14-step tail of an Euler-model plan: the planned torques drift open loop on the plant, tail_control does not."""
    from svmpc.control.arm_problem import ArmProblemBuilder
    from svmpc.control.fallback import FeasiblePlanFallback
    from svmpc.control.step_record import ControlSource

    builder = ArmProblemBuilder.from_scenario(scenario, robot)
    dt, sub = scenario.task.time_step, scenario.task.plant_substeps
    rng = np.random.default_rng(4)
    q0 = rng.uniform(0.5 * robot.q_lower, 0.5 * robot.q_upper)
    v0 = rng.uniform(-0.7 * robot.v_max, 0.7 * robot.v_max)
    # a plan on the MPC's model: semi-implicit Euler of ABA at each node's start
    xs, us = [np.concatenate([q0, v0])], []
    for k in range(15):
        q, v = xs[-1][:6], xs[-1][6:]
        u = robot.inverse_dynamics(q, v, 2.0 * np.sin(0.3 * k + np.arange(6)))
        a = robot.forward_dynamics(q, v, u)
        v_next = v + dt * a
        xs.append(np.concatenate([q + dt * v_next, v_next]))
        us.append(u)
    xs, us = np.array(xs), np.array(us)
    errors = {}
    first = float(np.max(np.abs(robot.step(xs[0], us[0], dt, sub)[6:] - xs[1][6:])))  # one step's drift
    for name, tracker in (("open loop", None), ("tracked", builder.tail_control)):
        fallback = FeasiblePlanFallback(None, tracker, dt)
        fallback.accept(us, xs)
        x = robot.step(xs[0], us[0], dt, sub)  # the first control was applied by the solver's step
        worst = 0.0
        for k in range(1, 15):
            u, source = fallback.next_control(x)
            assert source == ControlSource.PLAN_TAIL
            x = robot.step(x, u, dt, sub)
            worst = max(worst, float(np.max(np.abs(x[6:] - xs[k + 1][6:]))))
        errors[name] = worst
    # open loop the speed error grows every step; tracked, it stays the first step's (no accumulation)
    assert errors["open loop"] > 5.0 * first
    assert errors["tracked"] < first + 2e-3


def test_tail_as_planned_realises_the_plans_acceleration(scenario: ArmScenario, robot: FixedBaseArm) -> None:
    """Outside the braking set the tail realises the plan's mean acceleration (within the whole box) on the
    model, unless a shrunk target keeps the held torque's acceleration in the box: a shrink that cannot keep
    the box only leaves the plan."""
    from svmpc.control.arm_problem import ArmProblemBuilder

    builder = ArmProblemBuilder.from_scenario(scenario, robot)
    dt, sub, n = scenario.task.time_step, scenario.task.plant_substeps, robot.nq
    rng = np.random.default_rng(7)
    kept = 0
    for _ in range(40):
        q = rng.uniform(0.5 * robot.q_lower, 0.5 * robot.q_upper)
        v = rng.uniform(-0.9 * robot.v_max, 0.9 * robot.v_max)
        a = rng.uniform(builder.a_lo, builder.a_hi)
        x, x_next = np.concatenate([q, v]), np.concatenate([q + dt * (v + dt * a), v + dt * a])
        tau = builder.tail_control(x, x, x_next, np.zeros(n), dt, True)
        planned = np.clip(robot.zoh_torque(q, v, a, dt, sub), -builder.tau_max, builder.tau_max)
        if builder._box_excess(q, v, planned, dt) <= 0.0:  # the plan keeps the box: the plan
            np.testing.assert_allclose(tau, planned)
            kept += 1
        elif not np.allclose(tau, planned):  # else the plan's, or a shrink that keeps the box
            assert builder._box_excess(q, v, tau, dt) <= 0.0
        assert np.all(np.abs(builder.tail_control(x, x, x_next, np.zeros(n), dt, False)) <= builder.tau_max + 1e-12)
    assert kept > 0
