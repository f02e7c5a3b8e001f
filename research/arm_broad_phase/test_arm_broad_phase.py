"""The arm's broad phase: the pair subset matches the full set, dropped pairs stay far, rows stay consistent."""

import crocoddyl
import numpy as np
import pytest

from svmpc.control.arm_problem import ArmMargins, ArmProblemBuilder, CollisionResidual
from svmpc.errors import ConfigError
from svmpc.geometry.arm_broad_phase import BroadPhase, joint_travel_bound
from svmpc.scenarios.arm_scenario import load_any_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm

TOL = 5e-3  # the arm MPC's plan-check tolerance (arm_settings)


@pytest.fixture(scope="module")
def panda():
    scenario = load_any_arm_scenario("examples/arms/panda_table.toml")
    robot = build_arm(scenario)
    return scenario, robot, arm_collision(scenario, robot)


def _random_q(robot, rng):
    return rng.uniform(robot.q_lower, robot.q_upper)


def test_subset_matches_every_pair(panda):
    _, robot, collision = panda
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = _random_q(robot, rng)
        pairs = rng.choice(collision.pair_count, int(rng.integers(1, collision.pair_count)), replace=False)
        subset = collision.pair_subset(pairs)
        assert sorted(subset.pairs.tolist()) == sorted(pairs.tolist())
        d, jac = collision.pair_distances_and_jacobians(q)
        ds, js = collision.subset_distances_and_jacobians(q, subset)
        np.testing.assert_allclose(ds, d[subset.pairs], rtol=0, atol=1e-12)
        np.testing.assert_allclose(js, jac[subset.pairs], rtol=0, atol=1e-12)
    empty = collision.subset_distances_and_jacobians(q, collision.pair_subset(np.zeros(0, dtype=int)))
    assert empty[0].shape == (0,) and empty[1].shape == (0, robot.nq)


def test_bad_subsets_are_refused(panda):
    collision = panda[2]
    for bad in (np.array([collision.pair_count]), np.array([-1]), np.array([0.5]), np.zeros((2, 2), dtype=int)):
        with pytest.raises(ConfigError, match="pair subset"):
            collision.pair_subset(bad)
    with pytest.raises(ConfigError, match="travel bound"):
        joint_travel_bound(np.zeros(2), np.ones(2), np.ones(2), 0, 0.01, TOL)


def _plans(rng, q0, v0, v_max, a_max, horizon, dt, count):
    """Random semi-implicit Euler plans within the speed and acceleration rows and the gap tolerance,
    bang-bang (at the box) or uniform, (count, horizon + 1, nq) configurations."""
    out = np.empty((count, horizon + 1, q0.size))
    for c in range(count):
        q, v = q0 + rng.uniform(-TOL, TOL, q0.size), v0.copy()
        out[c, 0] = q
        push = rng.choice([-1.0, 1.0], q0.size)
        for k in range(horizon):
            a = push * a_max if c % 2 == 0 else rng.uniform(-a_max, a_max)
            v = np.clip(v + dt * (a + TOL) * np.sign(a) + rng.uniform(-TOL, TOL, q0.size), -v_max - TOL, v_max + TOL)
            q = q + dt * v + rng.uniform(-TOL, TOL, q0.size)
            out[c, k + 1] = q
    return out


def test_dropped_pairs_never_come_within_the_threshold(panda):
    scenario, robot, collision = panda
    rng = np.random.default_rng(1)
    h, dt = scenario.task.planning_horizon, scenario.task.time_step
    a_max = np.maximum(np.abs(scenario.acceleration_lower), np.abs(scenario.acceleration_upper))
    broad = BroadPhase(collision, 0.03)
    dropped_any = 0
    for trial in range(12):
        q0 = np.array(scenario.initial_states.posture) + rng.uniform(-0.6, 0.6, robot.nq)
        v0 = rng.choice([-1.0, 1.0], robot.nq) * robot.v_max * (1.0 if trial % 3 == 0 else rng.uniform(0, 1))
        travel = joint_travel_bound(v0, robot.v_max, a_max, h, dt, TOL)
        broad.update(q0, travel)
        if broad.subset is None:
            continue
        dropped = np.setdiff1d(np.arange(collision.pair_count), broad.subset.pairs)
        dropped_any += dropped.size
        plans = _plans(rng, q0, v0, robot.v_max, a_max, h, dt, 6)
        assert np.all(np.abs(plans - q0) <= travel + 1e-12)
        d = collision.pair_distances_along(plans.reshape(-1, robot.nq)).reshape(len(plans) * (h + 1), -1)
        assert np.min(d[:, dropped]) > broad.threshold
        assert np.min(d[:, dropped]) >= broad.floor - 1e-12
    assert dropped_any > 0


def test_collision_residual_with_a_broad_phase_matches_finite_differences(panda):
    scenario, robot, collision = panda
    state = crocoddyl.StateMultibody(robot.model)
    q0 = np.array(scenario.initial_states.posture)
    for travel, padded in ((np.full(robot.nq, 0.05), True), (np.full(robot.nq, 0.2), False)):
        broad = BroadPhase(collision, 0.03)
        broad.update(q0, travel)
        residual = CollisionResidual(state, robot.nq, collision, scale=10.0, rows=8, broad_phase=broad)
        assert broad.subset is not None and (broad.subset.size < 8) == padded
        data = residual.createData(crocoddyl.DataCollectorMultibody(robot.model.createData()))
        x = np.concatenate([q0 + 0.01, np.zeros(robot.nq)])
        residual.calc(data, x)
        residual.calcDiff(data, x)
        rows = np.array(data.r)
        assert np.all(np.diff(rows) >= 0.0)
        kept = collision.subset_distances_and_jacobians(x[:robot.nq], broad.subset)[0]
        np.testing.assert_allclose(rows[:min(8, kept.size)], 10.0 * np.sort(kept)[:8])
        if padded:
            np.testing.assert_allclose(rows[kept.size:], 10.0 * broad.floor)
        rx = np.array(data.Rx)
        fd = np.zeros_like(rx)
        for i in range(2 * robot.nq):
            e = np.zeros(2 * robot.nq)
            e[i] = 1e-6
            residual.calc(data, x + e)
            up = np.array(data.r)
            residual.calc(data, x - e)
            fd[:, i] = (up - np.array(data.r)) / 2e-6
        np.testing.assert_allclose(rx, fd, atol=1e-5)


def test_builder_uses_the_broad_phase_only_with_more_pairs_than_rows(panda):
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.control.arm_problem import ArmGoalTask

    scenario = panda[0]
    task = ArmGoalTask(goal=scenario.task.goal)
    on = ArmProblemBuilder.from_scenario(scenario, panda[1], ArmMargins(broad_phase=True))
    models = on.build(task, 15, 0.01, None)
    on.prepare_step(models, np.concatenate([scenario.initial_states.posture, np.zeros(7)]), TOL)
    assert on.broad_phase is not None and on.broad_phase.version == 1
    off = ArmProblemBuilder.from_scenario(scenario, panda[1])
    off.build(task, 15, 0.01, None)
    assert off.broad_phase is None
    iiwa = ArmProblemBuilder.from_scenario(load_kuka_scenario(), margins=ArmMargins(broad_phase=True))
    iiwa.build(ArmGoalTask(goal=(0.5, 0.0, 0.5)), 15, 0.01, None)
    assert iiwa.broad_phase is None
