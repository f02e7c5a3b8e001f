"""The continuous path of an RK4 step between its samples: cubic Hermite dense output.

The plant integrates one control period with ``substeps`` classical RK4 steps.  Between two
substep states x_a, x_b (rates f_a, f_b, the control and disturbance held), the cubic Hermite
interpolant

    p(s) = (2s^3 - 3s^2 + 1) x_a + (s^3 - 2s^2 + s) h f_a + (-2s^3 + 3s^2) x_b + (s^3 - s^2) h f_b

is a third-order accurate dense output of the solution (local error O(h^4)), the standard
continuous extension of RK4.  A referee evaluates the failure margin on it at ``samples``
points per substep, so a corner cut between two control samples is seen.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DENSE_SAMPLES = 8  # points per RK4 substep: 4 substeps of a 10 ms period are checked every 0.31 ms


@dataclass(frozen=True)
class DensePath:
    """One control period: the state it ends in and the dense samples along the way (the end included)."""

    end: np.ndarray  # (n,) or (N, n): exactly the state ``rk4_step(x, u, dt, substeps, d)`` returns
    samples: np.ndarray  # (substeps * samples, n) or (substeps * samples, N, n), in time order


def rk4_dense_path(system: Any, state: np.ndarray, control: np.ndarray, dt: float, substeps: int,
                   disturbance: np.ndarray | None = None, samples: int = DENSE_SAMPLES) -> DensePath:
    """Integrate one period as ``system.rk4_step`` does (one substep at a time) and sample its path.

    ``state`` is one state (n,) or a batch (N, n) with controls of the same leading shape.  The end
    state is bit-identical to ``system.rk4_step(state, control, dt, substeps, disturbance)`` for the
    shipped systems (pinned by the tests); saturated axes of the samples are clamped like the plant's.
    """
    if substeps < 1 or samples < 1:
        raise ValueError("substeps and samples must be >= 1")
    x = np.array(state, dtype=float)
    u = np.asarray(control, dtype=float)
    h = dt / substeps
    nodes = [x]
    for _ in range(substeps):
        nodes.append(system.rk4_step(nodes[-1], u, h, 1, disturbance))
    stacked = np.stack(nodes)  # (substeps + 1, [N,] n)
    flat = stacked.reshape(-1, x.shape[-1])
    controls = np.broadcast_to(u, x.shape[:-1] + u.shape[-1:])
    flat_controls = np.broadcast_to(controls, (substeps + 1,) + controls.shape).reshape(-1, u.shape[-1])
    rates = np.asarray(system.dynamics(flat, np.ascontiguousarray(flat_controls)), dtype=float).reshape(stacked.shape)
    if disturbance is not None:
        rates = rates + np.asarray(disturbance, dtype=float)
    s = np.arange(1, samples + 1, dtype=float) / samples
    weights = (2 * s**3 - 3 * s**2 + 1, (s**3 - 2 * s**2 + s) * h, -2 * s**3 + 3 * s**2, (s**3 - s**2) * h)
    extra = (1,) * (stacked.ndim - 1)
    a, b, fa, fb = (arr[:, None] for arr in (stacked[:-1], stacked[1:], rates[:-1], rates[1:]))
    w = [wk.reshape((1, samples) + extra) for wk in weights]
    dense = w[0] * a + w[1] * fa + w[2] * b + w[3] * fb  # (substeps, samples, [N,] n)
    dense[:, -1] = stacked[1:]  # s = 1 is the substep's own state, exactly
    dense = dense.reshape((substeps * samples,) + x.shape)
    clamp = getattr(system, "clamp_saturated", None)
    if clamp is not None:
        dense = clamp(dense)
    return DensePath(end=nodes[-1], samples=dense)
