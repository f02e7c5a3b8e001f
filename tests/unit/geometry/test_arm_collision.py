"""Sphere-obstacle pair distances: exact vs brute force, Jacobians vs finite differences, ordering."""

import numpy as np
import pinocchio as pin
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.geometry.arm_spheres import CollisionSphere, SphereModel
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere, rotation_from_rpy
from svmpc.systems.robot_descriptions import load_urdf_model, robot_description

from derivative_checks import numeric_jacobian

OBSTACLES = (
    OrientedBox((0.5, -0.3, 0.3), (0.1, 0.15, 0.2), rotation_from_rpy(0.2, 0.1, 0.4)),
    Cylinder.vertical((0.45, 0.35), 0.08, 0.0, 0.6),
    Sphere((0.35, 0.0, 0.8), 0.1),
    Capsule((-0.4, 0.3, 0.2), (-0.3, -0.3, 0.5), 0.05),
    HalfSpace.table_top(-0.05),
)


@pytest.fixture(scope="module")
def collision():
    description = robot_description("panda")
    full = load_urdf_model(description)
    model = pin.buildReducedModel(full, [full.getJointId(j) for j in description.tool_joints], pin.neutral(full))
    spheres = [CollisionSphere(link, center, radius) for link, center, radius in (
        ("panda_link2", (0.0, -0.1, 0.0), 0.08), ("panda_link3", (0.04, 0.0, -0.06), 0.07),
        ("panda_link4", (-0.04, 0.05, 0.0), 0.07), ("panda_link5", (0.0, 0.05, -0.15), 0.06),
        ("panda_link7", (0.0, 0.0, 0.08), 0.05), ("panda_hand", (0.0, 0.0, 0.1), 0.0))]
    return ArmCollision(SphereModel(model, spheres), OBSTACLES)


def _sphere_surface(center, radius, count):
    u = np.random.default_rng(5).normal(size=(count, 3))
    return center + radius * u / np.linalg.norm(u, axis=1, keepdims=True)


def test_pair_distances_are_obstacle_distance_minus_radius(collision):
    q = np.linspace(-0.8, 0.9, 7)
    d = collision.pair_distances(q)
    centers = collision.spheres.centers(q)
    radii = collision.spheres.radii()
    assert d.shape == (6, len(OBSTACLES))
    for o, shape in enumerate(OBSTACLES):
        assert np.allclose(d[:, o], shape.signed_distance(centers) - radii, atol=1e-15)
    flat, rows = collision.pair_distances_and_jacobians(q)
    assert np.array_equal(flat, d.reshape(-1)) and rows.shape == (6 * len(OBSTACLES), 7)


def test_separated_pairs_match_brute_force_sphere_obstacle_distance(collision):
    """For a separated pair, the distance between the sphere's surface and the obstacle (dense samples)."""
    rng = np.random.default_rng(3)
    model = collision.spheres.model
    checked = 0
    for q in rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(6, 7)):
        d = collision.pair_distances(q)
        centers, radii = collision.spheres.centers(q), collision.spheres.radii()
        for s in range(len(radii)):
            if radii[s] == 0.0:
                surface = centers[s][None]
            else:
                surface = _sphere_surface(centers[s], radii[s], 20_000)
            for o, shape in enumerate(OBSTACLES):
                if d[s, o] <= 0.0:
                    continue
                brute = shape.signed_distance(surface).min()
                assert brute >= d[s, o] - 1e-12 and brute - d[s, o] < 2e-3 * max(radii[s], 1e-3) + 1e-12
                checked += 1
    assert checked > 50


def test_jacobians_match_finite_differences(collision):
    rng = np.random.default_rng(4)
    model = collision.spheres.model
    for q in rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(5, 7)):
        d, rows = collision.pair_distances_and_jacobians(q)
        fd = numeric_jacobian(lambda qq: collision.pair_distances(qq).reshape(-1), q, step=1e-6)
        smooth = np.abs(fd - rows).max(axis=1) < 1e-6
        assert smooth.mean() > 0.95
        value, gradient = collision.min_distance_and_gradient(q)
        best = int(np.argmin(d))
        assert value == d[best] and np.array_equal(gradient, rows[best])
        s, o, closest = collision.closest_pair(q)
        assert closest == value and s * len(OBSTACLES) + o == best


def test_rows_are_gradient_times_sphere_jacobian(collision):
    q = np.array([0.3, -0.4, 0.2, -1.8, 0.1, 1.2, 0.5])
    _, rows = collision.pair_distances_and_jacobians(q)
    centers, jac = collision.spheres.centers_and_jacobians(q)
    k = len(OBSTACLES)
    for o, shape in enumerate(OBSTACLES):
        _, g = shape.signed_distance_and_gradient(centers)
        assert np.allclose(rows[o::k], np.einsum("si,sin->sn", g, jac), atol=1e-13)


def test_needs_obstacles(collision):
    with pytest.raises(ConfigError):
        ArmCollision(collision.spheres, ())
    with pytest.raises(ConfigError):
        ArmCollision(collision.spheres, ("box",))


def test_sphere_figure_is_written(collision, tmp_path):
    from svmpc.plots.arm_sphere_figures import plot_arm_spheres

    path = tmp_path / "spheres.png"
    plot_arm_spheres(collision.spheres, np.zeros(7), OBSTACLES, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _pair_distances_per_obstacle(collision, q):
    """pair_distances with one call per obstacle (the fused path's reference)."""
    centers = collision.spheres.centers(q).T
    out = np.empty((collision.spheres.size, len(collision.obstacles)))
    for o, shape in enumerate(collision.obstacles):
        out[:, o] = shape._distance(centers)
    return out - collision.spheres.radii()[:, None]


def _pair_distances_along_per_obstacle(collision, configurations):
    """pair_distances_along with one call per obstacle (the fused path's reference)."""
    m, k = collision.spheres.size, len(collision.obstacles)
    centers = collision.spheres.centers_along(configurations)
    count = centers.shape[1] // m
    out = np.empty((count * m, k))
    for o, shape in enumerate(collision.obstacles):
        out[:, o] = shape._distance(centers)
    return out.reshape(count, m, k) - collision.spheres.radii()[None, :, None]


@pytest.mark.parametrize("kinds", [(0,), (1,), (2,), (3,), (4,), (0, 1, 2, 3, 4), (4, 2, 2, 0, 3, 1, 0)])
def test_fused_path_equals_per_obstacle_path(collision, kinds):
    """The fused kernel (all obstacles in one expression) gives the per-obstacle values to 1e-12."""
    fused = ArmCollision(collision.spheres, [OBSTACLES[k] for k in kinds])
    rng = np.random.default_rng(11)
    model = collision.spheres.model
    qs = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(40, 7))
    for q in qs:
        d, rows = fused.pair_distances_and_jacobians(q)
        d_ref, rows_ref = fused.pair_distances_and_jacobians_reference(q)
        assert d.shape == d_ref.shape and rows.shape == rows_ref.shape
        assert np.abs(d - d_ref).max() <= 1e-12 and np.abs(rows - rows_ref).max() <= 1e-12
        assert np.abs(fused.pair_distances(q) - _pair_distances_per_obstacle(fused, q)).max() <= 1e-12
    along, along_ref = fused.pair_distances_along(qs[:6]), _pair_distances_along_per_obstacle(fused, qs[:6])
    assert along.shape == along_ref.shape and np.abs(along - along_ref).max() <= 1e-12


class _Shifted:
    """A solid shape the fused kernel does not know (duck-typed): a sphere's distance, shifted."""

    def __init__(self, shape):
        self.shape = shape

    def signed_distance_and_gradient(self, points):
        return self.shape.signed_distance_and_gradient(points)

    def _distance(self, p):
        return self.shape._distance(p)

    def _distance_and_gradient(self, p):
        return self.shape._distance_and_gradient(p)


def test_fused_path_keeps_other_shapes_in_their_place(collision):
    obstacles = [OBSTACLES[0], _Shifted(Sphere((0.1, 0.2, 0.5), 0.1)), OBSTACLES[1], OBSTACLES[4]]
    mixed = ArmCollision(collision.spheres, obstacles)
    for q in np.random.default_rng(12).uniform(-1.5, 1.5, size=(10, 7)):
        d, rows = mixed.pair_distances_and_jacobians(q)
        d_ref, rows_ref = mixed.pair_distances_and_jacobians_reference(q)
        assert np.abs(d - d_ref).max() <= 1e-12 and np.abs(rows - rows_ref).max() <= 1e-12


def test_fused_kernel_matches_shapes_at_degenerate_points():
    """Centres, axes, segments, faces and corners: the fused values and gradients are the shapes' own."""
    from svmpc.geometry.arm_collision import _families

    shapes = (OrientedBox((0.5, -0.3, 0.3), (0.1, 0.15, 0.2), rotation_from_rpy(0.2, 0.1, 0.4)),
              OrientedBox((0.0, 0.0, 0.0), (0.1, 0.1, 0.1)), Sphere((0.35, 0.0, 0.8), 0.1),
              Capsule((-0.4, 0.3, 0.2), (-0.3, -0.3, 0.5), 0.05), Capsule((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.1),
              Cylinder.vertical((0.45, 0.35), 0.08, 0.0, 0.6), Cylinder((0.0, 0.0, 0.0), (1.0, 1.0, 0.0), 0.1, 0.2),
              HalfSpace.table_top(-0.05), HalfSpace((1.0, 0.2, 0.0), 0.3))
    points = [np.zeros(3), (0.1, 0.1, 0.1), (0.1, 0.0, 0.0), (0.5, 0.0, 0.0), (0.35, 0.0, 0.8), (-0.4, 0.3, 0.2),
              (-0.35, 0.0, 0.35), (0.45, 0.35, 0.3), (0.45, 0.35, 0.6), (0.53, 0.35, 0.6), (0.45, 0.35, -0.1),
              (0.0, 0.0, -0.05), (0.3, 0.0, 0.0), (0.05, 0.05, 0.0), (0.2, 0.0, 0.0)]
    rng = np.random.default_rng(13)
    p = np.vstack([np.array(points, dtype=float), rng.uniform(-1.0, 1.0, size=(200, 3))]).T
    (index, kernel), = _families(shapes)
    distance, gradient = kernel.distance_and_gradient(p)
    assert np.array_equal(index, np.arange(len(shapes)))
    for o, shape in enumerate(shapes):
        d_ref, g_ref = shape._distance_and_gradient(p)
        assert np.abs(distance[o] - d_ref).max() <= 1e-12, shape
        assert np.abs(gradient[o] - g_ref).max() <= 1e-12, shape
        assert np.abs(kernel.distance(p)[o] - d_ref).max() <= 1e-12
