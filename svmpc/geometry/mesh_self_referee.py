"""The referee of self-collision: the URDF's collision meshes of link pairs that can touch, through coal.

:class:`MeshSelfReferee` checks every pair of the URDF's collision objects
(``pin.buildGeomFromUrdf(..., COLLISION)``, the base's included) whose links the
self-collision rule keeps (:class:`~svmpc.geometry.self_collision.SelfPairRule`:
not on the same body, not disabled by the SRDF, or, without an SRDF, not
adjacent), less the pairs in contact at every one of a seeded sample of
configurations (they touch by construction, e.g. meshes that overlap at a joint;
reported, not checked).  It is the judge of the spheres' self-collision check, so it
does not use the spheres.

Distance: coal's distance between the two objects, <= 0 when they touch or
overlap (between two meshes coal reports 0, no depth; a primitive such as the
Panda's finger boxes against a mesh can read negative); a pair is in contact
when its distance is <= 0, which is also what ``pin.computeCollisions`` says.
:meth:`MeshSelfReferee.min_distance_below` is exact but skips pairs that cannot
hold the minimum, bounded below first by their bounding balls, then by their
convex hulls (a hull holds its mesh).
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.geometry.collision_meshes import BOUND_TOLERANCE, convex_hull
from svmpc.geometry.self_collision import SelfPairRule
from svmpc.systems.srdf_files import LinkPair, link_pair

DEFAULT_MESH_SAMPLES = 200  # configurations of the always-in-contact test of the mesh pairs


class MeshSelfReferee:
    """Signed distances between the URDF collision objects of link pairs that the self-collision rule keeps."""

    def __init__(self, model: pin.Model, geometry: pin.GeometryModel, rule: SelfPairRule,
                 lower: np.ndarray, upper: np.ndarray, samples: int = DEFAULT_MESH_SAMPLES,
                 where: str = "mesh self referee") -> None:
        self.model = model
        objects = list(geometry.geometryObjects)
        self.links = [model.frames[obj.parentFrame].name for obj in objects]
        candidates = [(a, b) for a in range(len(objects)) for b in range(a + 1, len(objects))
                      if rule.link_reason(model, self.links[a], objects[a].parentJoint,
                                          self.links[b], objects[b].parentJoint) is None]
        if not candidates:
            raise ConfigError(f"{where}: no pair of collision objects on links that can touch")
        self.geometry = pin.GeometryModel()
        for obj in objects:
            self.geometry.addGeometryObject(pin.GeometryObject(obj))
        self._shapes = [obj.geometry for obj in objects]
        self._hulls: list[coal.CollisionGeometry] = []
        centres, radii = [], []
        for shape in self._shapes:
            shape.computeLocalAABB()
            centres.append(np.array(shape.aabb_center, dtype=float))
            radii.append(float(shape.aabb_radius))
            if isinstance(shape, coal.BVHModelBase):
                self._hulls.append(convex_hull(np.array(shape.vertices(), dtype=float).reshape(-1, 3)))
            else:
                self._hulls.append(shape)
        self._centres, self._radii = np.array(centres), np.array(radii)
        self._joints = np.array([obj.parentJoint for obj in objects])
        self._local = np.array([obj.placement.homogeneous for obj in objects])
        self._data = model.createData()
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._collide_request = coal.CollisionRequest()
        self.pairs = np.array(candidates, dtype=int)
        always = self._always_in_contact(np.asarray(lower, dtype=float), np.asarray(upper, dtype=float), samples)
        self.always_in_contact: tuple[LinkPair, ...] = tuple(sorted(
            {link_pair(self.links[a], self.links[b]) for a, b in self.pairs[always]}))
        self.pairs = self.pairs[~always]
        if len(self.pairs) == 0:
            raise ConfigError(f"{where}: every pair of collision objects is in contact at every sample")
        for a, b in self.pairs:
            self.geometry.addCollisionPair(pin.CollisionPair(int(a), int(b)))
        self._geometry_data = pin.GeometryData(self.geometry)

    @property
    def pair_count(self) -> int:
        """The checked pairs of collision objects."""
        return len(self.pairs)

    def pair_links(self) -> list[LinkPair]:
        return [(self.links[a], self.links[b]) for a, b in self.pairs]

    def _configuration(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"mesh self referee: q must be {self.model.nq} finite numbers, got shape {q.shape}")
        return q

    def _placements(self, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self._data, self._configuration(q))
        joints = np.array([self._data.oMi[int(j)].homogeneous for j in range(self.model.njoints)])
        return joints[self._joints] @ self._local

    def _transform(self, placement: np.ndarray) -> coal.Transform3s:
        return coal.Transform3s(placement[:3, :3], placement[:3, 3])

    def _distance(self, a: int, b: int, placements: np.ndarray, hull: bool = False) -> float:
        shapes = self._hulls if hull else self._shapes
        return float(coal.distance(shapes[a], self._transform(placements[a]), shapes[b],
                                   self._transform(placements[b]), self._request, coal.DistanceResult()))

    def _always_in_contact(self, lower: np.ndarray, upper: np.ndarray, samples: int) -> np.ndarray:
        """Pairs in contact (coal's collision query) at every one of ``samples`` seeded configurations."""
        if lower.shape != (self.model.nq,) or upper.shape != lower.shape or not np.all(np.isfinite(upper - lower)):
            raise ConfigError(f"mesh self referee: the samples need finite joint ranges for {self.model.nq} joints")
        always = np.ones(len(self.pairs), dtype=bool)
        rng = np.random.default_rng(0)
        for q in rng.uniform(lower, upper, size=(int(samples), self.model.nq)):
            placements = self._placements(q)
            for k in np.flatnonzero(always):
                a, b = self.pairs[k]
                result = coal.CollisionResult()
                always[k] = coal.collide(self._shapes[a], self._transform(placements[a]), self._shapes[b],
                                         self._transform(placements[b]), self._collide_request, result) > 0
            if not always.any():
                break
        return always

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(pairs,) distances at q, every pair computed (m; <= 0: in contact)."""
        placements = self._placements(q)
        return np.array([self._distance(int(a), int(b), placements) for a, b in self.pairs])

    def in_contact(self, q: np.ndarray) -> bool:
        """Whether coal's collision query (``pin.computeCollisions``) finds a checked pair in contact at q."""
        return bool(pin.computeCollisions(self.model, self._data, self.geometry, self._geometry_data,
                                          self._configuration(q), True))

    def min_distance(self, q: np.ndarray) -> float:
        """The smallest distance over the checked pairs at q (m; <= 0: in contact)."""
        return self.min_distance_below(q, math.inf)

    def closest(self, q: np.ndarray) -> tuple[float, str, str]:
        """(smallest distance, link, link) at q."""
        distance, k = self._search(q, math.inf)
        a, b = self.pair_links()[k]
        return distance, a, b

    def min_distance_below(self, q: np.ndarray, ceiling: float) -> float:
        """min(the smallest distance at q, ``ceiling``); pairs that cannot go below ``ceiling`` are skipped."""
        return self._search(q, ceiling)[0]

    def _search(self, q: np.ndarray, ceiling: float) -> tuple[float, int]:
        placements = self._placements(q)
        centres = np.einsum("oij,oj->oi", placements[:, :3, :3], self._centres) + placements[:, :3, 3]
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        balls = np.linalg.norm(centres[a] - centres[b], axis=1) - self._radii[a] - self._radii[b]
        best, where = ceiling, -1
        hulls: list[tuple[float, int]] = []
        for k in np.argsort(balls):
            if balls[k] - BOUND_TOLERANCE >= best:
                break
            hulls.append((self._distance(int(a[k]), int(b[k]), placements, hull=True), int(k)))
        for bound, k in sorted(hulls):
            if bound - BOUND_TOLERANCE >= best:
                break
            distance = self._distance(int(a[k]), int(b[k]), placements)
            if distance < best:
                best, where = distance, k
        if not math.isfinite(best):
            raise ConfigError("mesh self referee: coal returned no finite distance")
        return best, where
