"""The signed distances of svmpc.geometry.solid_shapes in JAX (one point; vmap for batches).

:func:`signed_distance` dispatches on the shape's type when traced (the shapes'
numbers become constants of the traced function), so it is pure, jit-, vmap-
and grad-able.  The square roots carry a tiny floor (``_FLOOR`` under the root:
1e-6 m at the root's zero, nothing at a float32 distance of a centimetre) so
gradients stay finite at a centre or on an axis; elsewhere the values are the
numpy ones.  A vertical cylinder (axis +z) uses the radial/height form of the
paper's cylinder, term for term, so the float32 values of the paper's iiwa are
the ones its verification records were computed with.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from svmpc.errors import ConfigError
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, SolidShape, Sphere

_FLOOR = 1e-12  # m^2 under every square root


def _norm(w: jnp.ndarray) -> jnp.ndarray:
    return jnp.sqrt(jnp.sum(w * w) + _FLOOR)


def _const(values, p: jnp.ndarray) -> jnp.ndarray:
    return jnp.asarray(values, dtype=p.dtype)


def signed_distance(shape: SolidShape, p: jnp.ndarray) -> jnp.ndarray:
    """The shape's signed distance at one point p (3,): negative inside the failure region."""
    if isinstance(shape, Sphere):
        return _norm(p - _const(shape.center, p)) - shape.radius
    if isinstance(shape, OrientedBox):
        rotation = _const(shape.rotation, p)
        excess = jnp.abs(rotation.T @ (p - _const(shape.center, p))) - _const(shape.half_extents, p)
        outside = jnp.sqrt(jnp.sum(jnp.maximum(excess, 0.0) ** 2) + _FLOOR)
        return jnp.where(jnp.max(excess) > 0.0, outside, jnp.max(excess))
    if isinstance(shape, Capsule):
        start, edge = _const(shape.start, p), _const(shape.end, p) - _const(shape.start, p)
        t = jnp.clip(jnp.dot(edge, p - start) / jnp.dot(edge, edge), 0.0, 1.0)
        return _norm(p - start - t * edge) - shape.radius
    if isinstance(shape, Cylinder):
        return _cylinder(shape, p)
    if isinstance(shape, HalfSpace):
        return jnp.dot(_const(shape.normal, p), p) - shape.offset
    raise ConfigError(f"JAX signed distance: unsupported shape {type(shape).__name__}")


def _cylinder(shape: Cylinder, p: jnp.ndarray) -> jnp.ndarray:
    """Radial and axial excesses d_r, d_z: hypot of both outside both, their max otherwise."""
    if tuple(shape.axis) == (0.0, 0.0, 1.0):
        cx, cy, cz = shape.center
        z_min, z_max = cz - shape.half_length, cz + shape.half_length
        dx, dy = p[0] - cx, p[1] - cy
        d_r = jnp.sqrt(dx * dx + dy * dy + _FLOOR) - shape.radius
        d_z = jnp.maximum(z_min - p[2], p[2] - z_max)
    else:
        axis = _const(shape.axis, p)
        w = p - _const(shape.center, p)
        s = jnp.dot(axis, w)
        d_r = _norm(w - s * axis) - shape.radius
        d_z = jnp.abs(s) - shape.half_length
    outside = jnp.sqrt(jnp.maximum(d_r, 0.0) ** 2 + jnp.maximum(d_z, 0.0) ** 2 + _FLOOR)
    return jnp.where((d_r > 0.0) & (d_z > 0.0), outside, jnp.maximum(d_r, d_z))


def obstacle_distances(obstacles: tuple[SolidShape, ...], points: jnp.ndarray) -> jnp.ndarray:
    """min over the obstacles of their signed distance at each of the points (m, 3) -> (m,); inf without
    obstacles.  One vectorised kernel per obstacle (the graph does not grow with the points)."""
    if not obstacles:
        return jnp.full(points.shape[0], jnp.inf, dtype=points.dtype)
    rows = [jax.vmap(lambda p, shape=shape: signed_distance(shape, p))(points) for shape in obstacles]
    return rows[0] if len(rows) == 1 else jnp.min(jnp.stack(rows), axis=0)
