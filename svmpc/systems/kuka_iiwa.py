"""The Kuka LBR iiwa 14 R820 arm with the wrist joint A7 locked: 6 DoF, 12D state.

One configuration of :class:`~svmpc.systems.fixed_base_arm.FixedBaseArm`.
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

from svmpc.errors import ConfigError
from svmpc.systems.fixed_base_arm import EE_FRAME_NAME, ZOH_CORRECTIONS, ArmSpec, FixedBaseArm, JointLimits

__all__ = ["EE_FRAME_NAME", "ZOH_CORRECTIONS", "JointLimits", "KukaIiwa", "NQ", "NX", "iiwa_spec",
           "iiwa_urdf_path", "datasheet_limits"]

URDF_RELATIVE_PATH = os.path.join("kuka_iiwa", "model.urdf")
JOINT_NAMES = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 7))
LOCKED_JOINT = "lbr_iiwa_joint_7"
END_EFFECTOR_LINK = "lbr_iiwa_link_7"

# KUKA LBR iiwa 14 R820 data sheet (A1..A6).
DATASHEET_TORQUE_LIMITS = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0)  # N·m
DATASHEET_RANGE_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0)  # ± deg
DATASHEET_SPEED_DEG = (85.0, 85.0, 100.0, 75.0, 130.0, 135.0)  # deg/s

NQ = 6
NX = 12


def datasheet_limits() -> JointLimits:
    """The LBR iiwa 14 R820 data-sheet limits of A1..A6."""
    rng = tuple(math.radians(d) for d in DATASHEET_RANGE_DEG)
    return JointLimits(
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


def iiwa_spec(tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> ArmSpec:
    """The paper's arm: pybullet's iiwa URDF, A1..A6 controlled, A7 locked at 0, data-sheet limits."""
    limits = datasheet_limits()
    return ArmSpec(
        urdf_path=iiwa_urdf_path(),
        joints=JOINT_NAMES,
        locked={LOCKED_JOINT: 0.0},
        end_effector=END_EFFECTOR_LINK,
        tool_offset=tuple(float(t) for t in tool_offset),  # type: ignore[arg-type]
        position_lower=limits.position_lower,
        position_upper=limits.position_upper,
        velocity=limits.velocity,
        torque=limits.torque,
    )


class KukaIiwa(FixedBaseArm):
    """The 6-DoF iiwa (A7 locked) with data-sheet limits."""

    def __init__(self, tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        super().__init__(iiwa_spec(tool_offset))
        if self.nq != NQ:
            raise ConfigError(f"reduced iiwa model has nq={self.nq}, expected {NQ}")
