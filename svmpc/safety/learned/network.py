"""A SIREN-style MLP in plain JAX: sine activations, SIREN initialisation, linear output."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

Params = list[tuple[jnp.ndarray, jnp.ndarray]]


@dataclass(frozen=True)
class NetworkConfig:
    """Input size, hidden width and depth, first-layer frequency omega_0."""

    input_dim: int = 13
    width: int = 128
    depth: int = 3
    omega0: float = 5.0


def init_params(config: NetworkConfig, key: jax.Array) -> Params:
    """SIREN initialisation: U(-1/n, 1/n) on the first layer, U(-sqrt(6/n)/omega0, ...) after."""
    sizes = [config.input_dim] + [config.width] * config.depth + [1]
    params: Params = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        key, kw, kb = jax.random.split(key, 3)
        bound = 1.0 / n_in if i == 0 else float(np.sqrt(6.0 / n_in)) / config.omega0
        w = jax.random.uniform(kw, (n_in, n_out), minval=-bound, maxval=bound)
        b = jax.random.uniform(kb, (n_out,), minval=-1.0 / np.sqrt(n_in), maxval=1.0 / np.sqrt(n_in))
        params.append((w, b))
    return params


def apply(params: Params, z: jnp.ndarray, omega0: float) -> jnp.ndarray:
    """Scalar output for one input z (vmap for batches): sin(omega0 (W z + b)) layers, linear head."""
    h = z
    for w, b in params[:-1]:
        h = jnp.sin(omega0 * (h @ w + b))
    w, b = params[-1]
    return (h @ w + b)[0]

