"""Vectorised JAX forward kinematics of any fixed-base arm, read from its pinocchio model.

:class:`ArmKinematics` holds, per joint of the (reduced) model, its parent, its
placement in the parent (rotation, translation), its kind (revolute or
prismatic) and its axis (x, y, z or any unit vector), plus a list of *points*:
each attached to a joint's frame with an offset (the end effector, every
collision sphere's centre).  The placements compose as pinocchio's do,

    oM_j = oM_parent(j) * jointPlacement_j * M_j(q_j),

with M_j a rotation about the axis (revolute) or a translation along it
(prismatic); a point's world position is oM_joint * offset.  The functions are
pure: they batch with ``jax.vmap`` and differentiate with ``jax.grad``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.errors import ConfigError

_ALIGNED = {"JointModelRX": ("revolute", 0), "JointModelRY": ("revolute", 1), "JointModelRZ": ("revolute", 2),
            "JointModelPX": ("prismatic", 0), "JointModelPY": ("prismatic", 1), "JointModelPZ": ("prismatic", 2)}
_UNALIGNED = {"JointModelRevoluteUnaligned": "revolute", "JointModelPrismaticUnaligned": "prismatic"}
Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class JointStep:
    """One joint: parent (0 = the fixed base), placement in the parent, kind, axis, configuration index."""

    parent: int
    rotation: tuple[float, ...]  # row-major 3x3
    translation: Vector3
    kind: str  # "revolute" | "prismatic"
    axis_index: int  # 0, 1, 2 for an axis-aligned joint, -1 for an unaligned one
    axis: Vector3  # unit axis in the joint's frame
    q_index: int


@dataclass(frozen=True)
class ArmKinematics:
    """The joints of a fixed-base model and the points attached to them (point 0: the end effector)."""

    joints: tuple[JointStep, ...]  # joint j + 1 of the pinocchio model is joints[j]
    points: tuple[tuple[int, Vector3], ...]  # (pinocchio joint, offset in its frame)

    @property
    def nq(self) -> int:
        """Number of configuration entries."""
        return len(self.joints)

    @classmethod
    def from_model(cls, model, points: Sequence[tuple[int, Sequence[float]]]) -> "ArmKinematics":
        """Read the joints of a pinocchio model (1-DoF revolute or prismatic, any axis) and attach ``points``."""
        joints = []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            name = joint.shortname()
            if name in _ALIGNED:
                kind, index = _ALIGNED[name]
                axis = tuple(1.0 if i == index else 0.0 for i in range(3))
            elif name in _UNALIGNED:
                kind, index = _UNALIGNED[name], -1
                axis = tuple(float(a) for a in np.asarray(joint.extract().axis, float).reshape(3))
            else:
                raise ConfigError(f"JAX kinematics: joint {model.names[j]!r} is a {name}; revolute or prismatic "
                                  "joints only")
            if joint.nq != 1 or int(model.parents[j]) >= j:
                raise ConfigError(f"JAX kinematics: joint {model.names[j]!r} is not a 1-DoF joint after its parent")
            placement = model.jointPlacements[j]
            joints.append(JointStep(int(model.parents[j]),
                                    tuple(float(r) for r in np.asarray(placement.rotation).reshape(-1)),
                                    _vector(placement.translation), kind, index, axis, int(joint.idx_q)))
        attached = []
        for joint_id, offset in points:
            if not 0 <= int(joint_id) < model.njoints:
                raise ConfigError(f"JAX kinematics: point on joint {joint_id}, the model has {model.njoints - 1}")
            attached.append((int(joint_id), _vector(offset)))
        return cls(tuple(joints), tuple(attached))

    @classmethod
    def from_robot(cls, robot, spheres=None) -> "ArmKinematics":
        """The arm's end effector (point 0) and, when given a SphereModel, every sphere's centre (1..m)."""
        model = robot.model
        frame = model.frames[robot.ee_frame_id]
        points: list[tuple[int, Sequence[float]]] = [(int(frame.parentJoint), frame.placement.translation)]
        if spheres is not None:
            points += list(zip(spheres.parent_joints(), spheres.joint_offsets()))
        return cls.from_model(model, points)


def _vector(values) -> Vector3:
    x, y, z = (float(v) for v in np.asarray(values, float).reshape(3))
    return (x, y, z)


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


def _unaligned_rotation(axis: Vector3, angle: jnp.ndarray) -> jnp.ndarray:
    """Rodrigues: R = I + sin(a) [k]x + (1 - cos(a)) [k]x^2."""
    k = jnp.asarray(axis, dtype=angle.dtype)
    skew = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=angle.dtype)
    return (jnp.eye(3, dtype=angle.dtype) + jnp.sin(angle) * skew
            + (1.0 - jnp.cos(angle)) * (jnp.outer(k, k) - jnp.eye(3, dtype=angle.dtype)))


def joint_placements(kin: ArmKinematics, q: jnp.ndarray) -> list[tuple[jnp.ndarray, jnp.ndarray]]:
    """(world rotation, world position) of every joint frame, index 0 the fixed base, for one q."""
    frames = [(jnp.eye(3, dtype=q.dtype), jnp.zeros(3, dtype=q.dtype))]
    for step in kin.joints:
        rot, pos = frames[step.parent]
        angle = q[step.q_index]
        pos = pos + rot @ jnp.asarray(step.translation, dtype=q.dtype)
        placed = rot @ jnp.asarray(step.rotation, dtype=q.dtype).reshape(3, 3)
        if step.kind == "prismatic":
            pos = pos + placed @ (jnp.asarray(step.axis, dtype=q.dtype) * angle)
            rot = placed
        elif step.axis_index >= 0:
            rot = placed @ _axis_rotation(step.axis_index, angle)
        else:
            rot = placed @ _unaligned_rotation(step.axis, angle)
        frames.append((rot, pos))
    return frames


def point_positions(kin: ArmKinematics, q: jnp.ndarray) -> jnp.ndarray:
    """World positions (k, 3) of every attached point for one configuration q (shape (nq,))."""
    return _points(kin, q, range(len(kin.points)))


def _points(kin: ArmKinematics, q: jnp.ndarray, which) -> jnp.ndarray:
    """Positions of the points ``which``: one batched product over the points (not one op per point)."""
    which = list(which)
    frames = joint_placements(kin, q)
    rotations = jnp.stack([rot for rot, _ in frames])
    positions = jnp.stack([pos for _, pos in frames])
    joints = np.array([kin.points[i][0] for i in which], dtype=int)
    offsets = jnp.asarray([kin.points[i][1] for i in which], dtype=q.dtype).reshape(-1, 3)
    return jax.vmap(lambda r, p, o: p + r @ o)(rotations[joints], positions[joints], offsets)


def ee_position(kin: ArmKinematics, q: jnp.ndarray) -> jnp.ndarray:
    """FK(q): the end effector (point 0) for one configuration q; vmap it for batches."""
    rot, pos = joint_placements(kin, q)[kin.points[0][0]]
    return pos + rot @ jnp.asarray(kin.points[0][1], dtype=q.dtype)


def sphere_centers(kin: ArmKinematics, q: jnp.ndarray) -> jnp.ndarray:
    """The collision spheres' centres (points 1..m), shape (m, 3), for one configuration q."""
    return _points(kin, q, range(1, len(kin.points)))
