"""hj_reachability's first-order avoid scheme, fused for control-affine systems.

The "low" accuracy scheme of hj_reachability 0.7.0 is: first-order one-sided
differences (periodic axes wrap, the others extrapolate away from zero), the
Lax-Friedrichs numerical Hamiltonian with per-node dissipation
alpha_i(x) = |f_i(x)| + sum_j |G_ij(x)| max|u_j| (+ b_i for a disturbed rate),
forward Euler at CFL 0.75, then the postprocessor min(V, l).  This module
computes exactly that, with three differences in *how*, none in *what*:

- f(x), G(x), alpha(x) and the CFL step do not depend on V or t: they are
  evaluated once on the nodes (a coefficient equal at every node is kept as
  a scalar), not at every step for every node;
- the optimal control of a box is bang-bang on the sign of p . G_j, so the
  Hamiltonian is a few multiply-adds per node, with no per-node matrix algebra;
- the step is one jitted elementwise expression, which XLA fuses into a
  handful of loops over the grid instead of materialising the gradients,
  states and dissipation arrays every step.

``tests/test_first_order_scheme.py`` checks it against hj_reachability on the
same grids (one chunk and a converged solve, every built-in system, with and
without a disturbance): they agree to float32 rounding.  On the default
50x50x50x30 Dubins grid a step takes ~14x less time (docs/value_function.md).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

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


def _one_sided_differences(values: jax.Array, axis: int, spacing: float, periodic: bool) -> tuple[jax.Array, jax.Array]:
    """Left and right first-order differences along ``axis`` with hj_reachability's boundary rules."""
    if periodic:
        left = (values - jnp.roll(values, 1, axis=axis)) / spacing
        right = (jnp.roll(values, -1, axis=axis) - values) / spacing
        return left, right
    size = values.shape[axis]
    inner = jnp.diff(values, axis=axis) / spacing
    first = jax.lax.slice_in_dim(values, 0, 1, axis=axis)
    last = jax.lax.slice_in_dim(values, size - 1, size, axis=axis)
    first_slope = jnp.abs(jax.lax.slice_in_dim(inner, 0, 1, axis=axis))
    last_slope = jnp.abs(jax.lax.slice_in_dim(inner, size - 2, size - 1, axis=axis))
    # extrapolate_away_from_zero: the ghost node continues the end slope away from zero
    left = jnp.concatenate([-jnp.sign(first) * first_slope, inner], axis=axis)
    right = jnp.concatenate([inner, jnp.sign(last) * last_slope], axis=axis)
    return left, right


def build_advance(
    system: ControlAffineSystem,
    spec: GridSpec,
    failure_margin: jax.Array,
    disturbance: RateDisturbance | None = None,
) -> tuple[Advance, float]:
    """A jitted ``advance(time, values, target_time) -> (values, steps)`` and its CFL step.

    ``advance`` integrates the avoid VI backward from ``time`` to ``target_time``
    (< time) in CFL steps, the last one shortened to land on ``target_time``,
    exactly as hj_reachability's ``step`` does.
    """
    n, m = spec.ndim, system.control_dim
    states = jnp.asarray(spec.node_states(), dtype=jnp.float32)
    drift = system.drift(states, jnp)
    matrix = system.control_matrix(states, jnp)
    lower = np.asarray(system.control_lower, dtype=np.float32)
    upper = np.asarray(system.control_upper, dtype=np.float32)
    magnitude = np.maximum(np.abs(lower), np.abs(upper))
    bounds = np.zeros(n, dtype=np.float32) if disturbance is None else disturbance.bound_vector.astype(np.float32)
    dissipation = jnp.abs(drift) + jnp.abs(matrix) @ jnp.asarray(magnitude) + jnp.asarray(bounds)
    spacings = tuple(np.float32(h) for h in spec.spacings)
    bound = float(jnp.max(sum(dissipation[..., i] / spacings[i] for i in range(n))))
    time_step = CFL_NUMBER / bound if bound > 0.0 else float("inf")

    f = [_folded(drift[..., i]) for i in range(n)]
    g = [[_folded(matrix[..., i, j]) for j in range(m)] for i in range(n)]
    alpha = [_folded(dissipation[..., i]) for i in range(n)]
    saturated = [
        (axis.state_index, states[..., axis.state_index] <= axis.lower, states[..., axis.state_index] >= axis.upper)
        for axis in system.saturated_axes
    ]
    del states, drift, matrix, dissipation
    target = jnp.asarray(failure_margin, dtype=jnp.float32)

    def rate(values: jax.Array) -> jax.Array:
        left, right = zip(*(_one_sided_differences(values, i, spacings[i], spec.periodic[i]) for i in range(n)))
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

    @jax.jit
    def advance(time: jax.Array, values: jax.Array, target_time: jax.Array) -> tuple[jax.Array, jax.Array]:
        def not_done(carry):
            return jnp.abs(target_time - carry[0]) > 0

        def one_step(carry):
            t, v, count = carry
            step = jnp.minimum(jnp.float32(time_step), jnp.abs(target_time - t))
            return t - step, jnp.minimum(v + step * rate(v), target), count + 1

        _, values, steps = jax.lax.while_loop(not_done, one_step, (time, values, jnp.int32(0)))
        return values, steps

    return advance, time_step
