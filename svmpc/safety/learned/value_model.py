"""The learned value's functional form: V(x, tau) = B(x, tau) - tau * scale * softplus(NN(z(x, tau))).

DeepReach's exact boundary condition V = l + tau * NN, with structure: B is the
problem's upper bound (l itself, or for the arm the min of the cylinder distance now,
the *exact* per-joint range values and the speed margins).  B(x, 0) = l(x), so
V(x, 0) = l(x) exactly, and V <= B; the network only has to learn how much lower the
failure set makes V.  Inputs are normalised to [-1, 1] over the state box and the
time-to-go horizon (periodic axes wrapped into the box first).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.safety.learned import network
from svmpc.safety.learned.network import NetworkConfig, Params


@dataclass(frozen=True, eq=False)
class ValueModel:
    """How network parameters map to V(x, tau) for one problem (a LearnedValueProblem)."""

    problem: Any
    network: NetworkConfig
    horizon: float = 1.0  # the largest time-to-go trained
    output_scale: float = 1.0

    def normalise(self, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        """z = (x scaled to [-1, 1] over the state box, 2 tau / T - 1)."""
        lo, hi = self.problem.state_box()
        centre = jnp.asarray((lo + hi) / 2, x.dtype)
        half = jnp.asarray((hi - lo) / 2, x.dtype)
        for axis in self.problem.periodic_axes:
            x = x.at[axis].set(jnp.mod(x[axis] - lo[axis], hi[axis] - lo[axis]) + lo[axis])
        return jnp.concatenate([(x - centre) / half, (2.0 * tau / self.horizon - 1.0)[None]])

    def value(self, params: Params, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        """V(x, tau) for one state."""
        out = network.apply(params, self.normalise(x, tau), self.network.omega0)
        return self.problem.bound(x, tau) - tau * self.output_scale * jax.nn.softplus(out)

    def batched_value_and_grad(self):
        """A jitted (params, X, tau) -> (V (n,), dV/dx (n, d)) at one time-to-go."""
        grad_fn = jax.value_and_grad(self.value, argnums=1)
        return jax.jit(jax.vmap(grad_fn, in_axes=(None, 0, None)))


def params_to_numpy(params: Params) -> list[tuple[np.ndarray, np.ndarray]]:
    """Copy the parameters to numpy float32 arrays."""
    return [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in params]
