"""The Kuka LBR iiwa 14 R820 arm with the wrist joint A7 locked: 6 DoF, 12D state.

Kinematics and inertias come from the URDF that pybullet ships
(``pybullet_data/kuka_iiwa/model.urdf``, loaded offline); its ``<limit>`` tags
(300 N·m and 10 rad/s on every joint) are *not* the robot's, so the limits below
replace them.  Sources of every number:

* Torques 320, 320, 176, 176, 110, 40 N·m (A1..A6; A7 is 40 and is locked):
  KUKA LBR iiwa 14 R820 data sheet, "max. torque" per axis.
* Joint ranges ±170, ±120, ±170, ±120, ±170, ±120 deg (A1..A6): same data sheet,
  "range of motion"; they agree with the URDF's position limits.
* Max speeds 85, 85, 100, 75, 130, 135 deg/s (A1..A6): same data sheet,
  "speed with rated payload".

The end effector is the frame ``lbr_iiwa_link_7`` (the origin of the last link,
on the A7 axis where the flange is mounted; with A7 locked at 0 it is rigidly
attached to link 6), plus an optional tool offset expressed in that frame.
State x = (q, v) in R^12, control u = joint torques tau in R^6.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError, StateError
from svmpc.systems.state_arrays import as_real_vector

URDF_RELATIVE_PATH = os.path.join("kuka_iiwa", "model.urdf")
JOINT_NAMES = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 7))
LOCKED_JOINT = "lbr_iiwa_joint_7"
END_EFFECTOR_LINK = "lbr_iiwa_link_7"
EE_FRAME_NAME = "ee_tool"

# KUKA LBR iiwa 14 R820 data sheet (A1..A6).
DATASHEET_TORQUE_LIMITS = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0)  # N·m
DATASHEET_RANGE_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0)  # ± deg
DATASHEET_SPEED_DEG = (85.0, 85.0, 100.0, 75.0, 130.0, 135.0)  # deg/s

NQ = 6
NX = 12
ZOH_CORRECTIONS = 2  # fixed-point corrections of the zero-order-hold torque (see KukaIiwa.zoh_torque)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the 6 active joints (rad, rad/s, N·m)."""

    position_lower: tuple[float, ...]
    position_upper: tuple[float, ...]
    velocity: tuple[float, ...]
    torque: tuple[float, ...]

    @classmethod
    def datasheet(cls) -> "JointLimits":
        """The LBR iiwa 14 R820 data-sheet limits."""
        rng = tuple(math.radians(d) for d in DATASHEET_RANGE_DEG)
        return cls(
            position_lower=tuple(-r for r in rng),
            position_upper=rng,
            velocity=tuple(math.radians(d) for d in DATASHEET_SPEED_DEG),
            torque=DATASHEET_TORQUE_LIMITS,
        )


def iiwa_urdf_path() -> str:
    """Path of the iiwa URDF inside the installed pybullet_data package."""
    try:
        import pybullet_data
    except ImportError:
        raise ConfigError("the Kuka model needs the 'pybullet' package (pip install pybullet==3.2.7)") from None
    path = os.path.join(pybullet_data.getDataPath(), URDF_RELATIVE_PATH)
    if not os.path.isfile(path):
        raise ConfigError(f"iiwa URDF not found at {path}")
    return path


@lru_cache(maxsize=8)
def _build_model(tool_offset: tuple[float, float, float]) -> pin.Model:
    full = pin.buildModelFromUrdf(iiwa_urdf_path())
    locked = [full.getJointId(LOCKED_JOINT)]
    reduced = pin.buildReducedModel(full, locked, pin.neutral(full))
    parent_frame = reduced.getFrameId(END_EFFECTOR_LINK)
    parent = reduced.frames[parent_frame]
    placement = parent.placement * pin.SE3(np.eye(3), np.array(tool_offset))
    reduced.addFrame(pin.Frame(EE_FRAME_NAME, parent.parentJoint, parent_frame, placement, pin.FrameType.OP_FRAME))
    limits = JointLimits.datasheet()
    reduced.effortLimit = np.array(limits.torque)
    reduced.velocityLimit = np.array(limits.velocity)
    reduced.lowerPositionLimit = np.array(limits.position_lower)
    reduced.upperPositionLimit = np.array(limits.position_upper)
    return reduced


class KukaIiwa:
    """Pinocchio model of the 6-DoF iiwa with its own data, FK and dynamics helpers."""

    def __init__(self, tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.model: pin.Model = _build_model(tuple(float(t) for t in tool_offset)).copy()
        self.data: pin.Data = self.model.createData()
        self.ee_frame_id: int = self.model.getFrameId(EE_FRAME_NAME)
        self.limits = JointLimits.datasheet()
        if self.model.nq != NQ or self.model.nv != NQ:
            raise ConfigError(f"reduced iiwa model has nq={self.model.nq}, expected {NQ}")
        self.torque_limits = np.array(self.limits.torque)
        self.q_lower = np.array(self.limits.position_lower)
        self.q_upper = np.array(self.limits.position_upper)
        self.v_max = np.array(self.limits.velocity)
        self.reach_radii = self._reach_radii()

    state_dim = NX
    control_dim = NQ

    def check_state(self, state: np.ndarray) -> np.ndarray:
        """A finite float copy of a 12D state, or StateError."""
        x = as_real_vector(state).reshape(-1)
        if x.shape != (NX,) or not np.all(np.isfinite(x)):
            raise StateError(f"iiwa state must be 12 finite numbers, got shape {x.shape}")
        return x

    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """FK(q): end-effector position in the world frame."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).translation.copy()

    def ee_position_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """FK(q) and its 3x6 Jacobian dFK/dq (world-aligned translation rows)."""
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

    def step(self, state: np.ndarray, tau: np.ndarray, dt: float, substeps: int = 10) -> np.ndarray:
        """Integrate the true dynamics (ABA) over dt with semi-implicit Euler substeps."""
        x = np.asarray(state, dtype=float)
        qs, vs = self.flow(x[:NQ], x[NQ:], tau, dt, substeps)
        return np.concatenate([qs[-1], vs[-1]])

    def flow(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float,
             substeps: int = 10) -> tuple[np.ndarray, np.ndarray]:
        """The (substeps, 6) configurations and speeds after each semi-implicit Euler substep under torque tau."""
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        h = dt / substeps
        qs, vs = np.empty((substeps, NQ)), np.empty((substeps, NQ))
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
        misses a; over a braking manoeuvre this moved stop points by up to 93.5 mrad
        (``benchmarks/kuka_extension_probe.py --braking-set``).  Each correction
        integrates the step (:meth:`flow`) and adds M(q) (a - mean realised
        acceleration); with two, the stop points land within 1.4 mrad of the
        double-integrator model's.
        """
        q, v, a = (np.asarray(z, dtype=float) for z in (q, v, a))
        tau = pin.rnea(self.model, self.data, q, v, a).copy()
        if corrections <= 0:
            return tau
        mass = pin.crba(self.model, self.data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        for _ in range(corrections):
            _, vs = self.flow(q, v, tau, dt, substeps)
            tau = tau + mass @ (a - (vs[-1] - v) / dt)
        return tau

    def _reach_radii(self) -> np.ndarray:
        """rho_i >= distance from joint axis i to the end effector, for every q.

        Bounded by the sum of the link offsets between joint i and the
        end-effector frame (a chain of rigid segments); used to bound the
        end-effector speed by sum_i rho_i |v_i|.
        """
        model = self.model
        lengths = []
        for j in range(1, model.njoints):
            lengths.append(float(np.linalg.norm(model.jointPlacements[j].translation)))
        ee_offset = float(np.linalg.norm(model.frames[self.ee_frame_id].placement.translation))
        radii = np.zeros(NQ)
        for i in range(NQ):
            # segments from joint i+1's origin onwards: placements of joints i+2.. and the EE frame
            radii[i] = sum(lengths[i + 1 :]) + ee_offset
        return radii
