"""MuJoCo's import of the arm scenarios' URDFs against pinocchio's model: joints, masses, dynamics, contacts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")

from shipped_files import arm_file  # noqa: E402
from svmpc.errors import ConfigError  # noqa: E402
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere  # noqa: E402
from svmpc.scenarios.arm_scenario import load_arm_scenario  # noqa: E402
from svmpc.scenarios.arm_setup import build_arm, mesh_referee  # noqa: E402
from svmpc.simulation.mujoco_arm import CONTACT_GAP, MujocoArmSim, build_mujoco_arm  # noqa: E402
from svmpc.studies.arm_plants import MujocoArmPlant, check_plant  # noqa: E402
from svmpc.studies.arm_trial import ArmPlant, PlantError

ARMS = ["panda_table", "ur5_shelf", "kuka"]


def _scenario(name: str):
    return load_arm_scenario(arm_file(name))


def _mass_matrix(sim: MujocoArmSim) -> np.ndarray:
    import mujoco

    arm = sim.arm
    full = np.zeros((arm.model.nv, arm.model.nv))
    mujoco.mj_fullM(arm.model, sim.data, full)
    return full[np.ix_(arm.dof_index, arm.dof_index)]


@pytest.mark.parametrize("name", ARMS)
def test_model_has_the_arms_joints_masses_and_mass_matrix(name: str) -> None:
    scenario = _scenario(name)
    robot = build_arm(scenario)
    arm = build_mujoco_arm(scenario, robot)
    model = arm.model
    assert model.nq == model.nv == model.nu == robot.nq == len(arm.joint_names)
    assert sorted(model.joint(j).name for j in range(model.njnt)) == sorted(robot.joint_names)
    masses = [model.body_mass[model.jnt_bodyid[model.joint(n).id]] for n in robot.joint_names]
    assert masses == pytest.approx([robot.model.inertias[j].mass for j in range(1, robot.model.njoints)], abs=1e-12)
    assert not model.jnt_limited.any() and not model.dof_damping.any()  # svmpc's plant has neither
    assert model.opt.timestep == pytest.approx(scenario.task.time_step / scenario.task.plant_substeps)
    sim = MujocoArmSim(arm)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        sim.set_state(q, np.zeros(robot.nq))
        crba = pin.crba(robot.model, robot.data, q)
        assert _mass_matrix(sim) == pytest.approx(np.triu(crba) + np.triu(crba, 1).T, abs=1e-10)


def test_locked_joints_are_welded_at_their_values() -> None:
    """The Panda with joint 7 locked at 0.6 rad and the fingers (prismatic) at 0.03 m: MuJoCo's mass matrix
    of joints 1..6 is pinocchio's reduced model's (it depends on where the locked bodies sit)."""
    base = _scenario("panda_table")
    locked = {"panda_joint7": 0.6, "panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}
    joints = tuple(f"panda_joint{i}" for i in range(1, 7))
    scenario = replace(base, robot=replace(base.robot, joints=joints, locked=locked, end_effector="panda_link6",
                                           tool_offset=(0.0, 0.0, 0.0)))
    robot = build_arm(scenario)
    assert robot.nq == 6
    sim = MujocoArmSim(build_mujoco_arm(scenario, robot))
    q = np.array([0.3, -0.4, 0.2, -1.9, 0.5, 1.8])
    sim.set_state(q, np.zeros(6))
    crba = pin.crba(robot.model, robot.data, q)
    assert _mass_matrix(sim) == pytest.approx(np.triu(crba) + np.triu(crba, 1).T, abs=1e-10)
    unlocked = replace(scenario, robot=replace(scenario.robot, locked={**locked, "panda_joint7": 0.0}))
    other = MujocoArmSim(build_mujoco_arm(unlocked, build_arm(unlocked)))
    other.set_state(q, np.zeros(6))
    assert np.abs(_mass_matrix(other) - _mass_matrix(sim)).max() > 1e-6  # the lock's value matters


@pytest.mark.parametrize("name", ["panda_table", "kuka"])
def test_zero_torque_fall_matches_pinocchio_aba(name: str) -> None:
    """Gravity alone for 0.1 s from the scenario's posture at rest: MuJoCo's plant and svmpc's agree."""
    scenario = _scenario(name)
    robot = build_arm(scenario)
    ours, theirs = ArmPlant(scenario, robot), MujocoArmPlant(scenario, robot)
    q0 = np.array(scenario.initial_states.posture)
    a, b = (q0.copy(), np.zeros(robot.nq)), (q0.copy(), np.zeros(robot.nq))
    for _ in range(10):
        a = ours.step(*a, np.zeros(robot.nq))
        b = theirs.step(*b, np.zeros(robot.nq))
    assert np.abs(a[1]).max() > 0.05  # it did fall
    assert b[0] == pytest.approx(a[0], abs=1e-9) and b[1] == pytest.approx(a[1], abs=1e-8)
    assert theirs.contact_min_distance > 0.0 and not theirs.contact_entered


def test_plant_error_is_the_same_on_both_plants() -> None:
    """Friction torques and a seeded corner of +/-20 % link inertias (trial 3): the plants still agree."""
    scenario = _scenario("panda_table")
    robot = build_arm(scenario)
    error = PlantError(damping=0.5, coulomb=0.2, inertia=0.2)
    ours, theirs = ArmPlant(scenario, robot, error, trial=3), MujocoArmPlant(scenario, robot, error, trial=3)
    assert ours.scales == theirs.scales and len(set(ours.scales)) == 2
    q0, u = np.array(scenario.initial_states.posture), np.full(robot.nq, 0.5)
    a = b = (q0, np.array(scenario.initial_states.velocity))
    for _ in range(10):
        a, b = ours.step(*a, u), theirs.step(*b, u)
    nominal = ArmPlant(scenario, robot).step(q0, np.array(scenario.initial_states.velocity), u)
    assert np.abs(nominal[1] - ours.step(q0, np.array(scenario.initial_states.velocity), u)[1]).max() > 1e-4
    assert b[0] == pytest.approx(a[0], abs=1e-9) and b[1] == pytest.approx(a[1], abs=1e-8)


def test_contacts_see_a_penetrating_obstacle_and_not_a_clear_one() -> None:
    scenario = _scenario("panda_table")
    robot = build_arm(scenario)
    q = np.array(scenario.initial_states.posture)
    hand = robot.ee_position(q)

    def distance(obstacles) -> tuple[float, str]:
        placed = replace(scenario, obstacles=tuple(obstacles))
        sim = MujocoArmSim(build_mujoco_arm(placed, robot))
        sim.set_state(q, np.zeros(robot.nq))
        found, link, _ = sim.closest_contact()
        return found, link

    inside, link = distance([Sphere(tuple(hand), 0.05)])
    assert inside < 0.0 and link == "panda_link7"  # the hand (fused into link 7) is in the ball
    assert distance([Sphere((2.0, 2.0, 2.0), 0.1)])[0] == CONTACT_GAP  # nothing within the gap
    # every shape kind, near the arm but clear: MuJoCo's distance is the mesh referee's (Panda's meshes are convex)
    near = [HalfSpace((0.0, 0.0, 1.0), 0.12), OrientedBox((hand[0], hand[1], hand[2] - 0.05), (0.05, 0.05, 0.02)),
            Cylinder(tuple(hand + np.array([0.0, 0.15, 0.0])), (1.0, 0.0, 0.0), 0.05, 0.1),
            Capsule(tuple(hand + np.array([-0.1, -0.14, 0.0])), tuple(hand + np.array([0.1, -0.14, 0.0])), 0.04)]
    for shape in near:
        placed = replace(scenario, obstacles=(shape,))
        coal_distance = mesh_referee(placed, robot).min_distance(q)
        assert 0.0 < coal_distance < CONTACT_GAP, shape
        assert distance([shape])[0] == pytest.approx(coal_distance, abs=2e-3), shape


def test_bad_plant_name_is_one_line() -> None:
    with pytest.raises(ConfigError, match="plant must be one of svmpc, mujoco, got 'bogus'"):
        check_plant("bogus")


def test_movers_follow_their_positions_and_contacts_are_kept_apart() -> None:
    scenario = _scenario("panda_people")
    robot = build_arm(scenario)
    q = np.array(scenario.initial_states.posture)
    hand = robot.ee_position(q)
    arm = build_mujoco_arm(scenario, robot)
    assert len(arm.mover_geoms) == 1 and "1 movers" in arm.describe()
    sim = MujocoArmSim(arm)
    sim.move_movers(np.array([hand]))  # the person's capsule through the hand
    sim.set_state(q, np.zeros(robot.nq))
    assert sim.mover_contact_distance() < 0.0
    assert sim.contact_distance() > 0.0  # the table's obstacles are another verdict
    mover = int(arm.mover_geoms[0])  # measured, never in contact: the person's push is in neither plant
    assert all(mover not in (int(c.geom1), int(c.geom2)) for c in sim.data.contact[: sim.data.ncon])
    far = hand + np.array([3.0, 0.0, 0.0])
    sim.step(np.zeros(robot.nq), np.array([far]))  # moved away at the step's end: the contacts are the new ones
    assert sim.mover_contact_distance() == CONTACT_GAP
