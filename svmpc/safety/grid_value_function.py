"""A safety value function on a grid, with fast queries for the MPC hot path.

Queries interpolate multilinearly (the same interpolant hj_reachability uses);
the gradient is the exact derivative of that interpolant, so value and
gradient are consistent for the solver and for finite-difference checks.
Periodic axes wrap; a state outside a non-periodic axis raises
:class:`~svmpc.errors.StateError` unless ``extrapolate=True`` (then it is
projected onto the grid, which the solver needs for intermediate iterates).

Single-state queries use scalar Python arithmetic on a flat memoryview: for
the 4D car this is ~10x faster than a jitted JAX call, whose dispatch alone
costs ~7 us (stack-facts).  Batched queries use numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from svmpc.errors import StateError
from svmpc.safety.grid_spec import GridSpec
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.state_arrays import as_real_array

_EDGE_TOLERANCE = 1e-9
_SCALAR_QUERY_MAX_DIM = 6  # beyond, 2^d corners in Python cost more than the numpy path


class GridValueFunction:
    """V on a :class:`GridSpec`, plus the system it was computed for (for the safe policy)."""

    def __init__(
        self,
        values: np.ndarray,
        spec: GridSpec,
        system: ControlAffineSystem,
        metadata: dict[str, Any] | None = None,
    ):
        values = np.ascontiguousarray(values, dtype=np.float64)
        if values.shape != tuple(spec.shape):
            raise StateError(f"values of shape {values.shape} do not match grid shape {spec.shape}")
        self.values = values
        self.spec = spec
        self.system = system
        self.metadata = dict(metadata or {})
        self.state_dim = spec.ndim
        self._flat = memoryview(values.reshape(-1))
        self._lower = [float(v) for v in spec.lower]
        self._shape = [int(n) for n in spec.shape]
        self._periodic = [bool(p) for p in spec.periodic]
        self._inv_h = [1.0 / h for h in spec.spacings]
        self._strides = [int(s // values.itemsize) for s in values.strides]

    # ------------------------------------------------------------------ queries
    def value(self, state: Any) -> float:
        """V(x) at one state."""
        return self.value_and_gradient(state)[0]

    def value_and_gradient(self, state: Any, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """V(x) and dV/dx at one state."""
        if not (type(state) is np.ndarray and state.dtype == np.float64 and state.shape == (self.state_dim,)):
            state = as_real_array(state, (self.state_dim,))  # the MPC's own states skip this
        if self.state_dim == 4:
            value, gradient = self._query_4d(state, extrapolate)
            return value, np.array(gradient)
        if self.state_dim <= _SCALAR_QUERY_MAX_DIM:
            value, gradient = self._query_scalar(state, extrapolate)
            return value, np.array(gradient)
        values, gradients = self.values_and_gradients(np.asarray(state, dtype=float)[None, :], extrapolate)
        return float(values[0]), gradients[0]

    def safe_control(self, state: Any) -> np.ndarray:
        """The HJ safe policy: argmax_u grad V(x) . f(x, u) over the control box."""
        x = as_real_array(state, (self.state_dim,))
        _, gradient = self.value_and_gradient(x, extrapolate=True)
        control = self.system.hamiltonian_maximizer(x, gradient)
        return self.system.effective_control(x, control)

    def safe_controls(self, states: np.ndarray) -> np.ndarray:
        """Batched safe policy for states of shape (N, ndim)."""
        states = as_real_array(states, (None, self.state_dim), "batch of states")
        _, gradients = self.values_and_gradients(states, extrapolate=True)
        controls = self.system.hamiltonian_maximizer(states, gradients)
        return self.system.effective_control(states, controls)

    def values_and_gradients(
        self, states: np.ndarray, extrapolate: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Batched V and dV/dx for states of shape (N, ndim)."""
        states = as_real_array(states, (None, self.state_dim), "batch of states")
        if not np.all(np.isfinite(states)):
            raise StateError("states contain NaN or inf")
        n_points = states.shape[0]
        low_index, weight_hi, high_index = [], [], []
        for axis in range(self.state_dim):
            n = self._shape[axis]
            position = (states[:, axis] - self._lower[axis]) * self._inv_h[axis]
            if self._periodic[axis]:
                position = np.mod(position, n)
                i0 = np.minimum(np.floor(position).astype(np.int64), n - 1)
                i1 = (i0 + 1) % n
            else:
                outside = (position < -_EDGE_TOLERANCE) | (position > n - 1 + _EDGE_TOLERANCE)
                if np.any(outside) and not extrapolate:
                    self._raise_outside(states[np.argmax(outside)], axis)
                position = np.clip(position, 0.0, n - 1)
                i0 = np.minimum(np.floor(position).astype(np.int64), n - 2)
                i1 = i0 + 1
            low_index.append(i0)
            high_index.append(i1)
            weight_hi.append(position - i0)
        values = np.zeros(n_points)
        gradients = np.zeros((n_points, self.state_dim))
        for corner in range(2**self.state_dim):
            bits = [(corner >> (self.state_dim - 1 - axis)) & 1 for axis in range(self.state_dim)]
            index = tuple(high_index[a] if b else low_index[a] for a, b in enumerate(bits))
            corner_values = self.values[index]
            factors = [weight_hi[a] if b else 1.0 - weight_hi[a] for a, b in enumerate(bits)]
            values += corner_values * np.prod(factors, axis=0)
            for axis in range(self.state_dim):
                others = np.prod([f for a, f in enumerate(factors) if a != axis], axis=0)
                sign = 1.0 if bits[axis] else -1.0
                gradients[:, axis] += sign * self._inv_h[axis] * corner_values * others
        return values, gradients

    def values_at(self, states: np.ndarray, extrapolate: bool = False) -> np.ndarray:
        """Batched V for states of shape (N, ndim)."""
        return self.values_and_gradients(states, extrapolate)[0]

    # ------------------------------------------------------------------ internals
    def _raise_outside(self, state: Any, axis: int) -> None:
        lo = self.spec.lower[axis]
        hi = self.spec.upper[axis]
        name = self.spec.axis_names[axis]
        raise StateError(
            f"state {np.asarray(state).tolist()} is outside the value grid: "
            f"{name} = {float(state[axis]):.4g} not in [{lo:.4g}, {hi:.4g}]"
        )

    def _cell(self, state: Any, extrapolate: bool) -> tuple[list[int], list[int], list[float]]:
        """Per axis: flat offsets of the cell's low and high nodes and the weight of the high one."""
        ndim = self.state_dim
        if len(state) != ndim:
            raise StateError(f"expected a state of size {ndim}, got {len(state)}")
        lo, hi, weights = [0] * ndim, [0] * ndim, [0.0] * ndim
        for axis in range(ndim):
            n = self._shape[axis]
            position = (float(state[axis]) - self._lower[axis]) * self._inv_h[axis]
            if self._periodic[axis]:
                if not math.isfinite(position):
                    raise StateError(f"state is not finite: {list(map(float, state))}")
                position %= n
                i0 = min(int(position), n - 1)
                i1 = i0 + 1 if i0 + 1 < n else 0
            else:
                if not (-_EDGE_TOLERANCE <= position <= n - 1 + _EDGE_TOLERANCE):  # NaN lands here too
                    if not math.isfinite(position):
                        raise StateError(f"state is not finite: {list(map(float, state))}")
                    if not extrapolate:
                        self._raise_outside(state, axis)
                position = min(max(position, 0.0), n - 1.0)
                i0 = min(int(position), n - 2)
                i1 = i0 + 1
            stride = self._strides[axis]
            lo[axis], hi[axis], weights[axis] = i0 * stride, i1 * stride, position - i0
        return lo, hi, weights

    def _query_scalar(self, state: Any, extrapolate: bool) -> tuple[float, list[float]]:
        """Multilinear value and exact gradient at one state of any (small) dimension, scalar code."""
        lo, hi, weights = self._cell(state, extrapolate)
        ndim, flat = self.state_dim, self._flat
        value = 0.0
        gradient = [0.0] * ndim
        for corner in range(1 << ndim):
            offset = 0
            factors = []
            for axis in range(ndim):
                if corner >> axis & 1:
                    offset += hi[axis]
                    factors.append(weights[axis])
                else:
                    offset += lo[axis]
                    factors.append(1.0 - weights[axis])
            v = flat[offset]
            product = 1.0
            for f in factors:
                product *= f
            value += v * product
            for axis in range(ndim):
                others = 1.0
                for b in range(ndim):
                    if b != axis:
                        others *= factors[b]
                gradient[axis] += (v * others if corner >> axis & 1 else -v * others)
        return value, [g * self._inv_h[a] for a, g in enumerate(gradient)]

    def _query_4d(self, state: Any, extrapolate: bool) -> tuple[float, list[float]]:
        """Scalar 4D multilinear value and exact gradient (the MPC hot path)."""
        offsets_lo, offsets_hi, weights = self._cell(state, extrapolate)
        flat = self._flat
        w0, w1, w2, w3 = weights
        # Reduce along the last axis first, carrying partial derivatives.
        a3lo, a3hi = offsets_lo[3], offsets_hi[3]
        lvl1_v, lvl1_d3 = [], []
        for o0 in (offsets_lo[0], offsets_hi[0]):
            for o1 in (offsets_lo[1], offsets_hi[1]):
                for o2 in (offsets_lo[2], offsets_hi[2]):
                    base = o0 + o1 + o2
                    c0 = flat[base + a3lo]
                    d = flat[base + a3hi] - c0
                    lvl1_v.append(c0 + w3 * d)
                    lvl1_d3.append(d)
        lvl2_v, lvl2_d2, lvl2_d3 = [], [], []
        for k in range(0, 8, 2):
            a, b = lvl1_v[k], lvl1_v[k + 1]
            da, db = lvl1_d3[k], lvl1_d3[k + 1]
            lvl2_v.append(a + w2 * (b - a))
            lvl2_d2.append(b - a)
            lvl2_d3.append(da + w2 * (db - da))
        lvl3 = []
        for k in (0, 2):
            a, b = lvl2_v[k], lvl2_v[k + 1]
            lvl3.append((
                a + w1 * (b - a),
                b - a,
                lvl2_d2[k] + w1 * (lvl2_d2[k + 1] - lvl2_d2[k]),
                lvl2_d3[k] + w1 * (lvl2_d3[k + 1] - lvl2_d3[k]),
            ))
        (va, d1a, d2a, d3a), (vb, d1b, d2b, d3b) = lvl3
        value = va + w0 * (vb - va)
        gradient = [
            (vb - va) * self._inv_h[0],
            (d1a + w0 * (d1b - d1a)) * self._inv_h[1],
            (d2a + w0 * (d2b - d2a)) * self._inv_h[2],
            (d3a + w0 * (d3b - d3a)) * self._inv_h[3],
        ]
        return value, gradient
