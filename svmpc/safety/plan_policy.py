"""The plan-then-brake safe policy of the arm: a short optimised plan into the braking set, then braking.

From a state outside the certified braking set, the policy plans h control steps
of piecewise-constant accelerations in the box that *maximise the worst margin*

    y_h(x) = max( V_b(x),  min( l(x), min_t l(x_t), min_t l(x_{t+1/2}), V_b(x_h) ) )

on the double-integrator model (l at every step end and midpoint, the certified
braking value at the plan's end), then follows the plan open loop and brakes once
the braking set is reached.  Every term is achieved by an admissible policy, so a
nonnegative y_h is a lower bound on the avoid value V_s (up to the midpoint
sampling of l): the labels of the fine-tuning and the policy the verification
rolls out.

The plan is found by Adam on a soft-min (temperature ``temperature``) of the
margins, with accelerations a = mid + half tanh(w) inside the box, started from
the braking sequence; the *hard* min of the best iterate is what y_h reports.
Compared with the one-step braking lookahead it saves about the same states but
with larger margins (30,000 band states: y >= 1 mm on 62.3% against 34.6%,
docs/learned_value.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from svmpc.safety.braking_value import braking_acceleration as braking_acceleration_numpy
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, braking_value, failure_value
from svmpc.safety.learned.lookahead_policy import braking_acceleration, padded_map, step_model


@dataclass(frozen=True)
class PlanConfig:
    """Plan length (control steps) and the optimiser's iterations, step size and soft-min temperature."""

    horizon: int = 15
    iterations: int = 150
    learning_rate: float = 0.05
    temperature: float = 2e-3


def plan_margins(spec: ArmSafetySpec, x0: jnp.ndarray, accelerations: jnp.ndarray, dt: float) -> jnp.ndarray:
    """l at every step's midpoint and end, then V_b at the plan's end (2 h + 1 margins)."""

    def body(x, a):
        mid = step_model(x, a, 0.5 * dt)
        end = step_model(x, a, dt)
        return end, jnp.stack([failure_value(spec, mid), failure_value(spec, end)])

    end, margins = jax.lax.scan(body, x0, accelerations)
    return jnp.concatenate([margins.reshape(-1), braking_value(spec, end)[None]])


def braking_plan(spec: ArmSafetySpec, x0: jnp.ndarray, dt: float, horizon: int) -> jnp.ndarray:
    """(h, n) accelerations of the braking policy from x0 (the optimiser's start)."""

    def body(x, _):
        a = braking_acceleration(spec, x, dt)
        return step_model(x, a, dt), a

    _, accelerations = jax.lax.scan(body, x0, None, length=horizon)
    return accelerations


def plan_value(spec: ArmSafetySpec, x0: jnp.ndarray, dt: float, config: PlanConfig) -> tuple[jnp.ndarray, jnp.ndarray]:
    """y_h(x0) of the module docstring and the (h, n) plan that achieves it (one state, traceable)."""
    a_lo, a_hi = jnp.asarray(spec.a_lower, x0.dtype), jnp.asarray(spec.a_upper, x0.dtype)
    mid, half = (a_lo + a_hi) / 2, (a_hi - a_lo) / 2

    def accelerations(w):
        return mid + half * jnp.tanh(w)

    def soft_worst(w):
        z = plan_margins(spec, x0, accelerations(w), dt)
        return -config.temperature * jax.nn.logsumexp(-z / config.temperature)

    def hard_worst(w):
        return jnp.min(plan_margins(spec, x0, accelerations(w), dt))

    optimiser = optax.adam(config.learning_rate)
    ascent = jax.grad(lambda w: -soft_worst(w))
    w0 = jnp.arctanh(jnp.clip((braking_plan(spec, x0, dt, config.horizon) - mid) / half, -0.95, 0.95))

    def body(carry, _):
        w, state, best, best_w = carry
        updates, state = optimiser.update(ascent(w), state)
        w = optax.apply_updates(w, updates)
        value = hard_worst(w)
        better = value > best
        return (w, state, jnp.where(better, value, best), jnp.where(better, w, best_w)), None

    init = (w0, optimiser.init(w0), hard_worst(w0), w0)
    (_, _, best, best_w), _ = jax.lax.scan(body, init, None, length=config.iterations)
    return _achieved_value(spec, x0, best), accelerations(best_w)


def _achieved_value(spec: ArmSafetySpec, x0: jnp.ndarray, worst_margin: jnp.ndarray) -> jnp.ndarray:
    """y_h of a plan whose worst margin (l along it, V_b at its end) is ``worst_margin``."""
    return jnp.maximum(braking_value(spec, x0), jnp.minimum(failure_value(spec, x0), worst_margin))


def plan_replay_value(spec: ArmSafetySpec, x0: jnp.ndarray, accelerations: jnp.ndarray, dt: float) -> jnp.ndarray:
    """The y_h that following ``accelerations`` from x0 achieves (as :func:`plan_value` reports for its own plan)."""
    return _achieved_value(spec, x0, jnp.min(plan_margins(spec, x0, accelerations, dt)))


class PlanValues:
    """Batch numpy front-end of :func:`plan_value` (jitted float32, padded blocks)."""

    def __init__(self, spec: ArmSafetySpec, control_dt: float, config: PlanConfig = PlanConfig()) -> None:
        self.spec, self.config, self.control_dt = spec, config, float(control_dt)
        self._solve = jax.jit(jax.vmap(lambda x: plan_value(spec, x, self.control_dt, config)))

        self._replay = jax.jit(lambda x, a: plan_replay_value(spec, x, a, self.control_dt))

    def replay(self, state: np.ndarray, accelerations: np.ndarray) -> float:
        """y_h of one given plan from ``state`` (the plan is not optimised): is a prepared plan still good here?"""
        x = jnp.asarray(np.asarray(state, np.float32).reshape(2 * self.spec.nq))
        return float(self._replay(x, jnp.asarray(accelerations, jnp.float32)))

    def __call__(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """y_h (k,) and plans (k, h, n) for states (k, 2n), in blocks padded to a few fixed sizes."""
        n = self.spec.nq
        x = np.asarray(states, np.float32).reshape(-1, 2 * n)
        if not x.shape[0]:
            return np.zeros(0), np.zeros((0, self.config.horizon, n))
        return padded_map(self._solve, x, sizes=(1, 64, 512))


class PlanThenBrakePolicy:
    """The plan-then-brake policy for a fixed batch of rollouts (states -> accelerations, stateful).

    A row outside the braking set gets one plan from its state at the first call and
    follows it open loop, one action per call; a row in the braking set, or whose plan
    is used up, brakes.  Call it once per control step with every row
    (``alive_only=False`` in the rollouts).
    """

    def __init__(self, values: PlanValues, braking_values) -> None:
        self.values = values
        self.braking_values = braking_values
        self._plans: np.ndarray | None = None
        self._step: np.ndarray | None = None

    def __call__(self, states: np.ndarray) -> np.ndarray:
        nq = self.values.spec.nq
        x = np.asarray(states, float).reshape(-1, 2 * nq)
        n, h = x.shape[0], self.values.config.horizon
        inside = self.braking_values(x) >= 0.0
        if self._plans is None or self._plans.shape[0] != n:
            self._plans, self._step = np.zeros((n, h, nq)), np.full(n, h)
            todo = np.flatnonzero(~inside)
            if todo.size:
                _, plans = self.values(x[todo])
                self._plans[todo], self._step[todo] = plans, 0
        spec = self.values.spec
        out = braking_acceleration_numpy(x[:, nq:], np.asarray(spec.a_lower), np.asarray(spec.a_upper),
                                         self.values.control_dt)
        self._step[inside] = h  # reached the braking set: the plan is done
        follow = np.flatnonzero(self._step < h)
        out[follow] = self._plans[follow, self._step[follow]]
        self._step[follow] += 1
        return out
