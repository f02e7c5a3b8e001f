"""The braking-lookahead safe policy of the arm (the union's policy; see docs/learned_value.md).

Outside the certified braking set {V_b < 0} braking alone may hit an obstacle,
but another short manoeuvre may still lead into the set.  The lookahead policy
tries a small family of accelerations for one control step -- brake every joint
(the braking policy's step), or brake every joint but one, which goes to a bound
of its box (2n candidates) -- and applies the one whose next state has the
largest certified braking value V_b.  Inside {V_b >= 0} it brakes, so the
certificate holds from the first step there on.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value

SPEED_FRACTION = 0.98  # never accelerate a joint past 98% of its speed limit within one step (the MPC's back-off)


def braking_acceleration(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """Decelerate every joint at its bound, without reversing within one step.

    The JAX twin of :func:`svmpc.safety.braking_value.braking_acceleration` (one state, traceable).
    """
    v = x[spec.nq:]
    b = jnp.where(v > 0.0, -jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype))
    return -jnp.sign(v) * jnp.minimum(b, jnp.abs(v) / dt)


def candidate_accelerations(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """(2n + 1, n): braking, then braking with joint j at its lower or upper bound; speed-capped."""
    brake = braking_acceleration(spec, x, dt)
    a_lo, a_hi = jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype)
    eye = jnp.eye(spec.nq, dtype=x.dtype)
    to_lower = brake[None, :] * (1.0 - eye) + eye * a_lo[None, :]
    to_upper = brake[None, :] * (1.0 - eye) + eye * a_hi[None, :]
    cands = jnp.concatenate([brake[None, :], to_lower, to_upper])
    v = x[spec.nq:]
    cap = SPEED_FRACTION * jnp.asarray(spec.v_max, x.dtype)
    return jnp.clip(cands, jnp.minimum((-cap - v) / dt, 0.0), jnp.maximum((cap - v) / dt, 0.0))


def step_model(x: jnp.ndarray, a: jnp.ndarray, dt: float) -> jnp.ndarray:
    """Exact double-integrator step under constant acceleration a."""
    n = x.shape[0] // 2
    q, v = x[:n], x[n:]
    return jnp.concatenate([q + v * dt + 0.5 * a * dt * dt, v + a * dt])


def lookahead_acceleration(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """The policy's acceleration at one state (brake where V_b >= 0, else the best candidate)."""
    cands = candidate_accelerations(spec, x, dt)
    nexts = jax.vmap(lambda a: step_model(x, a, dt))(cands)
    scores = jax.vmap(lambda s: braking_value(spec, s))(nexts)
    best = cands[jnp.argmax(scores)]
    return jnp.where(braking_value(spec, x) >= 0.0, cands[0], best)


class LookaheadPolicy:
    """Batch numpy front-end of :func:`lookahead_acceleration` (one jitted float32 path for all callers).

    Certified states (V_b >= 0, float32 JAX port) brake without evaluating the
    candidates; the others run the lookahead in padded blocks of a few fixed sizes.
    """

    def __init__(self, spec: ArmSafetySpec, control_dt: float) -> None:
        self.spec = spec
        self.control_dt = float(control_dt)
        self._accel = jax.jit(jax.vmap(lambda x: lookahead_acceleration(spec, x, self.control_dt)))
        self._brake = jax.jit(jax.vmap(lambda x: braking_acceleration(spec, x, self.control_dt)))
        self._braking = jax.jit(jax.vmap(lambda x: braking_value(spec, x)))

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """Accelerations (k, n) for states (k, 2n)."""
        n = self.spec.nq
        x = np.asarray(states, np.float32).reshape(-1, 2 * n)
        out = padded_map(self._brake, x).reshape(-1, n)
        todo = np.flatnonzero(self.braking_values(x) < 0.0)
        if todo.size:
            out[todo] = padded_map(self._accel, x[todo]).reshape(-1, n)
        return out

    def braking_values(self, states: np.ndarray) -> np.ndarray:
        """V_b (float32 JAX port) for states (k, 2n): the switch the policy uses."""
        return padded_map(self._braking, np.asarray(states, np.float32).reshape(-1, 2 * self.spec.nq)).reshape(-1)


def padded_map(fn, x: np.ndarray, sizes: tuple[int, ...] = (1, 64, 256, 1024)):
    """fn over the rows of x in blocks padded to a few fixed sizes (no recompilation per call size).

    fn returns an array or a tuple of arrays with one leading row per input row; the
    result has the same structure, as float64 numpy arrays.
    """
    out = []
    i, n = 0, x.shape[0]
    while i < n:
        left = n - i
        size = next((s for s in sizes if s >= left), sizes[-1])
        block = x[i:i + size]
        pad = size - block.shape[0]
        if pad:
            block = np.concatenate([block, np.repeat(block[-1:], pad, axis=0)])
        result = fn(jnp.asarray(block))
        parts = result if isinstance(result, tuple) else (result,)
        out.append(tuple(np.asarray(part, np.float64)[: size - pad] for part in parts))
        i += size
    if not out:
        return np.zeros((0,))
    joined = tuple(np.concatenate(column) for column in zip(*out))
    return joined if len(joined) > 1 else joined[0]
