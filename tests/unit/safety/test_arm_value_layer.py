"""The JAX value layer for any arm: FK of every sphere, obstacle distances, V_b equal to numpy; records by hash."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
from shipped_files import REPO_ROOT
import numpy as np
import pinocchio as pin
import pytest

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.errors import ArtifactError, ConfigError
from svmpc.geometry.jax_shapes import obstacle_distances, signed_distance
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere, rotation_from_rpy
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem, braking_value, failure_value
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.systems.jax_kinematics import ArmKinematics, ee_position, point_positions, sphere_centers

REPO = REPO_ROOT
ARMS = {"iiwa": shipped_scenario_path("kuka_paper.toml"), "panda": REPO / "examples/arms/panda_table.toml",
        "ur5": REPO / "examples/arms/ur5_shelf.toml"}


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request):
    scenario = load_arm_scenario(ARMS[request.param])
    robot = build_arm(scenario)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    lo, hi = spec.state_box()
    states = np.random.default_rng(11).uniform(lo, hi, size=(10, 2 * robot.nq))
    states[:, robot.nq:] *= 0.3  # braking paths of a few tenths of a second
    return scenario, robot, braking, spec, states


def test_fk_of_the_end_effector_and_every_sphere_matches_pinocchio(arm) -> None:
    _, robot, braking, spec, states = arm
    q = jnp.asarray(states[:, :robot.nq])
    centres = np.asarray(jax.jit(jax.vmap(lambda c: sphere_centers(spec.kinematics, c)))(q))
    ee = np.asarray(jax.jit(jax.vmap(lambda c: ee_position(spec.kinematics, c)))(q))
    for k, x in enumerate(states):
        assert np.max(np.abs(centres[k] - braking.collision.spheres.centers(x[:robot.nq]))) < 1e-5
        assert np.max(np.abs(ee[k] - robot.ee_position(x[:robot.nq]))) < 1e-5
    assert spec.nq == robot.nq and ArmValueProblem(spec).state_dim == 2 * robot.nq


def test_jax_braking_value_equals_numpy(arm) -> None:
    _, robot, braking, spec, states = arm
    got = np.asarray(jax.jit(jax.vmap(lambda x: braking_value(spec, x)))(jnp.asarray(states, jnp.float32)))
    expected = np.array([braking.value(x) for x in states])
    assert np.max(np.abs(got - expected)) < 1e-4


def test_sphere_jacobian_matches_pinocchio() -> None:
    scenario = load_arm_scenario(ARMS["ur5"])
    robot = build_arm(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    spheres = BrakingValueFunction.from_scenario(scenario, robot).collision.spheres
    q = np.random.default_rng(2).uniform(robot.q_lower, robot.q_upper)
    jac = np.asarray(jax.jit(jax.jacfwd(lambda c: sphere_centers(spec.kinematics, c)))(jnp.asarray(q)))
    _, expected = spheres.centers_and_jacobians(q)
    assert np.max(np.abs(jac - expected)) < 1e-5


def test_unaligned_and_prismatic_joints_match_pinocchio() -> None:
    model = pin.Model()
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.1, 0.0, 0.3]))
    j1 = model.addJoint(0, pin.JointModelRevoluteUnaligned(0.0, 0.6, 0.8), placement, "r")
    j2 = model.addJoint(j1, pin.JointModelPrismaticUnaligned(0.48, 0.0, 0.64), placement, "p")
    j3 = model.addJoint(j2, pin.JointModelPX(), placement, "px")
    j4 = model.addJoint(j3, pin.JointModelRY(), placement, "ry")
    data = model.createData()
    offset = np.array([0.05, -0.02, 0.1])
    kin = ArmKinematics.from_model(model, [(j, offset) for j in (0, j1, j2, j3, j4)])
    for q in np.random.default_rng(5).uniform(-1.5, 1.5, size=(6, 4)):
        pin.forwardKinematics(model, data, q)
        expected = np.array([data.oMi[j].act(offset) for j in (0, j1, j2, j3, j4)])
        assert np.max(np.abs(np.asarray(point_positions(kin, jnp.asarray(q))) - expected)) < 1e-5
    with pytest.raises(ConfigError, match="point on joint 9"):
        ArmKinematics.from_model(model, [(9, offset)])


SHAPES = [
    Sphere((0.1, 0.2, 0.3), 0.25),
    OrientedBox((0.0, 0.1, 0.2), (0.3, 0.1, 0.2), rotation_from_rpy(0.4, -0.3, 1.1)),
    Capsule((0.0, 0.0, 0.0), (0.3, -0.2, 0.5), 0.1),
    Cylinder((0.1, 0.0, 0.2), (0.0, 0.6, 0.8), 0.15, 0.3),
    Cylinder.vertical((0.52, 0.0), 0.15, 0.0, 1.0),
    HalfSpace((0.0, 0.3, 1.0), 0.2),
]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_jax_signed_distance_equals_numpy_with_finite_gradients(shape) -> None:
    points = np.random.default_rng(7).uniform(-1.0, 1.2, size=(500, 3))
    got = np.asarray(jax.jit(jax.vmap(lambda p: signed_distance(shape, p)))(jnp.asarray(points)))
    assert np.max(np.abs(got - shape.signed_distance(points))) < 2e-6
    grads = np.asarray(jax.jit(jax.vmap(jax.grad(lambda p: signed_distance(shape, p))))(jnp.asarray(points)))
    assert np.all(np.isfinite(grads))
    centre = jnp.asarray(getattr(shape, "center", (0.0, 0.0, 0.0)))
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda p: signed_distance(shape, p))(centre))))


def test_obstacle_distances_take_the_nearest_and_none_is_inf() -> None:
    points = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, size=(20, 3)))
    both = np.asarray(obstacle_distances(tuple(SHAPES[:2]), points))
    assert np.allclose(both, np.minimum(SHAPES[0].signed_distance(np.asarray(points)),
                                        SHAPES[1].signed_distance(np.asarray(points))), atol=1e-6)
    assert np.all(np.isinf(np.asarray(obstacle_distances((), points))))


def test_failure_value_is_the_nearest_pair_distance(arm) -> None:
    _, robot, braking, spec, states = arm
    got = np.asarray(jax.jit(jax.vmap(lambda x: failure_value(spec, x)))(jnp.asarray(states)))
    for x, value in zip(states, got):
        q, v = x[:robot.nq], x[robot.nq:]
        pairs = braking.collision.pair_distances_along(q[None]).min()
        expected = min(float(pairs), float(np.min(q - robot.q_lower)), float(np.min(robot.q_upper - q)),
                       float(np.min(robot.v_max - np.abs(v))))
        assert value == pytest.approx(expected, abs=1e-6)


# -- records: the shipped ones for kuka.toml, a named folder otherwise --------------------------------


def test_shipped_records_load_for_kuka_toml() -> None:
    from svmpc.studies.arm_values import make_value_function

    scenario = load_arm_scenario(ARMS["iiwa"])
    robot = build_arm(scenario)
    extended = make_value_function("extended", scenario, robot)
    assert extended.level == pytest.approx(0.0113, abs=5e-5) and extended.state_dim == 12
    learned = make_value_function("learned", scenario, robot)
    assert math.isinf(learned.delta) and learned.state_dim == 12


def test_value_names_and_missing_or_foreign_records(tmp_path) -> None:
    from svmpc.safety.braking_extension import RECORD_PATH
    from svmpc.studies.arm_values import make_value_function, split_value_name

    assert split_value_name("learned:runs/x") == ("learned", Path("runs/x"))
    with pytest.raises(ConfigError, match="takes no record folder"):
        split_value_name("braking:runs/x")
    with pytest.raises(ConfigError, match="empty record folder"):
        split_value_name("extended:")
    scenario = load_arm_scenario(ARMS["ur5"])
    robot = build_arm(scenario)
    with pytest.raises(ArtifactError, match="no verified extension shipped for scenario 'ur5-shelf'"):
        make_value_function("extended", scenario, robot)
    with pytest.raises(ArtifactError, match="no braking-extension verification"):
        make_value_function(f"extended:{tmp_path}", scenario, robot)
    shutil.copy(RECORD_PATH, tmp_path / "extension.json")  # the iiwa's record: another safety hash
    with pytest.raises(ArtifactError, match="another scenario"):
        make_value_function(f"extended:{tmp_path}", scenario, robot)
    kuka = load_arm_scenario(ARMS["iiwa"])
    wider = dataclasses.replace(kuka, obstacles=(Cylinder.vertical((0.52, 0.0), 0.2, 0.0, 1.0),))
    with pytest.raises(ArtifactError, match="no learned value shipped"):
        make_value_function("learned", wider, build_arm(wider))


def test_shipped_records_carry_the_kuka_toml_hash() -> None:
    from svmpc.safety.braking_extension import RECORD_PATH
    from svmpc.safety.learned.checkpoint import default_checkpoint_path

    expected = load_arm_scenario(ARMS["iiwa"]).safety_hash()
    for path in (RECORD_PATH, default_checkpoint_path() / "manifest.json",
                 default_checkpoint_path() / "verification.json"):
        assert json.loads(path.read_text())["safety_hash"] == expected
