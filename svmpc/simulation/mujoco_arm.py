"""An arm scenario in MuJoCo: the scenario's URDF compiled by MuJoCo, torque-driven, among its obstacles.

:func:`build_mujoco_arm` gives MuJoCo's own import of the URDF that the scenario's
arm model (:func:`~svmpc.scenarios.arm_setup.build_arm`) reads, so the two
plants share a file, not a parser:

- **The URDF**: read once, bounded and checked (:mod:`svmpc.systems.urdf_files`);
  the ``<visual>`` tags dropped (MuJoCo reads STL and OBJ, not the DAE files of
  the visuals), every collision mesh resolved as pinocchio resolves it and handed
  to MuJoCo in memory under a unique name (MuJoCo strips a mesh's folders), so
  nothing is read outside the robot's package and nothing is downloaded.
- **Joints**: the scenario's controlled joints keep MuJoCo joints; every other
  movable joint is locked at its value (the scenario's ``locked`` table, 0 when
  not listed) by folding its motion into its body's frame and deleting it, as
  pinocchio's ``buildReducedModel`` does.  The URDF's ``<dynamics>`` damping and
  friction and its joint ranges are dropped: svmpc's plant has neither (its ABA
  has no damping; a joint leaving its range is a verdict of the study, not a hard
  stop), so the two plants integrate the same equations.
- **Inertias**: the URDF's (MuJoCo never infers one from the geometry here:
  ``inertiafromgeom`` false), the bodies welded together by fixed or locked
  joints fused as pinocchio fuses them.
- **Torque control**: one ``motor`` actuator per controlled joint (gear 1), with
  no control or force range: the MPC's torque rows bound the torques (the URDF's
  effort limits or the scenario's), and the plant applies what it is given, as
  svmpc's plant does.
- **Time step**: the task's ``time_step / plant_substeps`` (1 ms for the shipped
  scenarios) with MuJoCo's semi-implicit Euler integrator, the scheme and step
  of svmpc's plant: free of contact the two plants differ only by round-off.
- **Obstacles**: each scenario obstacle (:mod:`svmpc.geometry.solid_shapes`) a
  geom of the world body (plane, box, sphere, capsule, cylinder).
- **Movers** (``[[movers]]``): each a capsule or sphere geom on a mocap body that
  :meth:`MujocoArmSim.step` moves to the mover's position at the end of every step.
  They take part in no contact (``conaffinity`` 2, a bit no link geom has): a person who
  walks into the arm would push it, and that push is in neither plant, so the
  two plants move the arm alike.  MuJoCo's own collision functions measure the
  robot-mover distance (``mj_geomDistance`` for every link geom, meshes as their
  convex hulls) at the same substeps as svmpc's judge.
- **Contacts**: only between the moving links' collision geoms and the
  obstacles (robot-robot pairs are filtered out by ``contype``/``conaffinity``;
  so are geoms of links welded to the world, which the mesh referee skips too).
  Every moving link's geom has ``margin`` 0 and a ``gap`` of
  :data:`CONTACT_GAP` (MuJoCo sums the two geoms' values; the obstacles' are 0):
  MuJoCo reports every pair closer than the gap with its signed distance
  (negative: penetrating) but pushes only on penetration, so contact forces act
  as on a real arm that hits something, and a clear arm moves exactly as without
  contacts.  These are the margin and gap semantics of MuJoCo 3.9 and later
  (before 3.9 a margin was the detection distance and forces began at margin -
  gap): one reason the version is pinned.  MuJoCo collides a mesh as its convex hull (its own
  documented behaviour), so its contacts can come before the triangle meshes'
  (the mesh referee's) do.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, replace
from xml.etree import ElementTree

import numpy as np

from svmpc.errors import ConfigError
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, SolidShape, Sphere
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.systems.urdf_files import UrdfText, package_roots, read_urdf

CONTACT_GAP = 0.05  # m: robot-obstacle pairs closer than this are reported with their signed distance
_DROPPED_TAGS = ("gazebo", "transmission")  # ROS-only tags of some URDFs: not MuJoCo's business


def _mujoco():  # type: ignore[no-untyped-def]
    try:
        import mujoco
    except ImportError:
        raise ConfigError("the MuJoCo plant needs the 'mujoco' package (pip install mujoco==4.2.0)") from None
    return mujoco


def mujoco_version() -> str:
    """The installed MuJoCo's version (ConfigError when it is not installed)."""
    return str(_mujoco().__version__)


def _urdf_for_mujoco(urdf: UrdfText, package_dirs: tuple[str, ...]) -> tuple[str, dict[str, bytes]]:
    """The URDF's text without visuals, its collision meshes renamed to in-memory assets, and the assets."""
    files = urdf.check_meshes("collision", package_roots(urdf.path, package_dirs))
    root = ElementTree.fromstring(urdf.text)  # already parsed once by read_urdf (entities refused there)
    assets: dict[str, bytes] = {}
    index = 0
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        for collision in link.findall("collision"):
            for mesh in collision.findall("geometry/mesh"):
                resolved = files[index]
                extension = os.path.splitext(resolved)[1].lower()
                if extension not in (".stl", ".obj"):
                    raise ConfigError(f"the MuJoCo plant cannot load {urdf.name}'s collision mesh "
                                      f"{os.path.basename(resolved)} of link '{link.get('name')}': MuJoCo reads "
                                      "STL and OBJ meshes")
                name = f"mesh{index}{extension}"
                with open(resolved, "rb") as handle:
                    assets[name] = handle.read()
                mesh.set("filename", name)
                index += 1
    for tag in _DROPPED_TAGS:
        for element in root.findall(tag):
            root.remove(element)
    return ElementTree.tostring(root, encoding="unicode"), assets


def _axis_angle_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[math.cos(0.5 * angle)], math.sin(0.5 * angle) * axis])


def _lock_joint(mujoco, spec, joint, value: float) -> None:  # type: ignore[no-untyped-def]
    """Weld ``joint`` at ``value``: its body's frame moves by the joint's motion, then the joint goes."""
    body = joint.parent
    axis, at = np.array(joint.axis, dtype=float), np.array(joint.pos, dtype=float)
    quat = np.array(body.quat, dtype=float)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, quat / np.linalg.norm(quat))
    rotation = rotation.reshape(3, 3)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = _axis_angle_quat(axis, value)
        turned = np.zeros(9)
        mujoco.mju_quat2Mat(turned, turn)
        body.pos = np.array(body.pos, dtype=float) + rotation @ (at - turned.reshape(3, 3) @ at)
        product = np.zeros(4)
        mujoco.mju_mulQuat(product, quat, turn)
        body.quat = product
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = np.array(body.pos, dtype=float) + rotation @ (value * axis / np.linalg.norm(axis))
    else:
        raise ConfigError(f"the MuJoCo plant can lock hinge and slide joints only, not '{joint.name}'")
    spec.delete(joint)


def _moves(spec, body) -> bool:  # type: ignore[no-untyped-def]
    """Whether ``body`` has a joint between it and the world (its geoms move with the arm)."""
    while body is not None and body.name != spec.worldbody.name:
        if len(body.joints):
            return True
        body = body.parent
    return False


def _obstacle_geom(mujoco, body, shape: SolidShape, name: str):  # type: ignore[no-untyped-def]
    """``shape`` as a geom of ``body`` (the world, or a mover's mocap body); the geom."""
    geom = body.add_geom()
    geom.name = name
    geom.contype, geom.conaffinity, geom.margin, geom.gap = 0, 1, 0.0, 0.0  # collides with the robot's geoms only
    quat = np.zeros(4)
    if isinstance(shape, Sphere):
        geom.type, geom.size, geom.pos = mujoco.mjtGeom.mjGEOM_SPHERE, [shape.radius, 0, 0], shape.center
        return geom
    if isinstance(shape, OrientedBox):
        mujoco.mju_mat2Quat(quat, np.array(shape.rotation, dtype=float).reshape(-1))
        geom.type, geom.size, geom.pos, geom.quat = mujoco.mjtGeom.mjGEOM_BOX, shape.half_extents, shape.center, quat
        return geom
    if isinstance(shape, Cylinder):
        axis = np.array(shape.axis)
        mujoco.mju_quatZ2Vec(quat, axis)
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_CYLINDER, [shape.radius, shape.half_length, 0]
        geom.pos, geom.quat = shape.center, quat
        return geom
    if isinstance(shape, Capsule):
        start, end = np.array(shape.start), np.array(shape.end)
        mujoco.mju_quatZ2Vec(quat, end - start)
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.size = [shape.radius, 0.5 * float(np.linalg.norm(end - start)), 0]
        geom.pos, geom.quat = 0.5 * (start + end), quat
        return geom
    if isinstance(shape, HalfSpace):  # MuJoCo's plane: the half-space below its local xy plane, normal +z
        normal = np.array(shape.normal)
        mujoco.mju_quatZ2Vec(quat, normal)
        geom.type, geom.size = mujoco.mjtGeom.mjGEOM_PLANE, [0, 0, 1]
        geom.pos, geom.quat = shape.offset * normal, quat
        return geom
    raise ConfigError(f"the MuJoCo plant has no geom for a {type(shape).__name__} obstacle")


@dataclass(frozen=True)
class MujocoArm:
    """A compiled MuJoCo model of a scenario's arm and obstacles, with the map to svmpc's joint order.

    ``qpos_index[i]`` / ``dof_index[i]`` are the MuJoCo addresses of svmpc's joint i (the arm model's
    order), ``actuator_index[i]`` its motor; ``robot_geoms`` / ``obstacle_geoms`` are the geom ids
    whose contacts are judged.  The model is shared (read-only) by every :class:`MujocoArmSim`."""

    model: object  # mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_index: np.ndarray
    dof_index: np.ndarray
    actuator_index: np.ndarray
    body_index: np.ndarray  # the MuJoCo body that svmpc's joint i moves (its link, with the links fused to it)
    robot_geoms: np.ndarray
    obstacle_geoms: np.ndarray
    mover_geoms: np.ndarray  # one geom per scenario mover, on the mocap body mover_mocap[i]
    mover_mocap: np.ndarray
    robot_geom_links: tuple[str, ...]  # the body (link) of each robot geom
    timestep: float
    version: str

    def with_link_scales(self, scales: tuple[float, ...] | list[float]) -> "MujocoArm":
        """A copy whose link i (svmpc's joint order) has its mass and rotational inertia times ``scales[i]``
        (:func:`~svmpc.simulation.inertia_error.scaled_links` on pinocchio's side)."""
        factors = np.asarray(scales, dtype=float)
        if factors.shape != self.body_index.shape:
            raise ConfigError(f"link scales: expected {len(self.body_index)}, got {factors.size}")
        mujoco = _mujoco()
        model = copy.copy(self.model)
        model.body_mass[self.body_index] *= factors
        model.body_inertia[self.body_index] *= factors[:, None]
        mujoco.mj_setConst(model, mujoco.MjData(model))  # the constants that depend on the masses
        return replace(self, model=model)

    def describe(self) -> str:
        """One line: what this plant is."""
        return (f"MuJoCo {self.version}, semi-implicit Euler at {1e3 * self.timestep:g} ms, torque motors on "
                f"{len(self.joint_names)} joints, contacts between {len(self.robot_geoms)} link geoms and "
                f"{len(self.obstacle_geoms)} obstacles"
                + (f" and {len(self.mover_geoms)} movers" if len(self.mover_geoms) else ""))


def build_mujoco_arm(scenario: ArmScenario, robot: FixedBaseArm) -> MujocoArm:
    """The MuJoCo model of ``scenario`` (see the module docstring) for the arm model ``robot``."""
    mujoco = _mujoco()
    arm = scenario.robot
    urdf = read_urdf(arm.urdf_path)
    text, assets = _urdf_for_mujoco(urdf, tuple(arm.package_dirs))
    try:
        spec = mujoco.MjSpec.from_string(text, assets=assets)
    except ValueError as exc:
        raise ConfigError(f"MuJoCo cannot import {urdf.name}: {str(exc).strip().splitlines()[0]}") from None
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.fusestatic = True
    controlled = set(robot.joint_names)
    for joint in list(spec.joints):
        if joint.name not in controlled:
            value = float(arm.locked.get(joint.name, 0.0))
            _lock_joint(mujoco, spec, joint, value)
            continue
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.damping = np.zeros_like(np.asarray(joint.damping, dtype=float))  # three coefficients here
        joint.stiffness = np.zeros_like(np.asarray(joint.stiffness, dtype=float))
        joint.frictionloss, joint.armature = 0.0, 0.0
    for equality in list(spec.equalities):  # a URDF <mimic> of a locked joint: nothing left to couple
        spec.delete(equality)
    for name in robot.joint_names:
        actuator = spec.add_actuator()
        actuator.name, actuator.target = f"motor_{name}", name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.set_to_motor()
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for geom in spec.geoms:  # before the obstacles: every geom here is the robot's (a base geom, which
        # collides with nothing, is dropped by the URDF importer's discardvisual; its body keeps its inertia)
        moving = _moves(spec, geom.parent)
        geom.contype, geom.conaffinity = int(moving), 0  # robot-robot pairs never collide
        geom.margin, geom.gap = 0.0, CONTACT_GAP if moving else 0.0  # detected within the gap, pushed on contact
    for index, shape in enumerate(scenario.obstacles):
        _obstacle_geom(mujoco, spec.worldbody, shape, f"obstacle_{index}")
    for index, mover in enumerate(scenario.movers):  # its shape about its position, on a body svmpc moves
        body = spec.worldbody.add_body()
        body.name, body.mocap, body.pos = f"mover_{index}", True, mover.for_trial(0).position_at(0.0)
        geom = _obstacle_geom(mujoco, body, mover.shape_at(np.zeros(3)), f"mover_{index}")
        # measured (mover_contact_distance), never in contact: no link geom has contype bit 2
        geom.conaffinity = 2  # (0 and 0 would read as a visual geom, which the compiler discards)
    timestep = scenario.task.time_step / scenario.task.plant_substeps
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    try:
        model = spec.compile()
    except ValueError as exc:
        raise ConfigError(f"MuJoCo cannot compile {urdf.name}: {str(exc).strip().splitlines()[0]}") from None
    names = tuple(model.joint(j).name for j in range(model.njnt))
    if sorted(names) != sorted(robot.joint_names):
        raise ConfigError(f"MuJoCo's model of {urdf.name} has joints {', '.join(names)}, not the arm's "
                          f"{', '.join(robot.joint_names)}")
    joint_ids = [model.joint(name).id for name in robot.joint_names]
    obstacle_ids = np.array([model.geom(f"obstacle_{i}").id for i in range(len(scenario.obstacles))], dtype=int)
    mover_ids = np.array([model.geom(f"mover_{i}").id for i in range(len(scenario.movers))], dtype=int)
    mocap_ids = np.array([model.body_mocapid[model.body(f"mover_{i}").id] for i in range(len(scenario.movers))],
                         dtype=int)
    robot_ids = np.flatnonzero(model.geom_contype == 1)
    if not len(robot_ids):
        raise ConfigError(f"{urdf.name} has no collision geometry on a moving link: MuJoCo has no contact to judge")
    return MujocoArm(
        model=model,
        joint_names=tuple(robot.joint_names),
        qpos_index=np.array([model.jnt_qposadr[j] for j in joint_ids], dtype=int),
        dof_index=np.array([model.jnt_dofadr[j] for j in joint_ids], dtype=int),
        actuator_index=np.array([model.actuator(f"motor_{n}").id for n in robot.joint_names], dtype=int),
        body_index=np.array([model.jnt_bodyid[j] for j in joint_ids], dtype=int),
        robot_geoms=robot_ids,
        obstacle_geoms=obstacle_ids,
        mover_geoms=mover_ids,
        mover_mocap=mocap_ids,
        robot_geom_links=tuple(model.body(int(model.geom_bodyid[g])).name for g in robot_ids),
        timestep=timestep,
        version=str(mujoco.__version__),
    )


class MujocoArmSim:
    """One simulation of a :class:`MujocoArm`: its own MjData, stepped under joint torques.

    :meth:`step` is one MuJoCo step (``mj_step2`` then ``mj_step1``, so after it the contacts are the new
    state's); :meth:`contact_distance` is the smallest signed distance among the robot-obstacle contacts
    MuJoCo found there, at most :data:`CONTACT_GAP` (nothing closer); :meth:`mover_contact_distance` the same
    among the robot-mover contacts."""

    def __init__(self, arm: MujocoArm) -> None:
        self.mujoco = _mujoco()
        self.arm = arm
        self.data = self.mujoco.MjData(arm.model)
        self._robot = np.zeros(arm.model.ngeom, dtype=bool)
        self._robot[arm.robot_geoms] = True
        self._obstacle = np.zeros(arm.model.ngeom, dtype=bool)
        self._obstacle[arm.obstacle_geoms] = True
        self._mover = np.zeros(arm.model.ngeom, dtype=bool)
        self._mover[arm.mover_geoms] = True

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Put the arm at (q, v) at rest otherwise, and compute what the next step needs (contacts too);
        the movers stay where they are."""
        arm, data = self.arm, self.data
        movers = data.mocap_pos.copy()
        self.mujoco.mj_resetData(arm.model, data)
        data.mocap_pos[:] = movers
        data.qpos[arm.qpos_index] = q
        data.qvel[arm.dof_index] = v
        self.mujoco.mj_step1(arm.model, data)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in svmpc's joint order (copies)."""
        return self.data.qpos[self.arm.qpos_index].copy(), self.data.qvel[self.arm.dof_index].copy()

    def move_movers(self, positions: np.ndarray) -> None:
        """Put mover i's body at ``positions[i]`` (its shape's centre, m); the contacts follow at the next
        :meth:`set_state` or :meth:`step`."""
        self.data.mocap_pos[self.arm.mover_mocap] = positions

    def step(self, torque: np.ndarray, mover_positions: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One time step under ``torque`` (svmpc's joint order): the new (q, v) and the acceleration used.
        ``mover_positions`` (one row per mover) are where the movers are at the step's end."""
        arm, data = self.arm, self.data
        data.ctrl[arm.actuator_index] = torque
        self.mujoco.mj_step2(arm.model, data)
        acceleration = data.qacc[arm.dof_index].copy()
        if mover_positions is not None:
            self.move_movers(mover_positions)
        self.mujoco.mj_step1(arm.model, data)
        q, v = self.state()
        return q, v, acceleration

    def contact_distance(self) -> float:
        """The smallest signed robot-obstacle contact distance at the current state (m, <= CONTACT_GAP)."""
        return self.closest_contact()[0]

    def mover_contact_distance(self) -> float:
        """The smallest signed robot-mover distance at the current state (m, <= CONTACT_GAP): MuJoCo's
        ``mj_geomDistance`` between every link geom and every mover geom (movers are in no contact)."""
        best, model, data = CONTACT_GAP, self.arm.model, self.data
        for robot in self.arm.robot_geoms:
            for mover in self.arm.mover_geoms:
                best = min(best, float(self.mujoco.mj_geomDistance(model, data, int(robot), int(mover), CONTACT_GAP,
                                                                   None)))
        return best

    def closest_contact(self) -> tuple[float, str, int]:
        """(distance, the robot geom's link, the obstacle's index) of the closest robot-obstacle contact;
        (CONTACT_GAP, "", -1) when no pair is closer than the gap."""
        data, arm = self.data, self.arm
        best, link, obstacle = CONTACT_GAP, "", -1
        for k in range(data.ncon):
            contact = data.contact[k]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if self._robot[g2] and self._obstacle[g1]:
                g1, g2 = g2, g1
            if not (self._robot[g1] and self._obstacle[g2]):
                continue
            if contact.dist < best:
                best = float(contact.dist)
                link = arm.robot_geom_links[int(np.flatnonzero(arm.robot_geoms == g1)[0])]
                obstacle = int(np.flatnonzero(arm.obstacle_geoms == g2)[0])
        return best, link, obstacle
