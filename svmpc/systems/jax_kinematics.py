"""Vectorised JAX forward kinematics of the iiwa's 6-DoF chain, read from the pinocchio model.

Every joint of the reduced model is a revolute joint about its local z axis
(``JointModelRZ``); the chain is oM_j = oM_{j-1} * jointPlacement_j * Rz(q_j),
and the end effector is the ``ee_tool`` frame's placement in joint 6.  The
functions are pure, batch with ``jax.vmap`` and differentiate with ``jax.grad``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from svmpc.errors import ConfigError
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa

_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


@dataclass(frozen=True)
class SerialChain:
    """Joint placements (rotation, translation), joint axes and the tool point of a serial arm."""

    rotations: tuple[tuple[float, ...], ...]  # per joint, row-major 3x3
    translations: tuple[tuple[float, float, float], ...]
    axes: tuple[int, ...]  # 0 = x, 1 = y, 2 = z (local)
    tool_point: tuple[float, float, float]  # in the last joint's frame

    @classmethod
    def from_robot(cls, robot: KukaIiwa) -> "SerialChain":
        """Read the chain from the robot's pinocchio model (serial, revolute about x, y or z)."""
        model = robot.model
        rotations, translations, axes = [], [], []
        for j in range(1, model.njoints):
            name = model.joints[j].shortname()
            if name not in _AXES:
                raise ConfigError(f"JAX kinematics supports RX/RY/RZ joints only, got {name}")
            if model.parents[j] != j - 1:
                raise ConfigError("JAX kinematics needs a serial chain")
            placement = model.jointPlacements[j]
            rotations.append(tuple(float(r) for r in np.asarray(placement.rotation).reshape(-1)))
            translations.append(tuple(float(t) for t in placement.translation))
            axes.append(_AXES[name])
        frame = model.frames[robot.ee_frame_id]
        if frame.parentJoint != model.njoints - 1 or len(axes) != NQ:
            raise ConfigError("JAX kinematics expects the tool frame on the last of 6 joints")
        tool = frame.placement.translation
        return cls(tuple(rotations), tuple(translations), tuple(axes), (float(tool[0]), float(tool[1]), float(tool[2])))


def _axis_rotation(axis: int, angle: jnp.ndarray) -> jnp.ndarray:
    c, s = jnp.cos(angle), jnp.sin(angle)
    one, zero = jnp.ones_like(angle), jnp.zeros_like(angle)
    if axis == 0:
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == 1:
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return jnp.stack([jnp.stack(r) for r in rows])


def ee_position(chain: SerialChain, q: jnp.ndarray) -> jnp.ndarray:
    """FK(q) for one configuration q (shape (6,)); vmap it for batches."""
    rot = jnp.eye(3, dtype=q.dtype)
    pos = jnp.zeros(3, dtype=q.dtype)
    for j, axis in enumerate(chain.axes):
        r_j = jnp.asarray(chain.rotations[j], dtype=q.dtype).reshape(3, 3)
        pos = pos + rot @ jnp.asarray(chain.translations[j], dtype=q.dtype)
        rot = rot @ r_j @ _axis_rotation(axis, q[j])
    return pos + rot @ jnp.asarray(chain.tool_point, dtype=q.dtype)
