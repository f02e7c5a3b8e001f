"""Surface points of a robot's collision geometry, each object in its URDF link's frame.

A pinocchio GeometryModel (``pin.buildGeomFromUrdf(..., pin.COLLISION)``)
holds coal objects: meshes (BVH models, whose vertices and triangles coal
loaded) and primitives (box, sphere, cylinder, capsule, cone, ellipsoid,
convex).  :func:`collision_surfaces` turns each object into points on its
surface: a mesh's vertices plus points on its triangles no farther apart than
``spacing``, a primitive's surface sampled analytically.  Points are
expressed in the frame of the URDF link that carries the object (the
object's ``parentFrame``), so they stay valid on a model reduced with
``pin.buildReducedModel`` (which moves placements, not link frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from svmpc.errors import ConfigError

DEFAULT_SPACING = 0.01  # m between surface samples
BOUND_TOLERANCE = 1e-6  # m: slack on a referee's lower bounds (GJK/EPA's tolerance) before a pair is skipped


def convex_hull(vertices: np.ndarray) -> coal.ConvexBase:
    """The convex hull of a mesh's vertices (coal's qhull): it holds the mesh, so bounds its distances below."""
    points = coal.StdVec_Vec3s()
    for point in vertices:
        points.append(point)
    return coal.ConvexBase.convexHull(points, False, "")


@dataclass(frozen=True)
class CollisionSurface:
    """Points on one collision object's surface, in its link's frame.

    ``vertices`` are the object's own points (a mesh's vertices, a primitive's
    corners or rim samples); ``points`` add samples on the faces between them.
    """

    link: str
    object_name: str
    shape: str
    vertices: np.ndarray
    points: np.ndarray


def _fibonacci_sphere(count: int) -> np.ndarray:
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = math.pi * (1.0 + math.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _box_surface(half: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float) * half
    faces = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        nu, nv = (max(int(math.ceil(2 * half[a] / spacing)), 1) + 1 for a in (u, v))
        gu, gv = np.meshgrid(np.linspace(-half[u], half[u], nu), np.linspace(-half[v], half[v], nv))
        for side in (-1.0, 1.0):
            face = np.zeros((gu.size, 3))
            face[:, axis], face[:, u], face[:, v] = side * half[axis], gu.ravel(), gv.ravel()
            faces.append(face)
    return corners, np.vstack([corners] + faces)


def _circle(radius: float, spacing: float) -> np.ndarray:
    n = max(int(math.ceil(2 * math.pi * radius / spacing)), 8)
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([radius * np.cos(t), radius * np.sin(t)])


def _cylinder_surface(radius: float, half_length: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Surface of a solid cylinder along z: rims, sides and caps."""
    ring = _circle(radius, spacing)
    rims = np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in (-half_length, half_length)])
    zs = np.linspace(-half_length, half_length, max(int(math.ceil(2 * half_length / spacing)), 1) + 1)
    side = np.vstack([np.column_stack([ring, np.full(len(ring), z)]) for z in zs])
    caps = []
    for rr in np.linspace(0.0, radius, max(int(math.ceil(radius / spacing)), 1) + 1)[:-1]:
        disc = _circle(rr, spacing) if rr > 0 else np.zeros((1, 2))
        caps += [np.column_stack([disc, np.full(len(disc), z)]) for z in (-half_length, half_length)]
    return rims, np.vstack([side] + caps)


def _capsule_surface(radius: float, half_length: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    _, side = _cylinder_surface(radius, half_length, spacing)
    side = side[np.isclose(np.hypot(side[:, 0], side[:, 1]), radius)]
    count = max(int(4 * math.pi * radius * radius / (spacing * spacing)), 32)
    ball = _fibonacci_sphere(count) * radius
    caps = np.vstack([ball[ball[:, 2] >= 0] + (0, 0, half_length), ball[ball[:, 2] < 0] - (0, 0, half_length)])
    extremes = np.array([[0.0, 0.0, half_length + radius], [0.0, 0.0, -half_length - radius]])
    return np.vstack([side, extremes]), np.vstack([side, caps, extremes])


def _cone_surface(radius: float, half_length: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """coal's cone: base disc of ``radius`` at z = -half_length, apex at +half_length."""
    ring = _circle(radius, spacing)
    base = np.column_stack([ring, np.full(len(ring), -half_length)])
    apex = np.array([[0.0, 0.0, half_length]])
    ts = np.linspace(0.0, 1.0, max(int(math.ceil(2 * half_length / spacing)), 1) + 1)
    side = np.vstack([(1 - t) * base + t * apex for t in ts])
    return np.vstack([base, apex]), side


def _triangle_samples(vertices: np.ndarray, triangles: np.ndarray, spacing: float) -> np.ndarray:
    """Points on every triangle on a barycentric grid whose step is at most ``spacing`` along each edge."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=0)
    steps = np.maximum(np.ceil(longest / spacing).astype(int), 1)
    out = [vertices]
    for k in np.unique(steps):
        if k == 1:
            continue
        pick = steps == k
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = (i + j) <= k
        wb, wc = i[keep] / k, j[keep] / k
        wa = 1.0 - wb - wc
        pts = wa[None, :, None] * a[pick, None] + wb[None, :, None] * b[pick, None] + wc[None, :, None] * c[pick, None]
        out.append(pts.reshape(-1, 3))
    samples = np.vstack(out[1:]) if len(out) > 1 else np.zeros((0, 3))
    # one sample per cell of side spacing / 2 (long thin triangles oversample), the vertices all kept
    _, first = np.unique(np.floor(samples / (0.5 * spacing)).astype(np.int64), axis=0, return_index=True)
    return np.vstack([vertices, samples[np.sort(first)]])


def _object_points(geometry, spacing: float, name: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(shape name, vertices, surface points) in the object's own frame."""
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.array(geometry.vertices(), dtype=float).reshape(-1, 3)
        triangles = np.array([[t[0], t[1], t[2]] for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))],
                             dtype=int).reshape(-1, 3)
        return "mesh", vertices, _triangle_samples(vertices, triangles, spacing)
    if isinstance(geometry, coal.Box):
        return ("box", *_box_surface(np.array(geometry.halfSide, dtype=float), spacing))
    if isinstance(geometry, coal.Sphere):
        count = max(int(4 * math.pi * geometry.radius ** 2 / spacing ** 2), 32)
        points = _fibonacci_sphere(count) * geometry.radius
        return "sphere", points, points
    if isinstance(geometry, coal.Capsule):
        return ("capsule", *_capsule_surface(geometry.radius, geometry.halfLength, spacing))
    if isinstance(geometry, coal.Cylinder):
        return ("cylinder", *_cylinder_surface(geometry.radius, geometry.halfLength, spacing))
    if isinstance(geometry, coal.Cone):
        return ("cone", *_cone_surface(geometry.radius, geometry.halfLength, spacing))
    if isinstance(geometry, coal.Ellipsoid):
        radii = np.array(geometry.radii, dtype=float)
        count = max(int(4 * math.pi * radii.max() ** 2 / spacing ** 2), 32)
        points = _fibonacci_sphere(count) * radii
        return "ellipsoid", points, points
    if isinstance(geometry, coal.ConvexBase):
        points = np.array(geometry.points(), dtype=float).reshape(-1, 3)
        return "convex", points, points
    raise ConfigError(f"collision object {name}: geometry {type(geometry).__name__} is not supported")


def collision_surfaces(model: pin.Model, geometry_model: pin.GeometryModel,
                       spacing: float = DEFAULT_SPACING) -> tuple[CollisionSurface, ...]:
    """Surface points of every collision object, in the frame of the link that carries it.

    ``geometry_model`` must belong to ``model`` (built from the same URDF, or
    reduced together with it by ``pin.buildReducedModel``).
    """
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ConfigError(f"collision surface spacing must be > 0, got {spacing}")
    surfaces = []
    for obj in geometry_model.geometryObjects:
        if not 0 <= obj.parentFrame < model.nframes:
            raise ConfigError(f"collision object {obj.name}: its frame is not in the model "
                              "(geometry built for another model?)")
        frame = model.frames[obj.parentFrame]
        shape, vertices, points = _object_points(obj.geometry, spacing, obj.name)
        # coal applied the URDF's mesh scale when it loaded the mesh; placements are in the parent joint's frame
        in_link = frame.placement.inverse() * obj.placement  # object frame -> link frame
        rotation, translation = in_link.rotation, in_link.translation
        surfaces.append(CollisionSurface(frame.name, obj.name, shape, vertices @ rotation.T + translation,
                                         points @ rotation.T + translation))
    return tuple(surfaces)
