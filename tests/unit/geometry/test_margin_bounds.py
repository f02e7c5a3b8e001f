"""Lower bounds of the failure margin over boxes: never above l at any point of the box."""

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry.failure_geometry import CombinedFailure, FunctionFailure, PlanarFailureGeometry
from svmpc.geometry.margin_bounds import MarginBound
from svmpc.geometry.planar_shapes import Arena, Box, ConvexPolygon, Disc, HalfPlane


def _random_boxes(rng, count, dim, width):
    lo = rng.uniform(-5.5, 5.5, (count, dim))
    return lo, lo + rng.uniform(0.0, width, (count, dim))


def _worst_sampled(margin, lo, hi, rng, per_box=64):
    t = rng.uniform(0.0, 1.0, (per_box,) + lo.shape)
    corners = rng.integers(0, 2, (8,) + lo.shape).astype(float)  # corners too: where a box's l is smallest
    points = lo + np.concatenate([t, corners]) * (hi - lo)
    return np.min(margin(points.reshape(-1, lo.shape[1])).reshape(points.shape[:2]), axis=0)


def test_the_planar_bound_is_below_every_sampled_margin_and_close_to_it():
    geometry = PlanarFailureGeometry(
        (0, 1), arena=Arena(-5.0, 5.0, -5.0, 5.0),
        obstacles=(Disc((0.0, 0.0), 1.0), Box((2.0, 2.0), (0.5, 0.25), 0.4),
                   ConvexPolygon(((2.0, -1.5), (3.0, -2.0), (3.3, -3.0), (2.4, -3.6), (1.6, -2.8))),
                   HalfPlane((0.3, 1.0), 4.0)))
    rng = np.random.default_rng(0)
    lo, hi = _random_boxes(rng, 4000, 4, 0.4)
    bound = MarginBound(geometry, 4).lower(lo, hi)
    sampled = _worst_sampled(geometry.margin_grid, lo, hi, rng)
    assert np.all(bound <= sampled)
    half_diagonal = 0.5 * np.hypot(hi[:, 0] - lo[:, 0], hi[:, 1] - lo[:, 1])
    assert np.all(sampled - bound <= 2.0 * half_diagonal + 1e-6)  # a Lipschitz bound: loose by the box's size


def test_a_user_function_is_bounded_by_interval_arithmetic():
    failure = FunctionFailure(lambda x: 1.0 - x[0] ** 2 - jnp.sin(x[1]) * x[2], 3, "bowl")
    combined = CombinedFailure((failure, PlanarFailureGeometry((0, 1), arena=Arena(-4.0, 4.0, -4.0, 4.0))))
    rng = np.random.default_rng(1)
    lo, hi = _random_boxes(rng, 2000, 3, 0.5)
    for margin in (failure, combined):
        bound = MarginBound(margin, 3).lower(lo, hi)
        sampled = _worst_sampled(margin.margin_grid, lo, hi, rng)
        assert np.all(bound <= sampled + 1e-6 * (1.0 + np.abs(sampled)))  # svmpc runs the function in float32


def test_a_margin_it_cannot_bound_is_refused():
    with pytest.raises(ConfigError, match="cannot bound a failure margin"):
        MarginBound(lambda states: states[..., 0], 2)
    with pytest.raises(ConfigError, match="cannot bound the failure function"):
        MarginBound(FunctionFailure(lambda x: jnp.fmod(x[0], 1.0), 2, "fmod"), 2)
