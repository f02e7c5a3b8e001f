"""hj_reachability's avoid schemes, fused for control-affine systems.

hj_reachability 0.7.0 integrates the avoid VI with an upwind scheme per
accuracy ("low": first order, "medium": ENO2, "high": WENO3, "very_high":
WENO5; periodic axes wrap, the others extrapolate away from zero), the
Lax-Friedrichs numerical Hamiltonian with per-node dissipation
alpha_i(x) = |f_i(x)| + sum_j |G_ij(x)| max|u_j| (+ b_i for a disturbed rate),
a TVD Runge-Kutta integrator of order 1, 2 or 3 at CFL 0.75, and the
postprocessor min(V, l).  This module computes exactly that, with three
differences in *how*, none in *what*:

- f(x), G(x), alpha(x) and the CFL step do not depend on V or t: they are
  evaluated once on the nodes (a coefficient equal at every node is kept as
  a scalar), not at every step for every node;
- the one-sided derivatives are hj_reachability's own 1-D schemes applied to
  the whole array at once (the stencil axis moved to the front, padded with
  the same boundary rules), instead of a ``vmap`` over every grid line;
- the optimal control of a box is bang-bang on the sign of p . G_j, so the
  Hamiltonian is a few multiply-adds per node, and the step is one jitted
  expression that XLA fuses into a handful of loops over the grid.

``tests/unit/safety/test_fused_scheme.py`` checks it against hj_reachability on the same
grids (converged solves, every built-in system, with and without a
disturbance, first order and above): they agree to float32 rounding.  On the
default 50x50x50x30 Dubins grid a first-order step takes ~30x less time
(docs/value_function.md).

Given a :class:`~svmpc.safety.grid_sharding.GridSharding`, every node array
(the coefficients, l, V) lives on the device mesh with the leading axis
partitioned, and the same step is jitted over it: XLA's SPMD partitioner adds
the halo exchange of the leading axis's stencils.  Without one (one device)
the step is built exactly as before.
"""

from __future__ import annotations

from typing import Callable

import hj_reachability as hj
import jax
import jax.numpy as jnp
import numpy as np

from svmpc.safety.grid_sharding import GridSharding
from svmpc.safety.grid_spec import GridSpec
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.rate_disturbance import RateDisturbance

CFL_NUMBER = 0.75  # hj_reachability's default

Coefficient = float | jax.Array
Advance = Callable[[jax.Array, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]


def _folded(values: jax.Array) -> Coefficient:
    """A node coefficient: a Python float when it is the same at every node, else the float32 array."""
    first = float(values.reshape(-1)[0])
    if bool(jnp.all(values == first)):
        return first
    return values.astype(jnp.float32)


def _is_zero(coefficient: Coefficient) -> bool:
    return isinstance(coefficient, (float, int)) and coefficient == 0.0


TVD_ORDER = {"low": 1, "medium": 2, "high": 3, "very_high": 3}


def _pad_front(values: jax.Array, width: int, periodic: bool) -> jax.Array:
    """``width`` ghost nodes at both ends of axis 0: wrapped, or extrapolated away from zero (as hj_reachability)."""
    if periodic:
        return jnp.concatenate([values[-width:], values, values[:width]], axis=0)
    steps = jnp.arange(1, width + 1, dtype=values.dtype).reshape((width,) + (1,) * (values.ndim - 1))
    first, last = values[:1], values[-1:]
    first_slope, last_slope = jnp.abs(values[1:2] - first), jnp.abs(last - values[-2:-1])
    before = first + jnp.sign(first) * first_slope * steps[::-1]
    after = last + jnp.sign(last) * last_slope * steps
    return jnp.concatenate([before, values, after], axis=0)


def _one_sided_derivatives(values: jax.Array, axis: int, spacing: float, periodic: bool,
                           upwind_scheme: Callable) -> tuple[jax.Array, jax.Array]:
    """Left and right derivatives along ``axis`` by hj_reachability's 1-D ``upwind_scheme``, on the whole array.

    hj_reachability's schemes slice and combine along their first axis only, so
    with the stencil axis moved to the front they run on every grid line at once.
    """
    front = jnp.moveaxis(values, axis, 0)
    left, right = upwind_scheme(front, spacing, lambda v, width: _pad_front(v, width, periodic))
    return jnp.moveaxis(left, 0, axis), jnp.moveaxis(right, 0, axis)


def build_advance(
    system: ControlAffineSystem,
    spec: GridSpec,
    failure_margin: jax.Array,
    disturbance: RateDisturbance | None = None,
    accuracy: str = "low",
    sharding: GridSharding | None = None,
) -> tuple[Advance, float]:
    """A jitted ``advance(time, values, target_time) -> (values, steps)`` and its CFL step.

    ``advance`` integrates the avoid VI backward from ``time`` to ``target_time``
    (< time) in CFL steps, the last one shortened to land on ``target_time``,
    exactly as hj_reachability's ``step`` does, with its scheme for ``accuracy``.
    With a ``sharding`` the values it takes and returns are arrays on its mesh
    (:meth:`GridSharding.put`), and so are the node coefficients.
    """
    if accuracy not in TVD_ORDER:
        raise ValueError(f"accuracy must be one of {tuple(TVD_ORDER)}, got {accuracy!r}")
    upwind_scheme = hj.SolverSettings.with_accuracy(accuracy).upwind_scheme
    order = TVD_ORDER[accuracy]
    n, m = spec.ndim, system.control_dim
    grid = hj_grid(spec)  # hj_reachability's own float32 nodes and spacings: bit-equal inputs to its scheme
    if sharding is None:
        states = grid.states
        drift = system.drift(states, jnp)
        matrix = system.control_matrix(states, jnp)
    else:  # every device builds its own rows of the nodes and their coefficients
        states = _sharded_states(grid, sharding)
        drift, matrix = jax.jit(lambda x: (system.drift(x, jnp), system.control_matrix(x, jnp)))(states)
    lower = np.asarray(system.control_lower, dtype=np.float32)
    upper = np.asarray(system.control_upper, dtype=np.float32)
    magnitude = np.maximum(np.abs(lower), np.abs(upper))
    bounds = np.zeros(n, dtype=np.float32) if disturbance is None else disturbance.bound_vector.astype(np.float32)
    dissipation = jnp.abs(drift) + jnp.abs(matrix) @ jnp.asarray(magnitude) + jnp.asarray(bounds)
    spacings = tuple(grid.spacings)
    # as hj_reachability: CFL x 1 / max_x sum_i alpha_i(x) / dx_i, in float32
    rate_bound = jnp.max(jnp.sum(dissipation / jnp.array(spacings), -1))
    time_step = jnp.float32(CFL_NUMBER) * (1 / rate_bound) if float(rate_bound) > 0.0 else jnp.float32(jnp.inf)

    f = [_folded(drift[..., i]) for i in range(n)]
    g = [[_folded(matrix[..., i, j]) for j in range(m)] for i in range(n)]
    alpha = [_folded(dissipation[..., i]) for i in range(n)]
    saturated = [
        (axis.state_index, states[..., axis.state_index] <= axis.lower, states[..., axis.state_index] >= axis.upper)
        for axis in system.saturated_axes
    ]
    del states, drift, matrix, dissipation
    if sharding is None:
        target = jnp.asarray(failure_margin, dtype=jnp.float32)
    else:
        target = failure_margin if isinstance(failure_margin, jax.Array) and failure_margin.sharding == \
            sharding.spec(n) else sharding.put(np.asarray(failure_margin, dtype=np.float32))

    coefficients = (f, g, alpha, saturated, target)

    def rate(values: jax.Array, f, g, alpha, saturated) -> jax.Array:
        left, right = zip(*(_one_sided_derivatives(values, i, spacings[i], spec.periodic[i], upwind_scheme)
                            for i in range(n)))
        p = [(left[i] + right[i]) / 2 for i in range(n)]
        controls = []
        for j in range(m):
            direction = sum(p[i] * g[i][j] for i in range(n) if not _is_zero(g[i][j]))
            controls.append(jnp.where(direction < 0, lower[j], upper[j]))
        hamiltonian = 0.0
        for i in range(n):
            axis_rate = sum((g[i][j] * controls[j] for j in range(m) if not _is_zero(g[i][j])), f[i])
            if bounds[i] > 0.0:  # the disturbance minimises p_i d_i (ties: +b, as hj's box)
                axis_rate = axis_rate + jnp.where(p[i] > 0, -bounds[i], bounds[i])
            for index, at_lower, at_upper in saturated:
                if index == i:
                    axis_rate = jnp.where((at_lower & (axis_rate < 0)) | (at_upper & (axis_rate > 0)), 0.0, axis_rate)
            if not _is_zero(axis_rate):
                hamiltonian = hamiltonian + p[i] * axis_rate
        smoothing = sum(alpha[i] * (right[i] - left[i]) / 2 for i in range(n) if not _is_zero(alpha[i]))
        return hamiltonian + smoothing

    def _tvd_runge_kutta(v: jax.Array, step: jax.Array, coefficients) -> jax.Array:
        """hj_reachability's TVD Runge-Kutta step of ``order`` (before the postprocessor)."""
        f, g, alpha, saturated, _ = coefficients
        v1 = v + step * rate(v, f, g, alpha, saturated)
        if order == 1:
            return v1
        v2 = v1 + step * rate(v1, f, g, alpha, saturated)
        if order == 2:
            return (v + v2) / 2
        v_half = (3 / 4) * v + (1 / 4) * v2
        return (1 / 3) * v + (2 / 3) * (v_half + step * rate(v_half, f, g, alpha, saturated))

    def integrate(coefficients, time: jax.Array, values: jax.Array, target_time: jax.Array,
                  keep: Callable[[jax.Array], jax.Array]) -> tuple[jax.Array, jax.Array]:
        target = coefficients[-1]

        def not_done(carry):
            return jnp.abs(target_time - carry[0]) > 0

        def one_step(carry):
            t, v, count = carry
            step = jnp.minimum(time_step, jnp.abs(target_time - t))
            return t - step, keep(jnp.minimum(_tvd_runge_kutta(v, step, coefficients), target)), count + 1

        _, values, steps = jax.lax.while_loop(not_done, one_step, (time, values, jnp.int32(0)))
        return values, steps

    if sharding is None:
        @jax.jit
        def advance(time: jax.Array, values: jax.Array, target_time: jax.Array) -> tuple[jax.Array, jax.Array]:
            return integrate(coefficients, time, values, target_time, lambda v: v)

        return advance, float(time_step)
    return _sharded_advance(integrate, coefficients, sharding), float(time_step)


def _sharded_states(grid: hj.Grid, sharding: GridSharding) -> jax.Array:
    """``grid.states`` as an array on the mesh, each device's rows built from the coordinate vectors."""
    vectors = [np.asarray(v) for v in grid.coordinate_vectors]
    shape = (*(len(v) for v in vectors), len(vectors))

    def rows(index: slice) -> np.ndarray:
        return np.stack(np.meshgrid(vectors[0][index], *vectors[1:], indexing="ij"), -1)

    return sharding.put_rows(shape, vectors[0].dtype, rows)


def _sharded_advance(integrate: Callable, coefficients, sharding: GridSharding) -> Advance:
    """``advance`` jitted over the mesh: the node coefficients are its arguments, the carry held on the mesh.

    Python floats among the coefficients (folded constants) stay constants of the trace; only the
    arrays are passed, so they keep their layout on the mesh.
    """
    leaves, tree = jax.tree_util.tree_flatten(coefficients)
    where = [i for i, leaf in enumerate(leaves) if isinstance(leaf, jax.Array)]
    arrays = [leaves[i] for i in where]

    @jax.jit
    def on_mesh(arrays, time, values, target_time):
        rebuilt = list(leaves)
        for i, array in zip(where, arrays):
            rebuilt[i] = array
        return integrate(jax.tree_util.tree_unflatten(tree, rebuilt), time, sharding.constrain(values),
                         target_time, sharding.constrain)

    def advance(time: jax.Array, values: jax.Array, target_time: jax.Array) -> tuple[jax.Array, jax.Array]:
        return on_mesh(arrays, time, values, target_time)

    advance.lower = lambda *args: on_mesh.lower(arrays, *args)  # type: ignore[attr-defined]  # as a jitted one's
    return advance


def hj_grid(spec: GridSpec) -> hj.Grid:
    """The hj_reachability grid matching ``spec``."""
    periodic = tuple(i for i, p in enumerate(spec.periodic) if p)
    domain = hj.sets.Box(jnp.asarray(spec.lower, jnp.float32), jnp.asarray(spec.upper, jnp.float32))
    if periodic:
        return hj.Grid.from_lattice_parameters_and_boundary_conditions(
            domain, spec.shape, periodic_dims=periodic
        )
    return hj.Grid.from_lattice_parameters_and_boundary_conditions(domain, spec.shape)
