"""What DeepReach-style training needs of a system: :class:`LearnedValueProblem`.

The avoid value with time-to-go tau, V(x, tau) = max_u min_{s <= tau} l(x(s)), solves

    min{ l(x) - V,  H(x, grad_x V) - dV/dtau } = 0,   V(x, 0) = l(x),

with H(x, p) = max_u p . f(x, u).  A problem gives l, H, a state box to sample, an upper
bound B(x, tau) >= V with B(x, 0) = l(x) (the value model's base: l itself, or more
structure), optionally a certified lower bound (hinge labels) and the maximising control.
:class:`ControlAffineProblem` is any x' = f(x) + G(x) u with box controls, where
H = p . f(x) + sum_j max(lo_j (p G)_j, hi_j (p G)_j) in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.errors import ConfigError

JaxFn = Callable[..., jnp.ndarray]


class LearnedValueProblem(Protocol):
    """The avoid problem of one system (JAX functions of one state)."""

    state_dim: int
    periodic_axes: tuple[int, ...]
    lower_bound: JaxFn | None  # x -> a certified lower bound of V(x, tau) for every tau, or None

    def state_box(self) -> tuple[np.ndarray, np.ndarray]: ...
    def failure(self, x: jnp.ndarray) -> jnp.ndarray: ...
    def bound(self, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray: ...
    def hamiltonian(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray: ...
    def optimal_control(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray: ...


def hj_residual(problem: LearnedValueProblem, value_fn: JaxFn) -> JaxFn:
    """r(x, tau) = min{ l(x) - V, H(x, grad_x V) - dV/dtau } for one state (zero on the solution)."""
    grad_fn = jax.value_and_grad(value_fn, argnums=(0, 1))

    def residual(x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        value, (g_x, g_tau) = grad_fn(x, tau)
        return jnp.minimum(problem.failure(x) - value, problem.hamiltonian(x, g_x) - g_tau)

    return residual


def box_hamiltonian(p: jnp.ndarray, drift: jnp.ndarray, matrix: jnp.ndarray, lo: jnp.ndarray,
                    hi: jnp.ndarray) -> jnp.ndarray:
    """max over the box lo <= u <= hi of p . (f + G u)."""
    direction = p @ matrix
    return jnp.dot(p, drift) + jnp.sum(jnp.maximum(direction * lo, direction * hi))


@dataclass(frozen=True, eq=False)
class ControlAffineProblem:
    """x' = f(x) + G(x) u, u in a box, failure margin l(x) in JAX: any JaxControlAffineSystem.

    Saturated axes (the grid solver's speed limits) are the box's faces: the PDE is
    trained inside the box, where saturation never acts.
    """

    system: Any  # a ControlAffineSystem whose drift / control_matrix accept xp=jax.numpy
    margin: JaxFn  # l(x), one state
    lower: np.ndarray
    upper: np.ndarray
    lower_bound: JaxFn | None = None

    @property
    def state_dim(self) -> int:
        return int(self.system.state_dim)

    @property
    def periodic_axes(self) -> tuple[int, ...]:
        return tuple(getattr(self.system, "periodic_axes", ()))

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.lower, float), np.asarray(self.upper, float)

    def failure(self, x: jnp.ndarray) -> jnp.ndarray:
        return self.margin(x)

    def bound(self, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        return self.margin(x)

    def hamiltonian(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        lo, hi = (jnp.asarray(b, x.dtype) for b in (self.system.control_lower, self.system.control_upper))
        return box_hamiltonian(p, self.system.drift(x, jnp), self.system.control_matrix(x, jnp), lo, hi)

    def optimal_control(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        lo, hi = (jnp.asarray(b, x.dtype) for b in (self.system.control_lower, self.system.control_upper))
        direction = p @ self.system.control_matrix(x, jnp)
        return jnp.where(direction > 0.0, hi, jnp.where(direction < 0.0, lo, 0.0))


def jax_margin(failure: Any) -> JaxFn:
    """l(x) in JAX of a failure geometry: its ``margin_jax`` (every svmpc failure geometry has one)."""
    margin = getattr(failure, "margin_jax", None)
    if not callable(margin):
        raise ConfigError(f"a learned value needs a failure with margin_jax, got a {type(failure).__name__}")
    return margin


def scenario_problem(scenario: Any) -> ControlAffineProblem:
    """The problem of a generic scenario (svmpc.scenarios.Scenario): its system, failure and sampling box."""
    lower, upper = scenario.sampling_box()
    return ControlAffineProblem(scenario.system, jax_margin(scenario.failure), lower, upper)
