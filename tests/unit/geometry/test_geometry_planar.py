"""Exact planar signed distances: brute force, gradients, parsing, failure geometries."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.path import Path
from scipy.spatial import ConvexHull, cKDTree

from svmpc.errors import ConfigError, StateError
from svmpc.geometry import (
    Arena,
    Box,
    CombinedFailure,
    ConvexPolygon,
    Disc,
    FunctionFailure,
    HalfPlane,
    PlanarFailureGeometry,
    shape_from_table,
)

from derivative_checks import numeric_jacobian, numeric_pointwise_gradient

BOUNDARY_SAMPLES = 20_000


def _densify(corners, count=BOUNDARY_SAMPLES):
    """Points along the closed polyline through ``corners``, and their largest spacing."""
    corners = np.asarray(corners, float)
    closed = np.vstack([corners, corners[:1]])
    lengths = np.hypot(*np.diff(closed, axis=0).T)
    pieces = []
    for a, b, length in zip(closed[:-1], closed[1:], lengths):
        k = max(int(count * length / lengths.sum()), 2)
        t = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
        pieces.append(a + t * (b - a))
    return np.vstack(pieces), lengths.max() / (count * lengths.min() / lengths.sum())


def _box_corners(center, half, angle):
    c, s = math.cos(angle), math.sin(angle)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half
    return local @ np.array([[c, s], [-s, c]]) + center


def _random_polygon(rng):
    pts = rng.uniform(-2.0, 2.0, size=(int(rng.integers(5, 30)), 2))
    hull = ConvexHull(pts)
    return pts[hull.vertices], hull


def _brute_cases():
    """(shape, boundary samples, spacing, inside test, sampling window) for every primitive."""
    rng = np.random.default_rng(1)
    cases = []
    t = np.linspace(0.0, 2 * np.pi, BOUNDARY_SAMPLES, endpoint=False)
    disc = Disc((0.5, -0.3), 1.2)
    cases.append((disc, np.column_stack([np.cos(t), np.sin(t)]) * 1.2 + (0.5, -0.3),
                  2 * np.pi * 1.2 / BOUNDARY_SAMPLES,
                  lambda p: np.hypot(p[:, 0] - 0.5, p[:, 1] + 0.3) < 1.2, (-2.5, 3.5, -3.3, 2.7)))
    for angle in (0.0, 0.3, math.pi / 4, 1.2, -2.0, math.pi / 2):
        center, half = (0.2, -0.1), (1.3, 0.4)
        corners = _box_corners(center, half, angle)
        boundary, spacing = _densify(corners)
        cases.append((Box(center, half, angle), boundary, spacing,
                      Path(corners).contains_points, (-3, 3, -3, 3)))
    for _ in range(4):
        vertices, hull = _random_polygon(rng)
        boundary, spacing = _densify(vertices)
        eq = hull.equations  # rows (a, b, c): a x + b y + c <= 0 inside

        def inside(p, eq=eq):
            return (p @ eq[:, :2].T + eq[:, 2] < 0).all(axis=1)

        cases.append((ConvexPolygon(tuple(map(tuple, vertices))), boundary, spacing, inside,
                      (-4, 4, -4, 4)))
    for normal, offset in (((1.0, 0.0), 0.5), ((3.0, -4.0), 2.0), ((-1.0, 2.0), -1.0)):
        n = np.array(normal) / np.hypot(*normal)
        foot = n * offset / np.hypot(*normal)
        s = np.linspace(-30.0, 30.0, 200_000)[:, None]
        cases.append((HalfPlane(normal, offset), foot + s * np.array([-n[1], n[0]]), 60.0 / 200_000,
                      lambda p, nm=normal, o=offset: p @ np.array(nm) > o, (-4, 4, -4, 4)))
    corners = [(-1.5, -1.0), (2.0, -1.0), (2.0, 0.5), (-1.5, 0.5)]
    boundary, spacing = _densify(corners)
    cases.append((Arena(-1.5, 2.0, -1.0, 0.5), boundary, spacing,
                  lambda p, c=corners: ~Path(c).contains_points(p),
                  (-4, 4.5, -3.5, 3)))
    return cases


BRUTE_CASES = _brute_cases()
SHAPES = [case[0] for case in BRUTE_CASES]


@pytest.mark.parametrize("case", BRUTE_CASES, ids=lambda c: c[0].kind)
def test_clearance_matches_brute_force(case):
    shape, boundary, spacing, inside, (x0, x1, y0, y1) = case
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(x0, x1, 2000), rng.uniform(y0, y1, 2000)])
    brute = cKDTree(boundary).query(pts)[0] * np.where(inside(pts), -1.0, 1.0)
    got = shape.clearance(pts)
    assert got.shape == (2000,)
    assert np.max(np.abs(got - brute)) < 2.0 * spacing
    assert (got < 0).any() and (got > 0).any()


def _smooth_mask(shape, pts, h=1e-5):
    """Points where the one-sided slopes agree along both axes (away from kinks)."""
    ok = np.ones(len(pts), bool)
    for e in np.eye(2) * h:
        fwd = (shape.clearance(pts + e) - shape.clearance(pts)) / h
        bwd = (shape.clearance(pts) - shape.clearance(pts - e)) / h
        ok &= np.abs(fwd - bwd) < 1e-3
    return ok


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_scalar_matches_batched_and_gradient(shape):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-4.0, 4.0, size=(500, 2))
    batched = shape.clearance(pts)
    scalar = np.array([shape.clearance_and_gradient(*p) for p in pts])
    assert np.all(np.isfinite(scalar))
    np.testing.assert_allclose(scalar[:, 0], batched, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(scalar[:, 1], scalar[:, 2]), 1.0, atol=1e-12)
    fd = numeric_pointwise_gradient(shape.clearance, pts, step=1e-6)
    smooth = _smooth_mask(shape, pts)
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(scalar[smooth, 1:], fd[smooth], atol=1e-6)


def test_gradient_at_nonsmooth_points_is_unit():
    box = Box((0.0, 0.0), (1.0, 0.5), 0.4)
    poly = ConvexPolygon(((0.0, 0.0), (2.0, 0.0), (1.0, 1.5)))
    arena = Arena(-1.0, 1.0, -1.0, 1.0)
    cases = [(Disc((1.0, 2.0), 0.5), [(1.0, 2.0)]),
             (box, [(0.0, 0.0), tuple(box.corners()[0]), (0.25, 0.0)]),
             (poly, list(poly.vertices) + [(1.0, 0.0), (1.0, 0.5)]),
             (arena, [(0.0, 0.0), (1.0, 1.0), (0.5, 0.5), (2.0, 2.0)])]
    for shape, points in cases:
        for p in points:
            d, gx, gy = shape.clearance_and_gradient(*p)
            assert math.isfinite(d) and math.hypot(gx, gy) == pytest.approx(1.0)
            assert d == pytest.approx(float(shape.clearance(np.array(p))), abs=1e-12)


def test_polygon_orientation_and_exact_values():
    square = ((0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0))  # clockwise
    poly = ConvexPolygon(square)
    assert poly.vertices == tuple(reversed(square))
    pts = np.array([[0.5, 0.5], [2.0, 2.0], [0.5, -3.0], [0.1, 0.5], [1.0, 0.5]])
    expected = [-0.5, math.sqrt(2), 3.0, -0.1, 0.0]
    np.testing.assert_allclose(poly.clearance(pts), expected, atol=1e-15)
    np.testing.assert_allclose(poly.clearance(pts), Box((0.5, 0.5), (0.5, 0.5)).clearance(pts),
                               atol=1e-15)
    # straight-through vertices are harmless
    ConvexPolygon(((0, 0), (1, 0), (2, 0), (2, 1), (0, 1)))


def test_arena_values_and_half_plane_normalisation():
    arena = Arena(0.0, 4.0, 0.0, 2.0)
    pts = np.array([[1.0, 1.0], [0.5, 1.0], [-3.0, -4.0], [5.0, 1.0], [4.0, 2.0]])
    np.testing.assert_allclose(arena.clearance(pts), [1.0, 0.5, -5.0, -1.0, 0.0])
    hp = HalfPlane((3.0, 4.0), 10.0)
    assert hp.normal == pytest.approx((0.6, 0.8)) and hp.offset == pytest.approx(2.0)
    assert hp.clearance(np.array([0.0, 0.0])) == pytest.approx(2.0)
    assert HalfPlane((-2.0, 0.0), 1.0).bounding_box() == (-math.inf, -0.5, -math.inf, math.inf)


def test_bounding_boxes_and_outlines():
    box = Box((1.0, 1.0), (1.0, 0.5), math.pi / 2)
    np.testing.assert_allclose(box.bounding_box(), (0.5, 1.5, 0.0, 2.0))
    assert Disc((1.0, 0.0), 2.0).bounding_box() == (-1.0, 3.0, -2.0, 2.0)
    assert Arena(0, 1, 0, 1).bounding_box() == (-math.inf, math.inf, -math.inf, math.inf)
    assert HalfPlane((1.0, 1.0), 0.0).boundary_polyline() is None
    for shape in SHAPES:
        outline = shape.boundary_polyline(32)
        if outline is None:
            continue
        assert outline.ndim == 2 and outline.shape[1] == 2
        np.testing.assert_array_equal(outline[0], outline[-1])
        np.testing.assert_allclose(shape.clearance(outline), 0.0, atol=1e-12)


ROUND_TRIP = [
    Disc((0.5, -1.0), 0.3),
    Box((1.0, 2.0), (0.5, 0.25)),
    Box((1.0, 2.0), (0.5, 0.25), 0.123456789),
    Box((0.0, 0.0), (1.0, 2.0), -2.7),
    ConvexPolygon(((0.0, 0.0), (0.0, 1.0), (1.0, 0.0))),
    HalfPlane((1.0, 3.0), -0.7),
    HalfPlane((0.6, 0.8), 1.0),
    Arena(-1.0, 1.0, -2.0, 2.0),
]


@pytest.mark.parametrize("shape", ROUND_TRIP, ids=lambda s: s.kind)
def test_round_trip(shape):
    data = json.loads(json.dumps(shape.to_dict()))
    assert data["kind"] == shape.kind
    again = shape_from_table(data, "obstacles[0]")
    assert again == shape and type(again) is type(shape)


def test_box_size_and_angle_deg():
    box = shape_from_table({"kind": "box", "center": [0, 0], "size": [2.0, 1.0], "angle_deg": 90},
                           "w")
    assert box.half_extents == (1.0, 0.5) and box.angle == pytest.approx(math.pi / 2)
    assert box.to_dict()["angle_deg"] == pytest.approx(90.0)


BAD_TABLES = [
    {"kind": "disc", "center": [0, 0], "radius": -1.0},
    {"kind": "disc", "center": [0, 0], "radius": 0.0},
    {"kind": "disc", "center": [0, 0, 0], "radius": 1.0},
    {"kind": "disc", "center": [0, float("nan")], "radius": 1.0},
    {"kind": "disc", "center": [0, 0], "radius": float("nan")},
    {"kind": "disc", "center": [0, 0], "radius": 1.0, "colour": "red"},
    {"kind": "disc", "radius": 1.0},
    {"kind": "circle", "center": [0, 0], "radius": 1.0},
    {"center": [0, 0], "radius": 1.0},
    {"kind": "box", "center": [0, 0], "half_extents": [0.0, 1.0]},
    {"kind": "box", "center": [0, 0], "size": [-1.0, 1.0]},
    {"kind": "box", "center": [0, 0], "size": [1.0, 1.0], "half_extents": [1.0, 1.0]},
    {"kind": "box", "center": [0, 0]},
    {"kind": "box", "center": [0, 0], "size": [1.0, 1.0], "angle": 0.3},
    {"kind": "box", "center": [0, 0], "size": [1.0, 1.0], "angle_deg": float("nan")},
    {"kind": "polygon", "vertices": [[0, 0], [1, 0]]},
    {"kind": "polygon", "vertices": [[0, 0], [2, 0], [1, 0.2], [1, 2]]},  # reflex vertex
    {"kind": "polygon", "vertices": [[0, 0], [1, 0], [2, 0]]},  # zero area
    {"kind": "polygon", "vertices": [[0, 0], [1, 0], [1, 0], [0, 1]]},  # repeated
    {"kind": "polygon", "vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]},  # bow tie
    {"kind": "polygon",  # pentagram: all left turns, winds twice
     "vertices": [[math.cos(a), math.sin(a)] for a in np.arange(5) * 4 * math.pi / 5]},
    {"kind": "polygon", "vertices": [[0, 0], [1, 0], [0, float("nan")]]},
    {"kind": "polygon", "vertices": [[0, 0], [1, 0], [0, 1, 2]]},
    {"kind": "polygon", "vertices": "square"},
    {"kind": "half_plane", "normal": [0.0, 0.0], "offset": 1.0},
    {"kind": "half_plane", "normal": [1.0, 0.0]},
    {"kind": "half_plane", "normal": [1.0, 0.0], "offset": float("inf")},
    {"kind": "arena", "x_min": 1.0, "x_max": 0.0, "y_min": 0.0, "y_max": 1.0},
]


@pytest.mark.parametrize("table", BAD_TABLES)
def test_bad_tables_raise_config_error(table):
    with pytest.raises(ConfigError, match=r"scenario\.obstacles\[3\]"):
        shape_from_table(table, "scenario.obstacles[3]")


def test_bad_constructor_arguments():
    for make in (lambda: Disc((0, 0), -1.0), lambda: Box((0, 0), (1.0, 0.0)),
                 lambda: ConvexPolygon(((0, 0), (1, 1))), lambda: HalfPlane((0, 0), 0.0),
                 lambda: Arena(0, 1, 1, 1), lambda: Disc((0, math.nan), 1.0),
                 lambda: Box((0, 0), (1, 1), math.inf)):
        with pytest.raises(ConfigError):
            make()
    with pytest.raises(StateError):
        Disc((0, 0), 1.0).clearance(np.zeros((4, 3)))


def test_import_does_not_import_jax():
    code = "import sys, svmpc.geometry; assert 'jax' not in sys.modules, 'jax imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def _geometry():
    return PlanarFailureGeometry(
        (0, 1), Arena(-3.0, 3.0, -2.0, 2.0),
        (Disc((1.0, 0.5), 0.5), Box((-1.0, -0.5), (0.4, 0.3), 0.5),
         ConvexPolygon(((0.0, -1.5), (1.0, -1.5), (0.5, -0.8))), HalfPlane((1.0, 1.0), 4.0)))


def test_planar_geometry_margin_and_rows():
    geo = _geometry()
    assert geo.row_count == 5
    assert geo.row_names() == ("arena", "obstacle_0:disc", "obstacle_1:box",
                               "obstacle_2:polygon", "obstacle_3:half_plane")
    rng = np.random.default_rng(4)
    states = np.column_stack([rng.uniform(-4, 4, 400), rng.uniform(-3, 3, 400),
                              rng.normal(size=400)])
    shapes = (geo.arena, *geo.obstacles)
    parts = np.array([s.clearance(states[:, :2]) for s in shapes])
    grid = geo.margin_grid(states)
    np.testing.assert_array_equal(grid, parts.min(axis=0))
    assert geo.margin_grid(states.reshape(20, 20, 3)).shape == (20, 20)
    values, grads = np.empty(5), np.full((5, 3), np.nan)
    h = 1e-6
    for x, parts_x in zip(states, parts.T):
        assert geo.margin(x) == pytest.approx(float(parts_x.min()), abs=1e-12)
        assert geo.margin(list(x)) == geo.margin(x)
        assert geo.contains(x) == (geo.margin(x) < 0)
        geo.rows_and_gradients(x, values, grads)
        np.testing.assert_allclose(values, parts_x, atol=1e-12)
        assert np.all(grads[:, 2] == 0.0)
        for k, shape in enumerate(shapes):
            fd = numeric_jacobian(shape.clearance, x[:2], step=h)
            if _smooth_mask(shape, x[None, :2])[0]:
                np.testing.assert_allclose(grads[k, :2], fd, atol=1e-6)


def test_planar_geometry_other_axes():
    geo = PlanarFailureGeometry((1, 3), None, (Disc((1.0, 2.0), 0.5),))
    x = np.array([9.0, 1.0, -7.0, 3.0])
    assert geo.margin(x) == pytest.approx(0.5)
    values, grads = np.empty(1), np.empty((1, 4))
    geo.rows_and_gradients(x, values, grads)
    np.testing.assert_allclose(grads, [[0.0, 0.0, 0.0, 1.0]])
    states = np.tile(x, (3, 1))
    np.testing.assert_allclose(geo.margin_grid(states), 0.5)
    with pytest.raises(StateError):
        geo.margin(x[:3])
    with pytest.raises(StateError):
        geo.margin([0.0, math.nan, 0.0, 0.0])
    with pytest.raises(StateError):
        geo.margin_grid(np.zeros((5, 3)))
    with pytest.raises(ConfigError):
        PlanarFailureGeometry((1, 1), None, (Disc((0, 0), 1.0),))
    with pytest.raises(ConfigError):
        PlanarFailureGeometry((0, 1), None, ())
    with pytest.raises(ConfigError):
        PlanarFailureGeometry((0, 1), None, (Arena(0, 1, 0, 1),))


def test_function_failure():
    import jax.numpy as jnp

    ff = FunctionFailure(lambda x: jnp.hypot(x[0], x[1]) - 1.0, state_dim=3, name="ring")
    rng = np.random.default_rng(5)
    states = rng.normal(size=(7, 9, 3)) * 2.0
    expected = np.hypot(states[..., 0], states[..., 1]) - 1.0
    grid = ff.margin_grid(states)
    assert grid.shape == (7, 9) and grid.dtype == np.float64
    np.testing.assert_allclose(grid, expected, atol=1e-5)
    x = states[0, 0]
    assert isinstance(ff.margin(x), float)
    assert ff.margin(x) == pytest.approx(expected[0, 0], abs=1e-5)
    values, grads = np.empty(1), np.empty((1, 3))
    ff.rows_and_gradients(x, values, grads)
    r = math.hypot(x[0], x[1])
    np.testing.assert_allclose(grads[0], [x[0] / r, x[1] / r, 0.0], atol=1e-5)
    assert values[0] == pytest.approx(expected[0, 0], abs=1e-5)
    assert ff.row_count == 1 and ff.row_names() == ("ring",)
    big = rng.normal(size=(70_000, 3))  # two chunks
    np.testing.assert_allclose(ff.margin_grid(big), np.hypot(big[:, 0], big[:, 1]) - 1.0, atol=1e-5)
    with pytest.raises(StateError):
        ff.margin(np.zeros(4))


def test_function_failure_rejects_bad_functions():
    import jax.numpy as jnp

    with pytest.raises(ConfigError, match=r"must return a scalar, got shape \(2,\)"):
        FunctionFailure(lambda x: x[:2], state_dim=3)
    with pytest.raises(ConfigError, match="non-finite"):
        FunctionFailure(lambda x: x[0] * jnp.nan, state_dim=3)
    with pytest.raises(ConfigError, match="non-finite"):
        FunctionFailure(lambda x: jnp.log(x[0] ** 2), state_dim=2)  # -inf at zeros
    with pytest.raises(ConfigError, match="probe"):
        FunctionFailure(lambda x: x @ jnp.ones(5), state_dim=3)


def test_combined_failure():
    import jax.numpy as jnp

    geo = _geometry()
    ff = FunctionFailure(lambda x: 1.5 - jnp.abs(x[2]), state_dim=3, name="speed")
    combined = CombinedFailure((geo, ff))
    assert combined.row_count == 6 and combined.row_names()[-1] == "speed"
    rng = np.random.default_rng(6)
    states = np.column_stack([rng.uniform(-3, 3, 50), rng.uniform(-2, 2, 50), rng.normal(size=50)])
    np.testing.assert_allclose(combined.margin_grid(states),
                               np.minimum(geo.margin_grid(states), 1.5 - np.abs(states[:, 2])),
                               atol=1e-6)
    values, grads = np.empty(6), np.empty((6, 3))
    combined.rows_and_gradients(states[0], values, grads)
    assert min(values) == pytest.approx(combined.margin(states[0]), abs=1e-6)
    assert grads[5, 2] == pytest.approx(-np.sign(states[0, 2]))
    with pytest.raises(ConfigError):
        CombinedFailure(())


# --- the same clearance in jax.numpy (what a learned value trains on) ---

NONSMOOTH_POINTS = [(0.5, -0.3), (0.2, -0.1), (1.5, 0.3), (-1.5, -1.0), (2.0, 0.5), (0.0, 0.0)]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_jax_clearance_matches_numpy(shape):
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(8)
    pts = rng.uniform(-4.0, 4.0, size=(3, 300, 2))
    expected = shape.clearance(pts)
    with jax.enable_x64(True):
        got = shape.clearance(jnp.asarray(pts), jnp)
        jitted = jax.jit(lambda p: shape.clearance(p, jnp))(jnp.asarray(pts))
    assert got.shape == (3, 300) and got.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(got), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(jitted), expected, rtol=0, atol=1e-12)
    single = shape.clearance(jnp.asarray(pts, jnp.float32), jnp)  # float32 stays float32
    assert single.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(single), expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_jax_gradient_matches_scalar_gradient(shape):
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(9)
    pts = rng.uniform(-4.0, 4.0, size=(500, 2))
    scalar = np.array([shape.clearance_and_gradient(*p)[1:] for p in pts])
    smooth = _smooth_mask(shape, pts)
    assert smooth.mean() > 0.9
    with jax.enable_x64(True):
        grad = jax.vmap(jax.grad(lambda p: shape.clearance(p, jnp)))
        got = np.asarray(grad(jnp.asarray(pts)))
        kinks = np.asarray(grad(jnp.asarray(NONSMOOTH_POINTS + _shape_corners(shape))))
    np.testing.assert_allclose(got[smooth], scalar[smooth], rtol=0, atol=1e-9)
    assert np.isfinite(got).all() and np.isfinite(kinks).all()  # no NaN at centres, vertices, edges


def _shape_corners(shape):
    outline = shape.boundary_polyline(8)
    return [] if outline is None else [tuple(p) for p in outline]


def test_margin_jax_of_every_failure_geometry():
    import jax
    import jax.numpy as jnp

    geo = _geometry()
    ff = FunctionFailure(lambda x: 1.5 - jnp.abs(x[2]), state_dim=3, name="speed")
    rng = np.random.default_rng(10)
    states = np.column_stack([rng.uniform(-4, 4, 200), rng.uniform(-3, 3, 200), rng.normal(size=200)])
    with jax.enable_x64(True):
        for failure in (geo, ff, CombinedFailure((geo, ff))):
            one = jax.jit(failure.margin_jax)
            got = np.array([float(one(jnp.asarray(x))) for x in states[:20]])
            np.testing.assert_allclose(got, failure.margin_grid(states[:20]), rtol=0, atol=1e-12)
            batched = np.asarray(jax.vmap(failure.margin_jax)(jnp.asarray(states)))
            np.testing.assert_allclose(batched, failure.margin_grid(states), rtol=0, atol=1e-12)
            grads = np.asarray(jax.vmap(jax.grad(failure.margin_jax))(jnp.asarray(states)))
            assert grads.shape == (200, 3) and np.isfinite(grads).all()
    np.testing.assert_allclose(np.asarray(geo.margin_jax(jnp.asarray(states))),  # planar broadcasts
                               geo.margin_grid(states), rtol=0, atol=1e-5)
    other_axes = PlanarFailureGeometry((1, 3), None, (Box((1.0, 2.0), (0.5, 0.2), 0.3),))
    x = np.array([9.0, 1.0, -7.0, 3.0])
    assert float(other_axes.margin_jax(jnp.asarray(x))) == pytest.approx(other_axes.margin(x), abs=1e-6)
