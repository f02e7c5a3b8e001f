"""3-D failure shapes: exact distances vs brute force, gradients vs finite differences, parsing."""

import math

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry.solid_shapes import (
    Capsule,
    Cylinder,
    HalfSpace,
    OrientedBox,
    Sphere,
    rotation_from_rpy,
    solid_shape_from_table,
)

from derivative_checks import numeric_pointwise_gradient

RNG_SEED = 0


def _shapes():
    return [
        Sphere((0.1, 0.2, 0.3), 0.2),
        OrientedBox((0.1, 0.0, 0.2), (0.1, 0.2, 0.3), rotation_from_rpy(0.3, -0.5, 1.0)),
        Capsule((0.0, 0.0, 0.0), (0.3, 0.1, 0.2), 0.1),
        Cylinder((0.1, 0.1, 0.1), (1.0, 2.0, 3.0), 0.15, 0.2),
        Cylinder.vertical((0.5, -0.2), 0.1, 0.0, 0.6),
        HalfSpace((0.0, 0.3, 1.0), 0.2),
    ]


def _surface_samples(shape, rng, count=30_000):
    """Dense points on the boundary of a bounded shape, in the world."""
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if isinstance(shape, Sphere):
        return np.array(shape.center) + shape.radius * u
    if isinstance(shape, OrientedBox):
        h = np.array(shape.half_extents)
        local = rng.uniform(-1, 1, size=(count, 3)) * h
        axis = rng.integers(0, 3, size=count)
        local[np.arange(count), axis] = np.where(rng.random(count) < 0.5, -1, 1) * h[axis]
        return local @ np.array(shape.rotation).T + np.array(shape.center)
    if isinstance(shape, Capsule):
        a, b = np.array(shape.start), np.array(shape.end)
        e = (b - a) / np.linalg.norm(b - a)
        along = u @ e
        caps = np.where((along < 0)[:, None], a, b) + shape.radius * u  # hemispheres at the ends
        side = u - along[:, None] * e
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        t = rng.random(count)[:, None]
        return np.vstack([caps, a + t * (b - a) + shape.radius * side])
    if isinstance(shape, Cylinder):
        a = np.array(shape.axis)
        e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        phi = rng.uniform(0, 2 * math.pi, count)
        side = rng.random(count) < 0.6
        rr = np.where(side, shape.radius, shape.radius * np.sqrt(rng.random(count)))
        z = np.where(side, rng.uniform(-1, 1, count), np.where(rng.random(count) < 0.5, -1.0, 1.0))
        z *= shape.half_length
        return (np.array(shape.center) + rr[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
                + z[:, None] * a)
    raise AssertionError(shape)


@pytest.mark.parametrize("index", range(5))
def test_distance_outside_matches_brute_force_surface_distance(index):
    shape = _shapes()[index]
    rng = np.random.default_rng(RNG_SEED + index)
    surface = _surface_samples(shape, rng)
    assert np.abs(shape.signed_distance(surface)).max() < 1e-12
    points = np.array(shape.center if hasattr(shape, "center") else shape.start) + rng.uniform(-0.6, 0.6, (200, 3))
    exact = shape.signed_distance(points)
    brute = np.array([np.linalg.norm(surface - p, axis=1).min() for p in points])
    outside = exact > 0
    assert outside.sum() > 100
    # the brute force over samples overestimates by at most the sampling gap (a few mm here)
    gap = brute[outside] - exact[outside]
    assert gap.min() > -1e-12 and gap.max() < 0.02
    # inside: minus the distance to the boundary
    assert np.all(np.abs(-exact[~outside] - brute[~outside]) < 0.02)


@pytest.mark.parametrize("index", range(6))
def test_gradients_are_unit_and_match_finite_differences(index):
    shape = _shapes()[index]
    rng = np.random.default_rng(10 + index)
    points = rng.uniform(-0.6, 0.9, size=(4000, 3))
    d, g = shape.signed_distance_and_gradient(points)
    assert np.allclose(d, shape.signed_distance(points), atol=1e-15, rtol=0)
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
    fd = numeric_pointwise_gradient(shape.signed_distance, points, step=1e-6)
    smooth = np.abs(fd - g).max(axis=1) < 1e-5
    assert smooth.mean() > 0.99  # the rest lie within eps of a kink (medial surfaces, edges)


@pytest.mark.parametrize("index", range(6))
def test_gradient_is_a_valid_one_sided_gradient_at_kinks(index):
    """Along the returned gradient the distance grows at unit rate from any point (kinks included)."""
    shape = _shapes()[index]
    special = []
    if isinstance(shape, Sphere):
        special = [shape.center]
    elif isinstance(shape, OrientedBox):
        special = [shape.center, shape.corners()[0], (shape.corners()[0] + shape.corners()[1]) / 2]
    elif isinstance(shape, Capsule):
        special = [shape.start, shape.end, np.add(shape.start, shape.end) / 2]
    elif isinstance(shape, Cylinder):
        c, a = np.array(shape.center), np.array(shape.axis)
        special = [c, c + shape.half_length * a, c - shape.half_length * a]
    else:
        special = [np.array(shape.normal) * shape.offset]
    points = np.array(special, dtype=float)
    d, g = shape.signed_distance_and_gradient(points)
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)
    step = 1e-7
    ahead = shape.signed_distance(points + step * g)
    assert np.all(ahead - d >= step * (1 - 1e-6) - 1e-15)


def _paper_cylinder_distance(center, radius, z_min, z_max, p):
    """The paper's iiwa cylinder distance, point by point (the former scalar reference): d and dd/dp.

    d_r = ||p_xy - c|| - R, d_z = max(z_min - z, z - z_max); hypot(d_r, d_z) outside both, max otherwise.
    On the axis the radial direction is +x; a tie in z goes to +z."""
    dx, dy = float(p[0]) - center[0], float(p[1]) - center[1]
    rho = math.hypot(dx, dy)
    d_r = rho - radius
    g_r = np.array([dx / rho, dy / rho, 0.0]) if rho > 1e-12 else np.array([1.0, 0.0, 0.0])
    z = float(p[2])
    if z - z_max >= z_min - z:
        d_z, g_z = z - z_max, np.array([0.0, 0.0, 1.0])
    else:
        d_z, g_z = z_min - z, np.array([0.0, 0.0, -1.0])
    if d_r > 0.0 and d_z > 0.0:
        dist = math.hypot(d_r, d_z)
        return dist, (d_r * g_r + d_z * g_z) / dist
    return (d_r, g_r) if d_r >= d_z else (d_z, g_z)


def test_vertical_cylinder_matches_the_paper_cylinder_distance():
    center, radius, z_min, z_max = (0.5, -0.2), 0.1, 0.0, 0.6
    cylinder = Cylinder.vertical(center, radius, z_min, z_max)
    assert cylinder.center == (0.5, -0.2, 0.3) and cylinder.axis == (0.0, 0.0, 1.0) and cylinder.half_length == 0.3
    rng = np.random.default_rng(3)
    points = np.vstack([
        rng.uniform([0.2, -0.5, -0.3], [0.8, 0.1, 0.9], size=(3000, 3)),
        np.column_stack([np.full(5, 0.5), np.full(5, -0.2), [-0.1, 0.0, 0.3, 0.6, 0.8]]),  # on the axis
        np.column_stack([0.5 + 0.1 * np.cos(np.arange(8)), -0.2 + 0.1 * np.sin(np.arange(8)),
                         np.linspace(-0.2, 0.8, 8)]),  # on the radial boundary
    ])
    d, g = cylinder.signed_distance_and_gradient(points)
    for p, dd, gg in zip(points, d, g):
        ref_d, ref_g = _paper_cylinder_distance(center, radius, z_min, z_max, p)
        assert abs(dd - ref_d) <= 1e-12
        assert np.abs(gg - ref_g).max() <= 1e-12


@pytest.mark.parametrize("args, message", [
    (((0.5,), 0.1, 0.0, 1.0), "2 numbers"),
    (((0.5, 0.0), 0.1, 1.0, 1.0), "z_min < z_max"),
    (((0.5, 0.0), 0.1, 0.0, float("inf")), "finite"),
    (((0.5, 0.0), -0.1, 0.0, 1.0), "radius"),
])
def test_bad_vertical_cylinders_are_one_line_config_errors(args, message):
    with pytest.raises(ConfigError, match=message) as info:
        Cylinder.vertical(*args)
    assert "\n" not in str(info.value)


def test_half_space_is_a_table_top():
    table = HalfSpace.table_top(0.4)
    d, g = table.signed_distance_and_gradient(np.array([[0.0, 0.0, 0.5], [1.0, 2.0, 0.1]]))
    assert np.allclose(d, [0.1, -0.3]) and np.allclose(g, [[0, 0, 1], [0, 0, 1]])
    scaled = HalfSpace((0.0, 0.0, 2.0), 0.8)
    assert scaled.normal == (0.0, 0.0, 1.0) and scaled.offset == pytest.approx(0.4)


def test_describe_keys_and_round_trip():
    keys = {"sphere": {"type", "center", "radius"}, "box": {"type", "center", "half_extents", "rotation"},
            "capsule": {"type", "start", "end", "radius"},
            "cylinder": {"type", "center", "axis", "radius", "half_length"}, "plane": {"type", "normal", "offset"}}
    for shape in _shapes():
        data = shape.describe()
        assert set(data) == keys[data["type"]]
        again = type(shape)(**{k: v for k, v in data.items() if k != "type"})
        points = np.random.default_rng(0).uniform(-1, 1, (50, 3))
        assert np.array_equal(again.signed_distance(points), shape.signed_distance(points))
    box = _shapes()[1].describe()
    assert np.array(box["rotation"]).shape == (3, 3)
    assert np.isclose(np.linalg.norm(_shapes()[3].describe()["axis"]), 1.0)


def test_tables_parse_every_type():
    box = solid_shape_from_table({"type": "box", "center": [0, 0, 1], "size": [0.2, 0.4, 0.6],
                                  "rpy": [0.0, 0.0, math.pi / 2]}, "obstacles[0]")
    assert box.half_extents == (0.1, 0.2, 0.3)
    assert np.allclose(np.array(box.rotation) @ [1, 0, 0], [0, 1, 0])
    assert solid_shape_from_table({"type": "box", "center": [0, 0, 1], "half_extents": [1, 1, 1]}, "o").rotation[0] \
        == (1.0, 0.0, 0.0)
    assert solid_shape_from_table({"type": "sphere", "center": [1, 2, 3], "radius": 0.5}, "o").radius == 0.5
    capsule = solid_shape_from_table({"type": "capsule", "start": [0, 0, 0], "end": [0, 0, 1], "radius": 0.1}, "o")
    assert capsule.end == (0.0, 0.0, 1.0)
    vertical = solid_shape_from_table({"type": "cylinder", "center": [0.5, -0.2], "radius": 0.1,
                                       "z_min": 0.0, "z_max": 0.6}, "o")
    assert vertical.center == (0.5, -0.2, 0.3) and vertical.half_length == 0.3
    tilted = solid_shape_from_table({"type": "cylinder", "center": [0, 0, 0], "axis": [1, 0, 0], "radius": 0.1,
                                     "half_length": 0.2}, "o")
    assert tilted.axis == (1.0, 0.0, 0.0)
    plane = solid_shape_from_table({"type": "plane", "normal": [0, 0, 1], "offset": 0.4}, "o")
    assert plane.offset == 0.4


@pytest.mark.parametrize("table, fragment", [
    ({"type": "cone"}, "type: expected one of"),
    ({"type": "sphere", "center": [0, 0, 0], "radius": -1}, "radius: must be > 0"),
    ({"type": "sphere", "center": [0, 0, 0], "radius": 0}, "radius: must be > 0"),
    ({"type": "sphere", "center": [0, 0], "radius": 1}, "center: expected a list of 3"),
    ({"type": "sphere", "center": [0, 0, float("nan")], "radius": 1}, "finite"),
    ({"type": "sphere", "center": [0, 0, 0], "radius": 1, "colour": "red"}, "unknown field(s) colour"),
    ({"type": "box", "center": [0, 0, 0], "size": [1, 0, 1]}, "must be > 0"),
    ({"type": "box", "center": [0, 0, 0], "size": [1, 1, 1], "half_extents": [1, 1, 1]}, "exactly one of"),
    ({"type": "box", "center": [0, 0, 0], "size": [1, 1, 1], "rpy": [0, 0]}, "rpy: expected a list of 3"),
    ({"type": "capsule", "start": [0, 0, 0], "end": [0, 0, 0], "radius": 0.1}, "start and end coincide"),
    ({"type": "cylinder", "center": [0, 0, 0], "axis": [0, 0, 0], "radius": 0.1, "half_length": 1},
     "axis: must be nonzero"),
    ({"type": "cylinder", "center": [0, 0], "radius": 0.1, "z_min": 1, "z_max": 0}, "z_min < z_max"),
    ({"type": "cylinder", "center": [0, 0], "radius": 0.1, "z_min": 0, "z_max": 1, "axis": [0, 0, 1]},
     "either z_min and z_max"),
    ({"type": "cylinder", "center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.1, "half_length": -1},
     "half_length: must be > 0"),
    ({"type": "plane", "normal": [0, 0, 0], "offset": 1}, "normal: must be nonzero"),
    ({"type": "plane", "normal": [0, 0, 1], "offset": float("inf")}, "finite"),
])
def test_bad_tables_are_one_line_config_errors(table, fragment):
    with pytest.raises(ConfigError) as info:
        solid_shape_from_table(table, "obstacles[2]")
    message = str(info.value)
    assert fragment in message and "\n" not in message and message.startswith("obstacles[2]")


def test_fuzzed_tables_raise_only_config_errors():
    rng = np.random.default_rng(7)
    values = [0, -1, 0.5, float("nan"), float("inf"), "x", None, True, [], [1, 2], [0, 0, 0], [1, 2, 3],
              [[1, 0, 0]], {"a": 1}]
    keys = ["center", "radius", "size", "half_extents", "rpy", "start", "end", "axis", "half_length",
            "z_min", "z_max", "normal", "offset"]
    for _ in range(1500):
        table = {"type": ["sphere", "box", "capsule", "cylinder", "plane", "blob"][rng.integers(6)]}
        for key in rng.choice(keys, size=rng.integers(0, 6), replace=False):
            table[str(key)] = values[rng.integers(len(values))]
        try:
            solid_shape_from_table(table, "o")
        except ConfigError as exc:
            assert "\n" not in str(exc)


def test_rotation_matrices_are_checked():
    with pytest.raises(ConfigError, match="not a rotation"):
        OrientedBox((0, 0, 0), (1, 1, 1), ((1, 0, 0), (0, 1, 0), (0, 0, -1)))
    with pytest.raises(ConfigError, match="not a rotation"):
        OrientedBox((0, 0, 0), (1, 1, 1), ((2, 0, 0), (0, 1, 0), (0, 0, 1)))
    r = rotation_from_rpy(0.1, 0.2, 0.3)
    assert np.allclose(np.array(r).T @ np.array(r), np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
