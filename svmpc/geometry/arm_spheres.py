"""The whole arm as spheres fixed to its links: centres, Jacobians, speed bounds, and a default fit.

A :class:`CollisionSphere` sits on a URDF link (centre in the link's frame;
radius 0 is a point, e.g. the paper's end effector).  A :class:`SphereModel`
resolves the links of a pinocchio model (frames keep their names on a model
reduced by ``pin.buildReducedModel``) and evaluates every sphere from one
pinocchio pass (``computeJointJacobians``, which also runs forward
kinematics), vectorised over spheres in numpy.  :func:`default_spheres` fits
spheres to the URDF's collision geometry (svmpc.geometry.sphere_fitting).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError, StateError
from svmpc.geometry.collision_meshes import DEFAULT_SPACING, collision_surfaces
from svmpc.geometry.sphere_fitting import slab_count, slab_spheres

DEFAULT_MAX_SPHERES = 64
DEFAULT_SPHERES_PER_ASPECT = 1.5
MAX_SPHERES_PER_OBJECT = 8
_REVOLUTE = ("JointModelR", "JointModelRevolute")  # RX/RY/RZ, RUBX/RUBY/RUBZ (continuous), unaligned
_PRISMATIC = ("JointModelP",)  # PX/PY/PZ, PrismaticUnaligned
# _SKEW9 maps c (3,) to the 3x3 cross-product matrix [c]x flattened row-major: [c]x = (c @ _SKEW9).reshape(3, 3)
_SKEW9 = np.zeros((3, 9))
for _i, _j, _k, _sign in ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0), (2, 0, 1, -1.0),
                          (2, 1, 0, 1.0)):
    _SKEW9[_k, 3 * _i + _j] = _sign


@dataclass(frozen=True)
class CollisionSphere:
    """A sphere of ``radius`` (m, >= 0) centred at ``center`` in the frame of URDF link ``link``."""

    link: str
    center: tuple[float, float, float]
    radius: float

    def __post_init__(self) -> None:
        if not isinstance(self.link, str) or not self.link:
            raise ConfigError(f"sphere: link must be a non-empty string, got {self.link!r}")
        try:
            center = tuple(float(c) for c in self.center)
            radius = float(self.radius)
        except (TypeError, ValueError):
            raise ConfigError(f"sphere on {self.link}: center must be 3 numbers and radius a number") from None
        if len(center) != 3 or not all(math.isfinite(c) for c in center):
            raise ConfigError(f"sphere on {self.link}: center must be 3 finite numbers, got {self.center!r}")
        if not math.isfinite(radius) or radius < 0.0:
            raise ConfigError(f"sphere on {self.link}: radius must be finite and >= 0, got {radius}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", radius)

    def describe(self) -> dict:
        return {"link": self.link, "center": list(self.center), "radius": self.radius}


def _frame_id(model: pin.Model, link: str) -> int:
    """The BODY frame named ``link`` (any frame of that name if there is no body frame)."""
    if model.existFrame(link, pin.FrameType.BODY):
        return model.getFrameId(link, pin.FrameType.BODY)
    if model.existFrame(link):
        return model.getFrameId(link)
    raise ConfigError(f"sphere on link {link!r}: no such link in the model")


def _joint_kind(model: pin.Model, joint: int) -> str:
    name = model.joints[joint].shortname()
    if name.startswith(_PRISMATIC):
        return "prismatic"
    if name.startswith(_REVOLUTE):
        return "revolute"
    raise ConfigError(f"joint {model.names[joint]!r} is a {name}: only revolute and prismatic joints are supported")


class SphereModel:
    """Spheres on the links of a fixed-base pinocchio model (revolute and prismatic joints).

    Array shapes: m spheres, nv joint speeds.  ``centers_and_jacobians`` uses
    its own ``pin.Data``; the model is not modified.
    """

    def __init__(self, model: pin.Model, spheres: tuple[CollisionSphere, ...] | list[CollisionSphere]) -> None:
        spheres = tuple(spheres)
        if not spheres:
            raise ConfigError("sphere model: needs at least one sphere")
        for s in spheres:
            if not isinstance(s, CollisionSphere):
                raise ConfigError(f"sphere model: expected CollisionSphere, got {type(s).__name__}")
        self.model = model
        self.data = model.createData()
        self.spheres = spheres
        frames = [model.frames[_frame_id(model, s.link)] for s in spheres]
        joints = np.array([f.parentJoint for f in frames], dtype=int)
        offsets = np.array([f.placement.act(np.array(s.center)) for f, s in zip(frames, spheres)])
        self._radii = np.array([s.radius for s in spheres])
        self._joints = [int(j) for j in np.unique(joints)]  # the distinct parent joints (0 = the fixed base)
        self._slot = np.searchsorted(self._joints, joints)  # sphere -> row of self._joints
        self._offsets = offsets  # centres in their parent joint's frame (m, 3)
        self._offsets_h = np.vstack([offsets.T, np.ones(len(spheres))])  # (4, m) homogeneous
        # centre s, coordinate i is entry (4 * slot_s + i, s) of the stacked placements (4u, 4) times _offsets_h
        rows = 4 * self._slot[None, :] + np.arange(3)[:, None]
        self._pick = rows * len(spheres) + np.arange(len(spheres))[None, :]  # flat indices, (3, m)
        self.mask = self._support_mask(joints)  # (m, nv): 1 where joint speed i moves sphere s
        self._oMi = self.data.oMi

    def _support_mask(self, joints: np.ndarray) -> np.ndarray:
        model = self.model
        mask = np.zeros((len(joints), model.nv))
        for s, j in enumerate(joints):
            for k in model.supports[int(j)][1:]:
                _joint_kind(model, k)
                jm = model.joints[k]
                mask[s, jm.idx_v: jm.idx_v + jm.nv] = 1.0
        return mask

    @property
    def size(self) -> int:
        """Number of spheres m."""
        return len(self.spheres)

    def radii(self) -> np.ndarray:
        """Sphere radii (m,)."""
        return self._radii.copy()

    def parent_joints(self) -> list[int]:
        """Each sphere's parent joint (pinocchio joint index; 0 is the fixed base)."""
        return [self._joints[slot] for slot in self._slot]

    def joint_offsets(self) -> np.ndarray:
        """Centres (m, 3) in their parent joint's frame."""
        return self._offsets.copy()

    def _check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,) or not math.isfinite(q.sum()):
            raise StateError(f"configuration must be {self.model.nq} finite numbers, got shape {q.shape}")
        return q

    def _world_centers(self) -> np.ndarray:
        """Centres (3, m) from the joint placements of the last kinematics pass."""
        oMi = self._oMi
        stacked = np.array([oMi[j].homogeneous for j in self._joints]).reshape(-1, 4)  # (4u, 4)
        return np.take(stacked @ self._offsets_h, self._pick)

    def centers(self, q: np.ndarray) -> np.ndarray:
        """Sphere centres in the world (m, 3) at configuration q."""
        pin.forwardKinematics(self.model, self.data, self._check(q))
        return self._world_centers().T

    def centers_along(self, configurations: np.ndarray) -> np.ndarray:
        """Centres (3, T * m) at T configurations (T, nq), sample-major: column t * m + s is sphere s at q_t.

        One kinematics pass per configuration, then one product for all of them (a braking path's samples).
        """
        qs = np.asarray(configurations, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != self.model.nq or not math.isfinite(qs.sum()):
            raise StateError(f"configurations must be (T, {self.model.nq}) finite numbers, got shape {qs.shape}")
        oMi, u, m = self._oMi, len(self._joints), self.size
        stacked = np.empty((len(qs), 4 * u, 4))
        for t, q in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, q)
            for row, j in enumerate(self._joints):
                stacked[t, 4 * row:4 * row + 4] = oMi[j].homogeneous
        products = stacked @ self._offsets_h  # (T, 4u, m)
        centers = products.reshape(len(qs), -1)[:, self._pick]  # (T, 3, m)
        return centers.transpose(1, 0, 2).reshape(3, len(qs) * m)

    def centers_and_spatial_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (3, m) and the joints' spatial Jacobian (6, nv) in the world frame (one pinocchio pass).

        The velocity of centre s is mask[s] * (J[:3] + J[3:] x c_s) column by
        column (v + w x c for each joint's world twist): what
        :meth:`centers_and_jacobians` expands and svmpc.geometry.arm_collision
        contracts with obstacle gradients directly.
        """
        pin.computeJointJacobians(self.model, self.data, self._check(q))
        return self._world_centers(), self.data.J

    def centers_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (m, 3) and their translation Jacobians d centre / d v (m, 3, nv), world axes."""
        c, jacobian = self.centers_and_spatial_jacobian(q)
        m, nv = c.shape[1], jacobian.shape[1]
        # w x c = -[c]x w for every joint column: (3m, 3) @ (3, nv)
        cross = ((c.T @ _SKEW9).reshape(3 * m, 3) @ jacobian[3:]).reshape(m, 3, nv)
        return c.T, (jacobian[:3] - cross) * self.mask[:, None, :]

    def reach_balls(self) -> tuple[np.ndarray, np.ndarray]:
        """(centres (m, 3), radii (m,)): sphere s's centre lies within radii[s] of centres[s] for every q.

        The ball is about the first moving joint of the sphere's chain (its origin is fixed in the world
        frame); its radius is the chain length from there to the centre, as :meth:`reach_radii`.  A chain
        with a prismatic joint has no such ball for every q (a braking path may run past its stroke):
        radius inf.  A sphere on the fixed base: its own centre, radius 0.
        """
        model = self.model
        centres, radii = np.zeros((self.size, 3)), np.zeros(self.size)
        for s in range(self.size):
            joint = self._joints[self._slot[s]]
            chain = list(model.supports[joint])[1:]
            if not chain:
                centres[s] = self._offsets[s]
                continue
            if any(_joint_kind(model, k) == "prismatic" for k in chain):
                radii[s] = np.inf
                continue
            centres[s] = model.jointPlacements[chain[0]].translation
            radii[s] = float(np.linalg.norm(self._offsets[s])) + sum(
                float(np.linalg.norm(model.jointPlacements[k].translation)) for k in chain[1:])
        return centres, radii

    def reach_radii(self) -> np.ndarray:
        """rho (m, nv) with ||d centre_s / dt|| <= sum_i rho[s, i] |v_i| for every q and v.

        Revolute joint i: the chain length from joint i to the sphere's centre
        (norms of the joint placements after i up to the sphere's parent joint,
        the strokes of prismatic joints on the way, and the centre's offset in
        its parent joint), >= the distance from axis i to the centre.
        Prismatic joint i: 1.  0 where joint i does not move the sphere.
        """
        model = self.model
        rho = np.zeros((self.size, model.nv))
        for s in range(self.size):
            joint = self._joints[self._slot[s]]
            chain = list(model.supports[joint])[1:]
            offset = float(np.linalg.norm(self._offsets[s]))
            for position, i in enumerate(chain):
                jm = model.joints[i]
                if _joint_kind(model, i) == "prismatic":
                    rho[s, jm.idx_v] = 1.0
                    continue
                length = offset
                for k in chain[position + 1:]:
                    length += float(np.linalg.norm(model.jointPlacements[k].translation))
                    if _joint_kind(model, k) == "prismatic":
                        km = model.joints[k]
                        stroke = max(abs(model.lowerPositionLimit[km.idx_q]), abs(model.upperPositionLimit[km.idx_q]))
                        length += float(stroke)
                rho[s, jm.idx_v] = length
        return rho


def default_spheres(model: pin.Model, geometry_model: pin.GeometryModel, *,
                    max_spheres: int = DEFAULT_MAX_SPHERES,
                    spheres_per_aspect: float = DEFAULT_SPHERES_PER_ASPECT,
                    include_fixed_links: bool = False,
                    spacing: float = DEFAULT_SPACING) -> tuple[CollisionSphere, ...]:
    """Spheres fitted to the URDF's collision geometry (``pin.buildGeomFromUrdf(..., pin.COLLISION)``).

    Each collision object's surface (svmpc.geometry.collision_meshes) is cut
    along its principal axis into ceil(spheres_per_aspect x aspect ratio)
    slabs (at most MAX_SPHERES_PER_OBJECT), each covered by one sphere; a
    primitive sphere is kept as it is.  When the total exceeds
    ``max_spheres``, the objects with the most spheres give one up in turn.
    Objects on links that no joint moves (the base) are skipped unless
    ``include_fixed_links``.  Every surface point lies in a sphere of its link.
    """
    if isinstance(max_spheres, bool) or not isinstance(max_spheres, int) or max_spheres < 1:
        raise ConfigError(f"max_spheres must be an integer >= 1, got {max_spheres!r}")
    if not (math.isfinite(spheres_per_aspect) and spheres_per_aspect > 0.0):
        raise ConfigError(f"spheres_per_aspect must be > 0, got {spheres_per_aspect}")
    keep = [include_fixed_links or (0 <= obj.parentFrame < model.nframes
                                    and model.frames[obj.parentFrame].parentJoint != 0)
            for obj in geometry_model.geometryObjects]
    if not any(keep):
        raise ConfigError("default spheres: the model has no collision geometry on a moving link")
    if sum(keep) > max_spheres:
        raise ConfigError(f"default spheres: max_spheres {max_spheres} is below the number of collision "
                          f"objects ({sum(keep)})")
    surfaces = collision_surfaces(model, geometry_model, spacing)
    objects = [surface for surface, wanted in zip(surfaces, keep) if wanted]
    counts = [1 if o.shape == "sphere" else slab_count(o.points, spheres_per_aspect, MAX_SPHERES_PER_OBJECT)
              for o in objects]
    while sum(counts) > max_spheres:
        counts[int(np.argmax(counts))] -= 1
    spheres = []
    for surface, count in zip(objects, counts):
        for centre, radius in slab_spheres(surface.points, count):
            spheres.append(CollisionSphere(surface.link, tuple(float(c) for c in centre), radius))
    return tuple(spheres)
