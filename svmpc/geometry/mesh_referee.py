"""A stricter referee for the arm study: the URDF's collision meshes against the obstacles, through coal.

The controller plans with collision spheres (or one end-effector point,
:mod:`svmpc.geometry.arm_collision`); judging a rollout by that same model
cannot see what the model leaves out.  :class:`MeshReferee` measures the
distance between every collision object of the URDF's ``<collision>`` tags
(pinocchio's ``buildGeomFromUrdf(..., COLLISION)``: meshes as coal BVH
models, primitives as coal shapes) and every obstacle of the scenario, each
obstacle a coal primitive fixed in the world, with coal's distance queries
(``pin.computeDistances``).

Signed distance: apart, coal's distance between the mesh and the obstacle
(exact for the mesh's triangles).  In contact coal's distance is negative,
but for a mesh its magnitude is not a depth (the traversal stops at a
penetrating triangle: a link 5 cm inside an obstacle can read -2 mm), so the
referee reports the smaller of coal's value and the signed distance of the
mesh's deepest vertex (the obstacle's exact signed distance,
:mod:`svmpc.geometry.solid_shapes`): negative exactly when coal finds
contact, at least as deep as the deepest vertex.  An obstacle wholly inside
a hollow mesh, touching no triangle, is not seen (meshes are surfaces).

Objects on links that cannot move (fixed before the first actuated joint, such
as the base) are skipped: their distance to a fixed obstacle is a property of
the scenario, not of a rollout.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import SolidFamily
from svmpc.geometry.collision_meshes import BOUND_TOLERANCE, convex_hull
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, SolidShape, Sphere

if TYPE_CHECKING:
    from svmpc.geometry.mesh_self_referee import MeshSelfReferee


def _rotation_to(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit ``axis`` (coal's cylinders and capsules lie along z)."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - helper.dot(axis) * axis
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(axis, x), axis])


def obstacle_geometry(shape: SolidShape) -> tuple[coal.CollisionGeometry, pin.SE3]:
    """The coal primitive of a scenario obstacle and its placement in the world."""
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius), pin.SE3(np.eye(3), np.array(shape.center))
    if isinstance(shape, OrientedBox):
        x, y, z = (2.0 * h for h in shape.half_extents)
        return coal.Box(x, y, z), pin.SE3(np.array(shape.rotation), np.array(shape.center))
    if isinstance(shape, Cylinder):
        return (coal.Cylinder(shape.radius, 2.0 * shape.half_length),
                pin.SE3(_rotation_to(np.array(shape.axis)), np.array(shape.center)))
    if isinstance(shape, Capsule):
        start, end = np.array(shape.start), np.array(shape.end)
        return (coal.Capsule(shape.radius, float(np.linalg.norm(end - start))),
                pin.SE3(_rotation_to(end - start), 0.5 * (start + end)))
    if isinstance(shape, HalfSpace):  # coal's halfspace is {n . x <= d}: the failure region
        return coal.Halfspace(np.array(shape.normal), shape.offset), pin.SE3.Identity()
    raise ConfigError(f"mesh referee: {type(shape).__name__} obstacles are not supported")


class MeshReferee:
    """Signed distances between the URDF's collision meshes of the moving links and the obstacles.

    Built on the arm's (reduced) model and a GeometryModel of that model (the
    URDF's collision geometry placed by its link frames), so ``q`` is the arm's
    controlled configuration.  Collision objects on links fixed before the first
    actuated joint are skipped.

    :meth:`min_distance` and :meth:`closest` are exact (the minimum of coal's
    mesh-obstacle distances over every pair) but skip pairs that cannot hold the
    minimum: each pair's distance is bounded below by its bounding ball's (the
    obstacle's signed distance of the ball's centre less its radius), then by
    its mesh's convex hull's (the hull holds the mesh), and coal's mesh distance
    is computed only for pairs whose bounds are below the best so far.
    :meth:`distances` computes every pair (``pin.computeDistances``).
    """

    def __init__(self, model: pin.Model, geometry: pin.GeometryModel,
                 obstacles: tuple[SolidShape, ...] | list[SolidShape], where: str = "mesh referee",
                 self_referee: "MeshSelfReferee | None" = None) -> None:
        """``self_referee``: the meshes' self-collision referee too (svmpc.geometry.mesh_self_referee; None:
        obstacles only); the methods here are the mesh-obstacle pairs."""
        self.self_referee = self_referee
        obstacles = tuple(obstacles)
        if not obstacles:
            raise ConfigError(f"{where}: the mesh referee needs at least one obstacle")
        moving = [obj for obj in geometry.geometryObjects if obj.parentJoint > 0]
        if not moving:
            raise ConfigError(f"{where}: the URDF has no collision geometry on a moving link "
                              "(no <collision> tags): the mesh referee has nothing to check")
        self.model = model
        self.obstacles = obstacles
        referee = pin.GeometryModel()
        self.links: list[str] = []
        self._hulls: list[coal.CollisionGeometry | None] = []  # a mesh's convex hull, None for a primitive
        self._vertices: list[np.ndarray | None] = []  # a mesh's vertices in its object frame
        centres, radii = [], []
        for obj in moving:
            referee.addGeometryObject(pin.GeometryObject(obj))
            self.links.append(model.frames[obj.parentFrame].name)
            shape = obj.geometry
            shape.computeLocalAABB()
            centres.append(np.array(shape.aabb_center, dtype=float))
            radii.append(float(shape.aabb_radius))
            hull, vertices = None, None
            if isinstance(shape, coal.BVHModelBase):
                vertices = np.array(shape.vertices(), dtype=float).reshape(-1, 3)
                hull = convex_hull(vertices)
            self._hulls.append(hull)
            self._vertices.append(vertices)
        self._radii = np.array(radii)
        # each object's placement in its joint's frame (4 x 4), and its bounding ball's centre (object frame)
        self._joints, self._joint_of = np.unique([obj.parentJoint for obj in moving], return_inverse=True)
        self._local = np.array([obj.placement.homogeneous for obj in moving])
        self._centres = np.array(centres)
        self._family = SolidFamily(list(obstacles))  # every obstacle's signed distance in one call
        count = referee.ngeoms
        self._obstacle_geometry = []
        for index, shape in enumerate(obstacles):
            primitive, placement = obstacle_geometry(shape)
            referee.addGeometryObject(pin.GeometryObject(f"obstacle_{index}", 0, 0, placement, primitive))
            self._obstacle_geometry.append((primitive, coal.Transform3s(placement.rotation, placement.translation)))
        for robot_object in range(count):
            for index in range(len(obstacles)):
                referee.addCollisionPair(pin.CollisionPair(robot_object, count + index))
        self.geometry = referee
        self._data = model.createData()
        self._geometry_data = pin.GeometryData(referee)
        for request in self._geometry_data.distanceRequests:
            request.enable_signed_distance = True
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._robot_objects = count

    def move_obstacle(self, index: int, shape: SolidShape) -> None:
        """Replace obstacle ``index`` by ``shape`` (a moving obstacle at the time of a substep)."""
        primitive, placement = obstacle_geometry(shape)
        self._obstacle_geometry[index] = (primitive, coal.Transform3s(placement.rotation, placement.translation))
        self.geometry.geometryObjects[self._robot_objects + index].placement = placement
        obstacles = list(self.obstacles)
        obstacles[index] = shape
        self.obstacles = tuple(obstacles)
        self._family = SolidFamily(obstacles)

    @property
    def object_count(self) -> int:
        """The robot's collision objects the referee checks."""
        return len(self.links)

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(objects, obstacles) signed distances at ``q``, every pair computed (m; negative: in contact)."""
        placements = self._placements(q)
        return np.array([[self._pair(robot_object, index, placements[robot_object])
                          for index in range(len(self.obstacles))] for robot_object in range(self.object_count)])

    def in_contact(self, q: np.ndarray) -> bool:
        """Whether coal's collision query (``pin.computeCollisions``) finds any pair in contact at ``q``."""
        return bool(pin.computeCollisions(self.model, self._data, self.geometry, self._geometry_data,
                                          self._configuration(q), False))

    def min_distance(self, q: np.ndarray) -> float:
        """The smallest signed mesh-obstacle distance at ``q`` (m; negative: in contact)."""
        return self.min_distance_below(q, math.inf)

    def min_distance_below(self, q: np.ndarray, ceiling: float) -> float:
        """min(the smallest signed mesh-obstacle distance at ``q``, ``ceiling``): the pairs that cannot go
        below ``ceiling`` are not computed (a running minimum's update)."""
        return self._search(q, ceiling)[0]

    def closest(self, q: np.ndarray) -> tuple[float, str, int]:
        """(smallest signed distance, the link whose mesh it is, the obstacle's index) at ``q``."""
        distance, robot_object, index = self._search(q, math.inf)
        return distance, self.links[robot_object], index

    def _configuration(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"mesh referee: q must be {self.model.nq} finite numbers, got shape {q.shape}")
        return q

    def _placements(self, q: np.ndarray) -> np.ndarray:
        """(objects, 4, 4) world placements of the robot's objects at ``q`` (joint placement x object's)."""
        pin.forwardKinematics(self.model, self._data, self._configuration(q))
        joints = np.array([self._data.oMi[int(j)].homogeneous for j in self._joints])
        return joints[self._joint_of] @ self._local

    def _pair(self, robot_object: int, index: int, placement: np.ndarray) -> float:
        """The pair's signed distance (coal's; in contact the deepest vertex's when that is deeper)."""
        rotation, translation = placement[:3, :3], placement[:3, 3]
        obstacle, at = self._obstacle_geometry[index]
        shape = self.geometry.geometryObjects[robot_object].geometry
        distance = self._distance(shape, coal.Transform3s(rotation, translation), obstacle, at)
        vertices = self._vertices[robot_object]
        if distance < 0.0 and vertices is not None:  # coal's depth for a mesh is not the deepest point's
            world = vertices @ rotation.T + translation
            distance = min(distance, float(self.obstacles[index].signed_distance(world).min()))
        return distance

    def _search(self, q: np.ndarray, ceiling: float) -> tuple[float, int, int]:
        """Branch and bound over the pairs: (min(distance, ceiling), its object, its obstacle).

        Pairs in the order of their bounding balls' bounds until a bound reaches the best distance so
        far: a primitive's distance is computed at once, a mesh's hull distance is kept; then the meshes
        in the order of their hulls' distances until one reaches the best."""
        placements = self._placements(q)
        centres = np.einsum("oij,oj->io", placements[:, :3, :3], self._centres) + placements[:, :3, 3].T
        balls = self._family.distance(centres).T - self._radii[:, None]  # (objects, obstacles)
        best, where = ceiling, (-1, -1)
        k = len(self.obstacles)
        meshes: list[tuple[float, int, int]] = []
        for pair in np.argsort(balls, axis=None):
            robot_object, index = divmod(int(pair), k)
            if balls[robot_object, index] - BOUND_TOLERANCE >= best:
                break
            hull = self._hulls[robot_object]
            if hull is None:
                distance = self._pair(robot_object, index, placements[robot_object])
                if distance < best:
                    best, where = distance, (robot_object, index)
                continue
            rotation, translation = placements[robot_object, :3, :3], placements[robot_object, :3, 3]
            obstacle, at = self._obstacle_geometry[index]
            meshes.append((self._distance(hull, coal.Transform3s(rotation, translation), obstacle, at),
                           robot_object, index))
        for bound, robot_object, index in sorted(meshes):
            if bound - BOUND_TOLERANCE >= best:
                break
            distance = self._pair(robot_object, index, placements[robot_object])
            if distance < best:
                best, where = distance, (robot_object, index)
        if not math.isfinite(best):
            raise ConfigError("mesh referee: coal returned no finite distance")
        return best, where[0], where[1]

    def _distance(self, shape, transform, obstacle, at) -> float:  # type: ignore[no-untyped-def]
        return float(coal.distance(shape, transform, obstacle, at, self._request, coal.DistanceResult()))
