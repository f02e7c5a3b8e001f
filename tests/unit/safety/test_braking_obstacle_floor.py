"""The obstacle floors: below every sphere-obstacle distance, and the braking value that skips the obstacle
samples above them keeps its value and gradient exactly, in Python and in the compiled row."""

from __future__ import annotations

import crocoddyl
import numpy as np
import pytest

from svmpc.control import native_build
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm

from shipped_files import arm_file

FILES = ("panda_table", "panda_self", "ur5_shelf", "kuka")


@pytest.fixture(scope="module", params=FILES)
def arm(request):
    scenario = load_arm_scenario(arm_file(request.param))
    robot = build_arm(scenario)
    return scenario, robot, BrakingValueFunction.from_scenario(scenario, robot)


def _states(robot, count, seed):
    """Within the joint ranges, at 0.5x, 3x and 20x the speed limits in turn (a solver's trial iterates)."""
    rng = np.random.default_rng(seed)
    for i in range(count):
        scale = (0.5, 3.0, 20.0)[i % 3]
        yield np.concatenate([rng.uniform(robot.q_lower, robot.q_upper), rng.uniform(-scale, scale, robot.nq) * robot.v_max])


def test_every_pair_distance_is_above_its_spheres_floor(arm):
    scenario, robot, value = arm
    floors = arm_collision(scenario, robot).obstacle_floors()
    assert floors.shape == (value.collision.spheres.size,)
    assert np.all(np.isfinite(floors))  # revolute arms among boxes, spheres, cylinders and planes: all bounded
    rng = np.random.default_rng(0)
    for _ in range(500):  # any configuration, past the joint ranges too (a braking path of a diverged iterate)
        q = rng.uniform(-2 * np.pi, 2 * np.pi, robot.nq)
        assert np.all(value.collision.pair_distances(q).min(axis=1) >= floors - 1e-12)


def test_skipping_the_obstacle_samples_keeps_the_value_and_gradient(arm):
    _, robot, value = arm
    always = BrakingValueFunction.from_scenario(*arm[:2])
    always.obstacle_floors = np.full_like(always.obstacle_floors, -np.inf)  # never skip
    for x in _states(robot, 60, seed=1):
        a, ga = value.value_and_gradient(x)
        b, gb = always.value_and_gradient(x)
        assert a == b and np.array_equal(ga, gb)


def test_a_diverged_iterate_samples_no_obstacle(arm, monkeypatch):
    _, robot, value = arm
    x = np.concatenate([0.5 * (robot.q_lower + robot.q_upper), 20.0 * robot.v_max])
    calls = []
    monkeypatch.setattr(type(value.collision), "pair_distances_along",
                        lambda self, qs: calls.append(len(qs)) or np.zeros((len(qs), self._m, self._k)))
    v = value.value(x)
    assert not calls and v <= float(np.min(robot.v_max - 20.0 * robot.v_max)) + 1e-9  # the speed term (or a stop)


def test_compiled_row_skips_alike(arm):
    try:
        native_build.arm_rows_module()
    except native_build.NativeBuildError as exc:
        pytest.skip(f"compiled arm rows not buildable here: {exc}")
    from svmpc.control.native_arm_rows import ArmRowFactory

    _, robot, value = arm
    factory = ArmRowFactory(value.collision)
    row = factory.value_row(crocoddyl.StateMultibody(robot.model), robot.nq, value, 1.0)
    for x in _states(robot, 45, seed=2):
        r, rx, _ = factory.module.evaluate_residual(row, x, np.zeros(robot.nq))
        v, g = value.value_and_gradient(x)
        assert float(np.atleast_1d(r)[0]) == pytest.approx(v, abs=1e-12)
        np.testing.assert_allclose(np.reshape(rx, -1), g, rtol=0, atol=1e-10)


def test_a_prismatic_chain_has_no_plane_floor():
    from svmpc.geometry.arm_collision import ArmCollision
    from svmpc.geometry.solid_shapes import HalfSpace, Sphere

    class Prismatic:  # a sphere model whose chain slides: its reach ball is unbounded
        size = 2
        mask = np.ones((2, 1))

        def radii(self):
            return np.array([0.05, 0.05])

        def reach_balls(self):
            return np.zeros((2, 3)), np.array([np.inf, 0.5])

    floors = ArmCollision(Prismatic(), [HalfSpace((0.0, 0.0, 1.0), -0.1), Sphere((1.0, 0.0, 0.0), 0.2)]).obstacle_floors()
    assert floors[0] == -np.inf and floors[1] == pytest.approx(min(0.1 - 0.5, -0.2) - 0.05)
