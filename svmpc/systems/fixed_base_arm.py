"""Any fixed-base arm from its URDF: controlled joints, locked joints, limits, FK and dynamics.

:class:`FixedBaseArm` loads a URDF with pinocchio, keeps the joints a scenario
controls and locks the rest at given values (``pin.buildReducedModel``), takes
position, speed and torque limits from the URDF's ``<limit>`` tags unless the
scenario overrides them, and adds an end-effector frame (a URDF link plus a tool
offset in that link's frame).  State x = (q, v) in R^(2n), control u = joint
torques in R^n, with n the number of controlled joints.

The Kuka iiwa of the paper is one configuration, given as data: the shipped scenario
``svmpc/config/scenarios/kuka.toml`` and ``kuka_paper.toml`` (pybullet's URDF, A7 locked, data-sheet limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pinocchio as pin

from svmpc.config.limits import MAX_ARM_JOINTS
from svmpc.errors import ConfigError, StateError
from svmpc.systems.robot_descriptions import load_urdf_file
from svmpc.systems.state_arrays import as_real_vector

EE_FRAME_NAME = "ee_tool"
ZOH_CORRECTIONS = 2  # fixed-point corrections of the zero-order-hold torque (see FixedBaseArm.zoh_torque)
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
             "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the controlled joints (rad or m, rad/s or m/s, N·m or N)."""

    position_lower: tuple[float, ...]
    position_upper: tuple[float, ...]
    velocity: tuple[float, ...]
    torque: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.position_lower)
        for name in ("position_upper", "velocity", "torque"):
            if len(getattr(self, name)) != n:
                raise ConfigError(f"joint limits: {name} has {len(getattr(self, name))} entries, expected {n}")
        for i in range(n):
            lo, hi = self.position_lower[i], self.position_upper[i]
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"joint limits: joint {i} needs a finite range lower < upper, got [{lo}, {hi}]")
            for name in ("velocity", "torque"):
                value = getattr(self, name)[i]
                if not (math.isfinite(value) and value > 0.0):
                    raise ConfigError(f"joint limits: {name}[{i}] must be finite and > 0, got {value}")


@dataclass(frozen=True)
class ArmSpec:
    """What to build from a URDF: the joints to control, the rest locked, the tool and limit overrides.

    ``joints`` empty means every actuated joint of the URDF.  ``locked`` gives the
    value of joints held fixed (joints neither controlled nor listed lock at 0).
    ``limits`` entries replace the URDF's per joint (None keeps the URDF's).
    """

    urdf_path: str
    package_dirs: tuple[str, ...] = ()
    joints: tuple[str, ...] = ()
    locked: Mapping[str, float] = field(default_factory=dict)
    end_effector: str = ""
    tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_lower: tuple[float, ...] | None = None
    position_upper: tuple[float, ...] | None = None
    velocity: tuple[float, ...] | None = None
    torque: tuple[float, ...] | None = None

    def key(self) -> tuple:
        """A hashable key of the spec (for the model cache)."""
        return (self.urdf_path, self.package_dirs, self.joints, tuple(sorted(self.locked.items())),
                self.end_effector, self.tool_offset, self.position_lower, self.position_upper,
                self.velocity, self.torque)


def _reduce(full: pin.Model, spec: ArmSpec) -> tuple[pin.Model, list[int], np.ndarray]:
    """The model with only the controlled joints, the locked joint ids and the full configuration."""
    names = [full.names[j] for j in range(1, full.njoints)]
    movable = [n for n in names if full.joints[full.getJointId(n)].nv > 0]
    controlled = list(spec.joints) if spec.joints else movable
    if len(controlled) > MAX_ARM_JOINTS:
        raise ConfigError(f"{len(controlled)} controlled joints, more than the {MAX_ARM_JOINTS} an arm may have; "
                          "name the ones to control (the others are locked)")
    for name in list(controlled) + list(spec.locked):
        if name not in names:
            raise ConfigError(f"joint '{name}' is not in the URDF's model (joints: {', '.join(movable)})")
    overlap = sorted(set(controlled) & set(spec.locked))
    if overlap:
        raise ConfigError(f"joint(s) {', '.join(overlap)} are both controlled and locked")
    for name in controlled:
        joint = full.joints[full.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1 or joint.shortname() not in _REVOLUTE:
            raise ConfigError(f"joint '{name}' is a {joint.shortname()}; svmpc controls 1-DoF revolute or prismatic joints")
    q_full = pin.neutral(full)
    locked_ids = []
    for name in movable:
        if name in controlled:
            continue
        jid = full.getJointId(name)
        value = float(spec.locked.get(name, 0.0))
        if not math.isfinite(value):
            raise ConfigError(f"locked joint '{name}': value must be finite, got {value}")
        if name in spec.locked and full.joints[jid].nq == 1:  # a value given must lie in the URDF's range
            index = full.joints[jid].idx_q
            low, high = float(full.lowerPositionLimit[index]), float(full.upperPositionLimit[index])
            if math.isfinite(low) and math.isfinite(high) and low < high and not low <= value <= high:
                raise ConfigError(f"locked joint '{name}': value {value:g} is outside its URDF range "
                                  f"[{low:g}, {high:g}]")
        if full.joints[jid].nq == 1:
            q_full[full.joints[jid].idx_q] = value
        locked_ids.append(jid)
    reduced = pin.buildReducedModel(full, locked_ids, q_full) if locked_ids else full.copy()
    order = [reduced.names[j] for j in range(1, reduced.njoints)]
    if sorted(order) != sorted(controlled):  # the state follows the model's joint order
        raise ConfigError(f"controlled joints {', '.join(controlled)} do not form the reduced model "
                          f"({', '.join(order)})")
    return reduced, locked_ids, q_full


def _limits(model: pin.Model, spec: ArmSpec) -> JointLimits:
    """The URDF's limits, each overridden by the spec where given."""
    n = model.nv

    def pick(override: tuple[float, ...] | None, urdf: np.ndarray, name: str) -> tuple[float, ...]:
        if override is None:
            return tuple(float(v) for v in urdf)
        if len(override) != n:
            raise ConfigError(f"limits.{name}: expected {n} entries (one per controlled joint), got {len(override)}")
        return tuple(float(v) for v in override)

    return JointLimits(
        position_lower=pick(spec.position_lower, model.lowerPositionLimit, "position_lower"),
        position_upper=pick(spec.position_upper, model.upperPositionLimit, "position_upper"),
        velocity=pick(spec.velocity, model.velocityLimit, "velocity"),
        torque=pick(spec.torque, model.effortLimit, "torque"),
    )


_MODELS: dict[tuple, tuple[pin.Model, JointLimits]] = {}


def build_arm_model(spec: ArmSpec) -> tuple[pin.Model, JointLimits]:
    """The reduced pinocchio model with its end-effector frame and limits (cached per spec)."""
    key = spec.key()
    if key not in _MODELS:
        full = load_urdf_file(spec.urdf_path)
        reduced, _, _ = _reduce(full, spec)
        limits = _limits(reduced, spec)
        link = spec.end_effector or reduced.frames[reduced.nframes - 1].name
        if not reduced.existFrame(link):
            raise ConfigError(f"end effector '{link}' is not a frame of the URDF's model")
        parent_frame = reduced.getFrameId(link)
        parent = reduced.frames[parent_frame]
        placement = parent.placement * pin.SE3(np.eye(3), np.array(spec.tool_offset, dtype=float))
        reduced.addFrame(pin.Frame(EE_FRAME_NAME, parent.parentJoint, parent_frame, placement, pin.FrameType.OP_FRAME))
        reduced.effortLimit = np.array(limits.torque)
        reduced.velocityLimit = np.array(limits.velocity)
        reduced.lowerPositionLimit = np.array(limits.position_lower)
        reduced.upperPositionLimit = np.array(limits.position_upper)
        _MODELS[key] = (reduced, limits)
    return _MODELS[key]


class FixedBaseArm:
    """Pinocchio model of a fixed-base arm with its own data, FK and dynamics helpers."""

    def __init__(self, spec: ArmSpec) -> None:
        model, limits = build_arm_model(spec)
        self.spec = spec
        self.model: pin.Model = model.copy()
        self.data: pin.Data = self.model.createData()
        self.ee_frame_id: int = self.model.getFrameId(EE_FRAME_NAME)
        self.limits = limits
        self.nq = int(self.model.nq)
        self.state_dim = 2 * self.nq
        self.control_dim = self.nq
        self.joint_names: tuple[str, ...] = tuple(self.model.names[j] for j in range(1, self.model.njoints))
        self.torque_limits = np.array(limits.torque)
        self.q_lower = np.array(limits.position_lower)
        self.q_upper = np.array(limits.position_upper)
        self.v_max = np.array(limits.velocity)
        self.reach_radii = self._reach_radii()

    def fresh_copy(self) -> "FixedBaseArm":
        """The same arm with its own pinocchio data (for a residual or a worker that evaluates in turn)."""
        other = type(self).__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.data = self.model.createData()
        return other

    def check_state(self, state: np.ndarray) -> np.ndarray:
        """A finite float copy of a 2n state, or StateError."""
        x = as_real_vector(state).reshape(-1)
        if x.shape != (self.state_dim,):
            raise StateError(f"arm state must be {self.state_dim} finite numbers, got shape {x.shape}")
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            first = int(bad[0])
            part = f"q[{first}]" if first < self.nq else f"v[{first - self.nq}]"
            raise StateError(f"arm state has {bad.size} non-finite entries of {self.state_dim} (first {part} = "
                             f"{x[first]}): the dynamics or the solver diverged")
        return x

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """FK(q): end-effector position in the world frame."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation.copy()

    def ee_position_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """FK(q) and its 3 x n Jacobian dFK/dq (world-aligned translation rows)."""
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        pos = self.data.oMf[self.ee_frame_id].translation.copy()
        return pos, jac[:3, :].copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations a = ABA(q, v, tau)."""
        return pin.aba(self.model, self.data, q, v, tau).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Torques tau = RNEA(q, v, a)."""
        return pin.rnea(self.model, self.data, q, v, a).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques g(q)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The joint-space mass matrix M(q) (symmetric)."""
        mass = pin.crba(self.model, self.data, q)
        return np.triu(mass) + np.triu(mass, 1).T

    def step(self, state: np.ndarray, tau: np.ndarray, dt: float, substeps: int = 10) -> np.ndarray:
        """Integrate the true dynamics (ABA) over dt with semi-implicit Euler substeps."""
        x = np.asarray(state, dtype=float)
        qs, vs = self.flow(x[: self.nq], x[self.nq :], tau, dt, substeps)
        return np.concatenate([qs[-1], vs[-1]])

    def flow(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float,
             substeps: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """The (substeps, n) configurations and speeds after each semi-implicit Euler substep under torque tau."""
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        h = dt / substeps
        qs, vs = np.empty((substeps, self.nq)), np.empty((substeps, self.nq))
        for k in range(substeps):
            v = v + h * pin.aba(self.model, self.data, q, v, tau)
            q = q + h * v
            qs[k], vs[k] = q, v
        return qs, vs

    def zoh_torque(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, substeps: int = 10,
                   corrections: int = ZOH_CORRECTIONS) -> np.ndarray:
        """The constant torque over one control step whose flow changes the speeds by a * dt.

        RNEA(q, v, a) realises a only at the step's start: held for a whole step
        while the speeds change, the Coriolis terms drift and the *mean* acceleration
        misses a.  Each correction integrates the step (:meth:`flow`) and adds
        M(q) (a - mean realised acceleration); with two, the iiwa's braking stop
        points land within 1.4 mrad of the double-integrator model's.
        """
        q, v, a = (np.asarray(z, dtype=float) for z in (q, v, a))
        tau = pin.rnea(self.model, self.data, q, v, a).copy()
        if corrections <= 0:
            return tau
        mass = self.mass_matrix(q)
        for _ in range(corrections):
            _, vs = self.flow(q, v, tau, dt, substeps)
            tau = tau + mass @ (a - (vs[-1] - v) / dt)
        return tau

    def reach_sphere(self) -> tuple[tuple[float, float, float], float]:
        """(centre, radius) of a ball holding the end effector for every q: about the first joint of its chain.

        The first joint's origin is fixed in the base frame; the radius is the sum of the joint-to-joint
        distances after it and the end-effector offset (a chain of rigid segments, so an outer bound)."""
        model = self.model
        j = int(model.frames[self.ee_frame_id].parentJoint)
        while j > 0 and int(model.parents[j]) > 0:
            j = int(model.parents[j])
        if j == 0:  # the end effector on the base: it reaches only its own point
            x, y, z = (float(c) for c in model.frames[self.ee_frame_id].placement.translation)
            return (x, y, z), 0.0
        x, y, z = (float(c) for c in model.jointPlacements[j].translation)
        return (x, y, z), float(self.reach_radii[model.joints[j].idx_v])

    def _reach_radii(self) -> np.ndarray:
        """rho_i >= distance from joint axis i to the end effector, for every q (a chain of rigid segments)."""
        model = self.model
        chain = []
        j = int(model.frames[self.ee_frame_id].parentJoint)
        while j > 0:
            chain.append(j)
            j = int(model.parents[j])
        chain.reverse()
        ee_offset = float(np.linalg.norm(model.frames[self.ee_frame_id].placement.translation))
        radii = np.zeros(self.nq)
        for position, joint in enumerate(chain):
            later = chain[position + 1:]
            radii[model.joints[joint].idx_v] = sum(
                float(np.linalg.norm(model.jointPlacements[k].translation)) for k in later) + ee_offset
        return radii
