"""How well the default sphere sets fit each shipped arm's collision geometry; the docs figure.

For each robot (tool joints locked at 0): the number of spheres, the share of
collision-mesh vertices and of surface points (a finer 4 mm grid than the
fit's 1 cm one, so points the fit never saw) inside a sphere of their link,
the worst such miss, and the over-cover: how far spheres reach beyond the
convex hull of their link's collision surface, measured along the hull's
facet normals (max over facets of n . c + b + r; for a sphere bulging through
a facet this is exact, elsewhere a lower bound).  Also the share of the
spheres' volume outside the hulls (Monte Carlo, seeded).

Run:  .venv/bin/python benchmarks/arm_sphere_fit.py [--robots panda,ur5] [--figure docs/arm_spheres_panda.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from svmpc.geometry.arm_spheres import SphereModel, default_spheres
from svmpc.geometry.collision_meshes import collision_surfaces
from svmpc.geometry.solid_shapes import Cylinder, HalfSpace, OrientedBox, Sphere, rotation_from_rpy
from svmpc.plots.arm_sphere_figures import plot_arm_spheres
from svmpc.systems.robot_descriptions import (
    available_robots,
    load_collision_model,
    load_urdf_model,
    robot_description,
)

# The figure's scene: a Panda over a table among a box, a cylinder and a sphere.
FIGURE_OBSTACLES = (
    HalfSpace.table_top(0.0),
    OrientedBox((0.55, -0.35, 0.15), (0.08, 0.12, 0.15), rotation_from_rpy(0.0, 0.0, 0.5)),
    Cylinder.vertical((0.5, 0.4), 0.06, 0.0, 0.5),
    Sphere((0.3, 0.05, 0.95), 0.08),
)
FIGURE_POSTURE = (0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8)


def arm(name: str) -> tuple[pin.Model, pin.GeometryModel]:
    """A shipped robot with its tool joints locked at 0, and its collision geometry."""
    description = robot_description(name)
    full = load_urdf_model(description)
    geometry = load_collision_model(description, full)
    if not description.tool_joints:
        return full, geometry
    locked = [full.getJointId(joint) for joint in description.tool_joints]
    return pin.buildReducedModel(full, geometry, locked, pin.neutral(full))


def fit_report(name: str, seed: int) -> dict:
    model, geometry = arm(name)
    spheres = default_spheres(model, geometry)
    fine = collision_surfaces(model, geometry, spacing=0.004)
    rng = np.random.default_rng(seed)
    vertices_in = vertices_all = points_in = points_all = 0
    worst_miss, reach, outside_volume, volume = 0.0, 0.0, 0, 0
    by_link: dict[str, list[np.ndarray]] = {}
    for surface in fine:
        mine = [s for s in spheres if s.link == surface.link]
        if not mine:
            continue  # a fixed link (the base): no spheres by default
        by_link.setdefault(surface.link, []).append(surface.points)
        centres, radii = np.array([s.center for s in mine]), np.array([s.radius for s in mine])
        for cloud, is_vertex in ((surface.vertices, True), (surface.points, False)):
            gap = (np.linalg.norm(cloud[:, None] - centres[None], axis=2) - radii).min(axis=1)
            inside = int((gap <= 1e-12).sum())
            worst_miss = max(worst_miss, float(gap.max()))
            if is_vertex:
                vertices_in, vertices_all = vertices_in + inside, vertices_all + len(cloud)
            else:
                points_in, points_all = points_in + inside, points_all + len(cloud)
    for link, clouds in by_link.items():
        hull = ConvexHull(np.vstack(clouds))
        normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
        for s in (s for s in spheres if s.link == link):
            centre = np.array(s.center)
            reach = max(reach, float((normals @ centre + offsets).max() + s.radius))
            samples = centre + s.radius * np.cbrt(rng.random((2000, 1))) * _directions(rng, 2000)
            outside_volume += int(((samples @ normals.T + offsets) > 0).any(axis=1).sum())
            volume += 2000
    return {"robot": name, "nv": model.nv, "spheres": len(spheres), "links": len(by_link),
            "vertices": f"{vertices_in}/{vertices_all}", "surface points": f"{points_in}/{points_all}",
            "worst miss mm": worst_miss * 1e3, "max reach beyond hull mm": reach * 1e3,
            "sphere volume outside hull %": 100.0 * outside_volume / volume,
            "max radius mm": 1e3 * max(s.radius for s in spheres)}


def _directions(rng: np.random.Generator, count: int) -> np.ndarray:
    u = rng.normal(size=(count, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", default=",".join(available_robots()))
    parser.add_argument("--figure", default=None, help="write the Panda figure (PNG) here")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = [fit_report(name, args.seed) for name in args.robots.split(",")]
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in row.values()) + " |")
    if args.figure:
        model, geometry = arm("panda")
        spheres = SphereModel(model, default_spheres(model, geometry))
        plot_arm_spheres(spheres, np.array(FIGURE_POSTURE), FIGURE_OBSTACLES, Path(args.figure), geometry,
                         title=f"Panda: {spheres.size} default spheres, collision meshes as points")
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
