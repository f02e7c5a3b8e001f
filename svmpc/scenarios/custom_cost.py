"""A user's task cost r(x, u), phi(x) written in jax.numpy.

It is added to the goal cost (which planners may swap at run time) on every
MPC node; its derivatives come from JAX (gradient and Hessian, batched over
the horizon).  SQP needs a convex local model: pass costs whose Hessian is
positive semi-definite where the robot goes, or accept that CSQP's QP may
need more iterations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.errors import ConfigError


@dataclass(frozen=True)
class CustomCost:
    """``running(x, u) -> scalar`` on nodes 0..h-1, ``terminal(x) -> scalar`` on node h (either may be None)."""

    running: Callable[[Any, Any], Any] | None = None
    terminal: Callable[[Any], Any] | None = None
    name: str = "custom"

    def check(self, state_dim: int, control_dim: int) -> None:
        """Both functions return a finite scalar on a probe state (ConfigError otherwise)."""
        import jax
        import jax.numpy as jnp

        x = jnp.full((state_dim,), 0.1, dtype=jnp.float32)
        u = jnp.full((control_dim,), 0.1, dtype=jnp.float32)
        for label, function, args in (("running", self.running, (x, u)), ("terminal", self.terminal, (x,))):
            if function is None:
                continue
            try:
                out = jax.eval_shape(function, *args)
                value = np.asarray(function(*args))
            except Exception as exc:  # noqa: BLE001 - user code
                raise ConfigError(f"cost '{self.name}': the {label} cost fails on a probe state: "
                                  f"{type(exc).__name__}") from None
            if tuple(out.shape) != ():
                raise ConfigError(f"cost '{self.name}': the {label} cost must return a scalar, got shape "
                                  f"{tuple(out.shape)}")
            if not np.isfinite(value):
                raise ConfigError(f"cost '{self.name}': the {label} cost is not finite at a probe state")
