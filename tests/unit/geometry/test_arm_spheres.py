"""Whole-arm sphere model: Jacobians vs finite differences and pinocchio, speed bounds, default fit coverage."""

import numpy as np
import pinocchio as pin
import pytest

from svmpc.errors import ConfigError, StateError
from svmpc.geometry.arm_spheres import CollisionSphere, SphereModel, default_spheres
from svmpc.geometry.collision_meshes import collision_surfaces
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.systems.robot_descriptions import load_collision_model, load_urdf_model, robot_description

from derivative_checks import numeric_jacobian


def _arm(name, lock_tools=True):
    description = robot_description(name)
    full = load_urdf_model(description)
    geometry = load_collision_model(description, full)
    if not (lock_tools and description.tool_joints):
        return full, geometry
    locked = [full.getJointId(j) for j in description.tool_joints]
    return pin.buildReducedModel(full, geometry, locked, pin.neutral(full))


@pytest.fixture(scope="module")
def panda():
    model, geometry = _arm("panda")
    return model, geometry, default_spheres(model, geometry)


@pytest.fixture(scope="module")
def ur5():
    model, geometry = _arm("ur5")
    return model, geometry, default_spheres(model, geometry)


def _random_q(model, rng, count):
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(count, model.nq))


def test_jacobians_match_finite_differences_and_pinocchio_frames(panda):
    model, _, spheres = panda
    sm = SphereModel(model, spheres)
    # pinocchio's own Jacobian of a frame placed at each sphere centre
    probe = model.copy()
    frame_ids = []
    for k, s in enumerate(spheres):
        link = probe.frames[probe.getFrameId(s.link)]
        placement = link.placement * pin.SE3(np.eye(3), np.array(s.center))
        frame_ids.append(probe.addFrame(pin.Frame(f"probe{k}", link.parentJoint, placement, pin.FrameType.OP_FRAME)))
    data = probe.createData()
    rng = np.random.default_rng(0)
    for q in _random_q(model, rng, 4):
        centers, jac = sm.centers_and_jacobians(q)
        assert centers.shape == (len(spheres), 3) and jac.shape == (len(spheres), 3, model.nv)
        assert np.allclose(centers, sm.centers(q), atol=1e-14)
        pin.computeJointJacobians(probe, data, q)
        pin.updateFramePlacements(probe, data)
        for k, fid in enumerate(frame_ids):
            reference = pin.getFrameJacobian(probe, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            assert np.allclose(jac[k], reference, atol=1e-12)
            assert np.allclose(centers[k], data.oMf[fid].translation, atol=1e-12)
        fd = numeric_jacobian(sm.centers, q, step=1e-6)
        assert np.abs(fd - jac).max() < 1e-8


def test_reach_radii_bound_sphere_speeds(panda, ur5):
    rng = np.random.default_rng(1)
    for model, _, spheres in (panda, ur5):
        sm = SphereModel(model, spheres)
        rho = sm.reach_radii()
        assert rho.shape == (len(spheres), model.nv) and np.all(rho >= 0)
        for q in _random_q(model, rng, 30):
            _, jac = sm.centers_and_jacobians(q)
            v = rng.normal(size=(20, model.nv))
            speeds = np.linalg.norm(np.einsum("sin,kn->ksi", jac, v), axis=2)
            assert np.all(speeds <= np.abs(v) @ rho.T + 1e-12)
            assert np.all(jac[np.broadcast_to(rho[:, None, :] == 0.0, jac.shape)] == 0.0)


def test_reach_radii_reproduce_the_iiwa_end_effector_bound():
    from dataclasses import replace

    from svmpc.scenarios.shipped import load_shipped

    spec = load_shipped("kuka-paper").robot  # the paper's iiwa: A7 locked, the end effector lbr_iiwa_link_7
    assert spec.end_effector == "lbr_iiwa_link_7"
    for offset in ((0.0, 0.0, 0.0), (0.0, 0.05, 0.126)):
        arm = FixedBaseArm(replace(spec, tool_offset=offset))
        assert arm.nq == 6
        sm = SphereModel(arm.model, [CollisionSphere(spec.end_effector, offset, 0.0)])
        assert np.allclose(sm.reach_radii()[0], arm.reach_radii, atol=1e-15)
        q = np.linspace(-1.0, 1.0, 6)
        centers, jac = sm.centers_and_jacobians(q)
        position, reference = arm.ee_position_jacobian(q)
        assert np.allclose(centers[0], position, atol=1e-14) and np.allclose(jac[0], reference, atol=1e-12)


def test_prismatic_joints_count_at_unit_rate():
    model, _ = _arm("panda", lock_tools=False)
    sm = SphereModel(model, [CollisionSphere("panda_leftfinger", (0.0, 0.0, 0.05), 0.01)])
    rho = sm.reach_radii()[0]
    finger = model.joints[model.getJointId("panda_finger_joint1")].idx_v
    assert rho[finger] == 1.0 and rho[finger + 1] == 0.0
    rng = np.random.default_rng(2)
    for q in _random_q(model, rng, 50):
        _, jac = sm.centers_and_jacobians(q)
        v = rng.normal(size=model.nv)
        assert np.linalg.norm(jac[0] @ v) <= rho @ np.abs(v) + 1e-12


def test_bad_spheres_and_states_are_one_line_errors(panda):
    model = panda[0]
    with pytest.raises(ConfigError, match="'panda_link99'"):
        SphereModel(model, [CollisionSphere("panda_link99", (0, 0, 0), 0.1)])
    with pytest.raises(ConfigError, match="radius"):
        CollisionSphere("panda_link1", (0, 0, 0), -0.1)
    with pytest.raises(ConfigError, match="center"):
        CollisionSphere("panda_link1", (0, 0), 0.1)
    with pytest.raises(ConfigError, match="at least one"):
        SphereModel(model, [])
    sm = SphereModel(model, [CollisionSphere("panda_link7", (0, 0, 0.1), 0.0)])
    for bad in (np.zeros(3), np.full(model.nq, np.nan)):
        with pytest.raises(StateError):
            sm.centers(bad)


def test_reduced_model_keeps_link_names():
    full, _ = _arm("panda", lock_tools=False)
    reduced, _ = _arm("panda")
    sphere = [CollisionSphere("panda_link6", (0.05, 0.0, 0.02), 0.05), CollisionSphere("panda_hand", (0, 0, 0.05), 0)]
    q = np.linspace(-1.0, 1.0, 7)
    assert np.allclose(SphereModel(reduced, sphere).centers(q),
                       SphereModel(full, sphere).centers(np.concatenate([q, [0.0, 0.0]])), atol=1e-14)


@pytest.mark.parametrize("arm", ["panda", "ur5"])
def test_default_spheres_cover_every_collision_vertex(arm, request):
    model, geometry, spheres = request.getfixturevalue(arm)
    moving = {model.frames[o.parentFrame].name for o in geometry.geometryObjects
              if model.frames[o.parentFrame].parentJoint != 0}
    assert {s.link for s in spheres} == moving
    for surface in collision_surfaces(model, geometry):
        if surface.link not in moving:
            continue
        mine = [s for s in spheres if s.link == surface.link]
        centers, radii = np.array([s.center for s in mine]), np.array([s.radius for s in mine])
        for cloud in (surface.vertices, surface.points):
            gap = (np.linalg.norm(cloud[:, None] - centers[None], axis=2) - radii).min(axis=1)
            assert gap.max() <= 1e-12, (surface.object_name, gap.max())
    if arm == "panda":
        assert len(spheres) >= 20


def test_max_spheres_caps_the_total(panda):
    model, geometry, spheres = panda
    assert all(s.link != "panda_link0" for s in spheres)
    capped = default_spheres(model, geometry, max_spheres=25, include_fixed_links=True)
    assert len(capped) <= 25 < len(spheres)
    assert any(s.link == "panda_link0" for s in capped)
    with pytest.raises(ConfigError, match="below the number of collision objects"):
        default_spheres(model, geometry, max_spheres=3)
