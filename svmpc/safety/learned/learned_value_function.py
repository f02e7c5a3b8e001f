"""A learned value at its verified level: ``value(x) = V(x, T) - delta`` (a SafetyValueFunction).

SV-MPC's terminal row ``value(x_h) >= margin`` means ``V(x_h, T) >= delta + margin``,
and the safe set {value >= 0} is the verified {V >= delta}.  Queries run in JAX
(float32), single states and batches alike.  The safe policy maximises the
Hamiltonian on grad V (bang-bang for box controls).  For the arm, the value is used
as the learned branch of :class:`~svmpc.safety.learned.union_value_function.BrakingUnionValueFunction`.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.errors import StateError
from svmpc.safety.learned.checkpoint import Checkpoint
from svmpc.safety.learned.value_model import ValueModel


class LearnedValueFunction:
    """V(x, T) - delta of a trained model; implements SafetyValueFunction."""

    def __init__(self, model: ValueModel, params: Any, delta: float, checkpoint: Checkpoint | None = None) -> None:
        self.model, self.checkpoint, self.delta = model, checkpoint, float(delta)
        self.problem = model.problem
        self.state_dim = int(self.problem.state_dim)
        self._params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in params]
        self._batched = model.batched_value_and_grad()
        tau = jnp.float32(model.horizon)
        grad = jax.value_and_grad(model.value, argnums=1)
        self._single = jax.jit(lambda p, x: grad(p, x, tau))
        self._policy = jax.jit(jax.vmap(self.problem.optimal_control))

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint, problem: Any, delta: float) -> "LearnedValueFunction":
        """The value of loaded weights for ``problem`` at level ``delta``."""
        model = ValueModel(problem, checkpoint.network, checkpoint.horizon, checkpoint.output_scale)
        return cls(model, checkpoint.params, delta, checkpoint)

    def _state(self, state: Any) -> np.ndarray:
        x = np.asarray(state, dtype=float)
        if x.shape != (self.state_dim,) or not np.all(np.isfinite(x)):
            raise StateError(f"state: expected {self.state_dim} finite numbers, got shape {x.shape}")
        return x

    # -- the protocol -----------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """V(x, T) - delta."""
        return self.value_and_gradient(state)[0]

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """V(x, T) - delta and dV/dx."""
        x = self._state(state)
        if math.isinf(self.delta):  # nothing verified: the branch is never the larger one
            return -math.inf, np.zeros(self.state_dim)
        v, g = self._single(self._params, jnp.asarray(x, jnp.float32))
        return float(v) - self.delta, np.asarray(g, np.float64)

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """The control maximising the Hamiltonian on grad V."""
        return self.batch_policy(self._state(state)[None])[0]

    # -- batches ----------------------------------------------------------------
    def batch_value_and_gradient(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """V(x, T) (without delta) and dV/dx for many states."""
        x = jnp.asarray(np.asarray(states, np.float32).reshape(-1, self.state_dim))
        values, grads = self._batched(self._params, x, jnp.float32(self.model.horizon))
        return np.asarray(values, np.float64), np.asarray(grads, np.float64)

    def batch_values(self, states: np.ndarray) -> np.ndarray:
        """V(x, T) - delta for many states."""
        return self.batch_value_and_gradient(states)[0] - self.delta

    def batch_policy(self, states: np.ndarray) -> np.ndarray:
        """The safe policy for many states (n, control_dim)."""
        x = np.asarray(states, np.float32).reshape(-1, self.state_dim)
        _, grads = self.batch_value_and_gradient(x)
        return np.asarray(self._policy(jnp.asarray(x), jnp.asarray(grads, jnp.float32)), np.float64)
