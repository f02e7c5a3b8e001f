"""A 3-D figure of the arm's collision spheres at one posture, the obstacles, and the meshes they cover."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from svmpc.geometry.arm_spheres import SphereModel
from svmpc.geometry.collision_meshes import collision_surfaces
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere, SolidShape
from svmpc.plots.figure_files import plt, save_figure_atomic

_MESH_POINTS = 6000  # at most this many collision-surface points are drawn (a random subset)


def _unit_sphere(n: int = 14) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1))
    return np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)


def _frame_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _tube(ax, start: np.ndarray, end: np.ndarray, radius: float, colour: str, alpha: float) -> None:
    axis = end - start
    e1, e2 = _frame_basis(axis / np.linalg.norm(axis))
    theta, t = np.meshgrid(np.linspace(0, 2 * np.pi, 28), np.linspace(0.0, 1.0, 2))
    ring = radius * (np.cos(theta)[..., None] * e1 + np.sin(theta)[..., None] * e2)
    surface = start + t[..., None] * axis + ring
    ax.plot_surface(surface[..., 0], surface[..., 1], surface[..., 2], color=colour, alpha=alpha, linewidth=0)


def _obstacle_extent(shape: SolidShape) -> np.ndarray | None:
    """Points bounding a bounded obstacle (None for a half-space)."""
    if isinstance(shape, Sphere):
        return np.array(shape.center) + np.array([[-1.0], [1.0]]) * shape.radius
    if isinstance(shape, OrientedBox):
        return shape.corners()
    if isinstance(shape, Capsule):
        ends = np.array([shape.start, shape.end])
        return np.vstack([ends - shape.radius, ends + shape.radius])
    if isinstance(shape, Cylinder):
        c, a = np.array(shape.center), np.array(shape.axis)
        ends = np.array([c - shape.half_length * a, c + shape.half_length * a])
        return np.vstack([ends - shape.radius, ends + shape.radius])
    return None


def draw_obstacle(ax, shape: SolidShape, centre: np.ndarray, half: float, colour: str = "tab:grey",
                  alpha: float = 0.3) -> None:
    """Draw one obstacle on a 3-D axis (a half-space as a square of half-side ``half`` around the point of
    its plane nearest ``centre``)."""
    if isinstance(shape, Sphere):
        x, y, z = _unit_sphere(20)
        c, r = shape.center, shape.radius
        ax.plot_surface(c[0] + r * x, c[1] + r * y, c[2] + r * z, color=colour, alpha=alpha, linewidth=0)
    elif isinstance(shape, OrientedBox):
        corners = shape.corners()  # index 4 ix + 2 iy + iz for the signs along the box axes
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
        ax.add_collection3d(Poly3DCollection([corners[f] for f in faces], facecolor=colour, alpha=alpha,
                                             edgecolor="dimgray", linewidth=0.6))
    elif isinstance(shape, Capsule):
        a, b = np.array(shape.start), np.array(shape.end)
        _tube(ax, a, b, shape.radius, colour, alpha)
        x, y, z = _unit_sphere(16)
        for c in (a, b):
            ax.plot_surface(c[0] + shape.radius * x, c[1] + shape.radius * y, c[2] + shape.radius * z,
                            color=colour, alpha=alpha, linewidth=0)
    elif isinstance(shape, Cylinder):
        c, a = np.array(shape.center), np.array(shape.axis)
        _tube(ax, c - shape.half_length * a, c + shape.half_length * a, shape.radius, colour, alpha)
    elif isinstance(shape, HalfSpace):
        n = np.array(shape.normal)
        e1, e2 = _frame_basis(n)
        centre = np.asarray(centre, dtype=float)
        centre = centre - (centre @ n - shape.offset) * n  # onto the plane
        s, t = np.meshgrid([-half, half], [-half, half])
        patch = centre + s[..., None] * e1 + t[..., None] * e2
        ax.plot_surface(patch[..., 0], patch[..., 1], patch[..., 2], color="tan", alpha=0.25, linewidth=0)


def plot_arm_spheres(sphere_model: SphereModel, q: np.ndarray, obstacles: Sequence[SolidShape], path: Path,
                     geometry: pin.GeometryModel | None = None, title: str | None = None) -> None:
    """Draw the spheres at posture q (points of radius 0 as dots), the obstacles, and the collision meshes.

    With ``geometry`` (the GeometryModel of ``sphere_model.model``), the
    collision surfaces are drawn as light points so that the fit can be checked
    by eye.  Written to ``path`` as a PNG, atomically.
    """
    model, data = sphere_model.model, sphere_model.model.createData()
    q = np.asarray(q, dtype=float)
    centers, radii = sphere_model.centers(q), sphere_model.radii()
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    clouds = [centers - radii[:, None], centers + radii[:, None]]
    if geometry is not None:
        pin.framesForwardKinematics(model, data, q)
        world = []
        for surface in collision_surfaces(model, geometry):
            placement = data.oMf[model.getFrameId(surface.link)]
            world.append(surface.points @ placement.rotation.T + placement.translation)
        points = np.vstack(world)
        if points.shape[0] > _MESH_POINTS:
            points = points[np.random.default_rng(0).choice(points.shape[0], _MESH_POINTS, replace=False)]
        ax.scatter(*points.T, s=1.0, color="black", alpha=0.5, linewidths=0)
        clouds.append(points)
    x, y, z = _unit_sphere()
    for c, r in zip(centers, radii):
        if r == 0.0:
            ax.scatter(*c, s=12, color="tab:red")
        else:
            ax.plot_surface(c[0] + r * x, c[1] + r * y, c[2] + r * z, color="tab:blue", alpha=0.15, linewidth=0)
    clouds += [e for e in map(_obstacle_extent, obstacles) if e is not None]
    lo, hi = np.vstack(clouds).min(axis=0), np.vstack(clouds).max(axis=0)
    for shape in obstacles:
        draw_obstacle(ax, shape, 0.5 * (lo + hi), 0.6 * float(np.max(hi - lo)))
    middle, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * 1.1
    ax.set_xlim(middle[0] - half, middle[0] + half)
    ax.set_ylim(middle[1] - half, middle[1] + half)
    ax.set_zlim(middle[2] - half, middle[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"{sphere_model.size} collision spheres")
    save_figure_atomic(fig, Path(path), dpi=100)
