"""The per-node numbers the MPC needs from a system and a user cost, compiled once.

For node (x, u): x+ = x + dt (f(x) + G(x) u), A = dx+/dx, B = dx+/du (JAX's
forward-mode Jacobians) and, with a user running cost r, r and its gradient
and Hessian blocks; for the terminal node phi with its gradient and Hessian.
Each is compiled to plain Python scalar code from its JAX trace
(:mod:`svmpc.systems.scalar_code`; ~0.6 us for a Dubins node against ~17 us
for a jitted JAX call) or, where the trace does not translate, jitted.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from svmpc.scenarios.custom_cost import CustomCost
from svmpc.systems.jax_system import JaxControlAffineSystem
from svmpc.systems.scalar_code import fast_function


class NodeFunctions:
    """Compiled node evaluations and where each quantity sits in their flat outputs."""

    def __init__(self, system: JaxControlAffineSystem, time_step: float, cost: CustomCost | None = None):
        import jax
        import jax.numpy as jnp

        n, m = system.state_dim, system.control_dim
        self.n, self.m, self.dt = n, m, float(time_step)
        single, _ = system.euler_functions()
        running = cost.running if cost is not None else None
        terminal = cost.terminal if cost is not None else None
        self.with_running_cost = running is not None
        dt = self.dt

        def node(x, u):
            xnext, a, b = single(x, u, dt)
            parts = (xnext, a.reshape(-1), b.reshape(-1))
            if running is not None:
                cx, cu = jax.grad(running, argnums=(0, 1))(x, u)
                (hxx, hxu), (_, huu) = jax.hessian(running, argnums=(0, 1))(x, u)
                parts += (jnp.reshape(running(x, u), (1,)), cx, cu, hxx.reshape(-1), huu.reshape(-1),
                          hxu.reshape(-1))
            return parts

        x0 = (system.state_lower + system.state_upper) / 2.0
        u0 = (system.control_lower + system.control_upper) / 2.0
        self.running = fast_function(node, [x0, u0], "node")
        self.backend = self.running.backend
        self.terminal = None
        if terminal is not None:
            def terminal_node(x):
                return jnp.concatenate([jnp.reshape(terminal(x), (1,)), jax.grad(terminal)(x),
                                        jax.hessian(terminal)(x).reshape(-1)])

            self.terminal = fast_function(terminal_node, [x0], "terminal")
            if self.terminal.backend != self.backend:
                self.backend = f"{self.backend} (terminal cost: {self.terminal.backend})"
        self.slices: dict[str, slice] = {}
        start = 0
        names = ("xnext", "A", "B", "c", "cx", "cu", "cxx", "cuu", "cxu")
        for name, size in zip(names, self.running.sizes):
            self.slices[name] = slice(start, start + size)
            start += size

    def buffers(self, xnext: np.ndarray) -> list[np.ndarray]:
        """Flat output buffers of one node (``xnext`` is the data's own; the rest scratch), constants filled."""
        buffers = [xnext] + [np.zeros(size) for size in self.running.sizes[1:]]
        self.running.fill_constants(*buffers)
        return buffers

    def write(self, x: np.ndarray, u: np.ndarray, buffers: list[np.ndarray]) -> None:
        """Evaluate a running node at (x, u) into ``buffers`` (from :meth:`buffers`)."""
        self.running.write(x, u, *buffers)

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Flat outputs of a running node (index them with :attr:`slices`)."""
        return np.asarray(self.running(x, u), dtype=float)

    def evaluate_terminal(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
        """(phi, dphi/dx, d2phi/dx2) of the user terminal cost, or None without one."""
        if self.terminal is None:
            return None
        out = np.asarray(self.terminal(x), dtype=float)
        n = self.n
        return float(out[0]), out[1:1 + n], out[1 + n:].reshape(n, n)


def compiled_failure_function(function: Any, state_dim: int, example: np.ndarray) -> tuple[Any, str]:
    """(x -> (l(x), dl/dx...) flattened) for a user failure margin written in jax.numpy."""
    import jax
    import jax.numpy as jnp

    code = fast_function(lambda x: jnp.concatenate([jnp.reshape(function(x), (1,)), jax.grad(function)(x)]),
                         [np.asarray(example, dtype=float).reshape(state_dim)], "failure")
    return code, code.backend
