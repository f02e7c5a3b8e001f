"""The braking-lookahead safe policy of the arm and the policy-value labels it gives.

Outside the certified braking set {V_b < 0} braking alone may hit the cylinder,
but another short manoeuvre may still lead into the set.  The lookahead policy
tries a small family of accelerations for one control step -- brake every joint
(the braking policy's step), or brake every joint but one, which goes to a bound
of its box (12 candidates) -- and applies the one whose next state has the
largest certified braking value V_b.  Inside {V_b >= 0} it brakes, so the
certificate holds from the first step there on.

Rolled out on the double-integrator model, the policy gives a *label* for any
state x: with s the first control step at which V_b(x_s) >= 0 (or the end of
the rollout),

    y(x) = max( V_b(x),  min( min_{t < s} l(x_t),  V_b(x_s) ) ),

the value reached by "look ahead until certified, then brake" (or by braking at
once).  Every term is achieved by an admissible policy, so y is a lower bound of
the avoid value V_s (up to the control-step sampling of l): a correct,
two-policy label for the learned value (the MPC-guided DeepReach idea with a
policy that is cheap to evaluate but too slow for an MPC's terminal constraint).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, failure_value
from svmpc.systems.kuka_iiwa import NQ

SPEED_FRACTION = 0.98  # never accelerate a joint past 98% of its speed limit within one step (the MPC's back-off)


def braking_acceleration(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """Decelerate every joint at its bound, without reversing within one step.

    The JAX twin of :func:`svmpc.safety.braking_value.braking_acceleration` (one state, traceable).
    """
    v = x[NQ:]
    b = jnp.where(v > 0.0, -jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype))
    return -jnp.sign(v) * jnp.minimum(b, jnp.abs(v) / dt)


def candidate_accelerations(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """(13, 6): braking, then braking with joint j at its lower or upper bound; speed-capped."""
    brake = braking_acceleration(spec, x, dt)
    a_lo, a_hi = jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype)
    eye = jnp.eye(NQ, dtype=x.dtype)
    to_lower = brake[None, :] * (1.0 - eye) + eye * a_lo[None, :]
    to_upper = brake[None, :] * (1.0 - eye) + eye * a_hi[None, :]
    cands = jnp.concatenate([brake[None, :], to_lower, to_upper])
    v = x[NQ:]
    cap = SPEED_FRACTION * jnp.asarray(spec.v_max, x.dtype)
    return jnp.clip(cands, jnp.minimum((-cap - v) / dt, 0.0), jnp.maximum((cap - v) / dt, 0.0))


def step_model(x: jnp.ndarray, a: jnp.ndarray, dt: float) -> jnp.ndarray:
    """Exact double-integrator step under constant acceleration a."""
    q, v = x[:NQ], x[NQ:]
    return jnp.concatenate([q + v * dt + 0.5 * a * dt * dt, v + a * dt])


def lookahead_acceleration(spec: ArmSafetySpec, x: jnp.ndarray, dt: float) -> jnp.ndarray:
    """The policy's acceleration at one state (brake where V_b >= 0, else the best candidate)."""
    cands = candidate_accelerations(spec, x, dt)
    nexts = jax.vmap(lambda a: step_model(x, a, dt))(cands)
    scores = jax.vmap(lambda s: braking_value(spec, s))(nexts)
    best = cands[jnp.argmax(scores)]
    return jnp.where(braking_value(spec, x) >= 0.0, cands[0], best)


def policy_value_label(spec: ArmSafetySpec, x0: jnp.ndarray, dt: float, steps: int) -> jnp.ndarray:
    """y(x0) of the module docstring, on the double-integrator model over at most ``steps`` control steps.

    A rollout ends when it is certified (V_b >= 0), when it fails (l < 0: the
    label is then that negative l, which marks failure but bounds nothing) or after
    ``steps`` steps (the label then includes V_b of the last state, < 0).
    """

    def running(carry):
        k, x, done, worst = carry
        return (k < steps) & ~done

    def body(carry):
        k, x, done, worst = carry
        vb = braking_value(spec, x)
        l = failure_value(spec, x)
        certified = vb >= 0.0
        worst = jnp.minimum(worst, jnp.where(certified, vb, l))
        done = certified | (l < 0.0)
        x = jnp.where(done, x, step_model(x, lookahead_acceleration(spec, x, dt), dt))
        return k + 1, x, done, worst

    init = (jnp.asarray(0), x0, jnp.asarray(False), jnp.asarray(jnp.inf, x0.dtype))
    _, x, done, worst = jax.lax.while_loop(running, body, init)
    worst = jnp.where(done, worst, jnp.minimum(worst, braking_value(spec, x)))
    return jnp.maximum(braking_value(spec, x0), worst)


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
        """Accelerations (n, 6) for states (n, 12)."""
        x = np.asarray(states, np.float32).reshape(-1, 2 * NQ)
        out = padded_map(self._brake, x).reshape(-1, NQ)
        todo = np.flatnonzero(self.braking_values(x) < 0.0)
        if todo.size:
            out[todo] = padded_map(self._accel, x[todo]).reshape(-1, NQ)
        return out

    def braking_values(self, states: np.ndarray) -> np.ndarray:
        """V_b (float32 JAX port) for states (n, 12): the switch the policy uses."""
        return padded_map(self._braking, np.asarray(states, np.float32).reshape(-1, 2 * NQ)).reshape(-1)


def policy_value_labels(spec: ArmSafetySpec, states: np.ndarray, dt: float, steps: int, chunk: int = 256,
                        progress=None) -> np.ndarray:
    """y(x) for many states (float32 JAX): certified states are labelled V_b, the rest rolled out in chunks."""
    braking = jax.jit(jax.vmap(lambda x: braking_value(spec, x)))
    label = jax.jit(jax.vmap(lambda x: policy_value_label(spec, x, dt, steps)))
    x = np.asarray(states, np.float32).reshape(-1, 2 * NQ)
    y = padded_map(braking, x).reshape(-1)
    todo = np.flatnonzero(y < 0.0)
    for i in range(0, todo.size, chunk):
        idx = todo[i:i + chunk]
        y[idx] = padded_map(label, x[idx], sizes=(chunk,)).reshape(-1)
        if progress is not None:
            progress("labels", min(i + chunk, todo.size), todo.size)
    return y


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
