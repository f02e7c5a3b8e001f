"""Run an HJ avoid computation until the value function stops changing.

hj_reachability integrates the avoid variational inequality backward in time
(value postprocessor ``min(V, l)``) but has no notion of convergence.  This
module advances it in chunks of ``check_interval`` simulated seconds and stops
when ``max|V(t + chunk) - V(t)| / chunk`` falls below ``tolerance``.  Reaching
``max_time`` first yields a report with ``converged = False``; callers must not
present such a V as converged.

Every accuracy runs on :mod:`svmpc.safety.fused_scheme` (hj_reachability's
schemes, fused for control-affine systems); ``kernel="hj_reachability"`` runs
hj_reachability's own step, to compare.  ``sharding`` (a
:class:`~svmpc.safety.grid_sharding.GridSharding`) runs the fused kernel on a
device mesh; None (one device) is the unsharded solve.
"""

from __future__ import annotations

import functools
import time as wall_clock
from dataclasses import asdict, dataclass

import hj_reachability as hj
import jax
import jax.numpy as jnp
import numpy as np

from svmpc.progress_report import ProgressReport
from svmpc.safety.fused_scheme import hj_grid
from svmpc.safety.grid_sharding import GridSharding
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.hj_dynamics import HjAvoidDynamics
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.rate_disturbance import RateDisturbance

KERNELS = ("fused", "hj_reachability")


@dataclass(frozen=True)
class ConvergenceSettings:
    """Accuracy scheme and stopping rule of the converged solve."""

    accuracy: str = "low"
    tolerance: float = 1e-3
    max_time: float = 12.0
    check_interval: float = 0.1
    kernel: str = "fused"  # "fused" or "hj_reachability" (the same scheme, its own step)

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")

    @property
    def uses_fused_kernel(self) -> bool:
        return self.kernel == "fused"


@dataclass(frozen=True)
class ConvergenceReport:
    """What the solve did: simulated time, solver steps, final residual, wall time."""

    converged: bool
    simulated_time: float
    solver_steps: int
    residual: float
    tolerance: float
    wall_time: float
    safe_fraction: float
    accuracy: str
    kernel: str = "hj_reachability"

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        state = "converged" if self.converged else "NOT CONVERGED"
        return (
            f"{state}: simulated {self.simulated_time:.2f} s in {self.solver_steps} steps, "
            f"residual max|dV|/dt = {self.residual:.2e} (tolerance {self.tolerance:.0e}), "
            f"wall {self.wall_time:.1f} s, safe fraction {100 * self.safe_fraction:.1f}% "
            f"[accuracy '{self.accuracy}']"
        )


@functools.partial(jax.jit, static_argnames=("dynamics",))
def _advance(solver_settings, dynamics, grid, time, values, target_time):
    """Integrate from ``time`` to ``target_time`` (< time); return values and step count."""

    def not_done(carry):
        return jnp.abs(target_time - carry[0]) > 0

    def one_step(carry):
        t, v, n = carry
        t, v = solver_settings.time_integrator(solver_settings, dynamics, grid, t, v, target_time)
        return t, v, n + 1

    _, values, steps = jax.lax.while_loop(not_done, one_step, (time, values, jnp.int32(0)))
    return values, steps


def _chunk_count(settings: ConvergenceSettings) -> int:
    """How many check-interval chunks reach ``max_time`` (the solve loop's own arithmetic)."""
    simulated, count = 0.0, 0
    while simulated < settings.max_time - 1e-9:
        simulated += min(settings.check_interval, settings.max_time - simulated)
        count += 1
    return count


def solve_converged_avoid(
    system: ControlAffineSystem,
    spec: GridSpec,
    failure_margin: np.ndarray,
    settings: ConvergenceSettings,
    progress: bool = True,
    disturbance: RateDisturbance | None = None,
    sharding: GridSharding | None = None,
) -> tuple[np.ndarray, ConvergenceReport]:
    """Converged safety value V_s on ``spec`` for failure margin values l at its nodes.

    With a ``disturbance`` the value is robust: the disturbance minimises it.  With a ``sharding``
    the fused kernel runs on its device mesh (the same steps; values equal to round-off).
    """
    if sharding is None:
        target = jnp.asarray(failure_margin, dtype=jnp.float32)
    else:
        if not settings.uses_fused_kernel:
            raise ValueError("a sharded solve runs on the fused kernel only")
        target = sharding.put(np.asarray(failure_margin, dtype=np.float32))
    advance, time_step = _advance_function(system, spec, target, settings, disturbance, sharding)
    _check_step_count(settings, time_step, spec)
    values = target
    simulated, steps, residual, converged = 0.0, 0, float("inf"), False
    start = wall_clock.perf_counter()
    with ProgressReport("HJ value", _chunk_count(settings), enabled=progress) as bar:
        while simulated < settings.max_time - 1e-9:
            chunk = min(settings.check_interval, settings.max_time - simulated)
            new_values, chunk_steps = advance(jnp.float32(-simulated), values, jnp.float32(-(simulated + chunk)))
            residual = float(jnp.max(jnp.abs(new_values - values))) / chunk
            values = new_values
            simulated += chunk
            steps += int(chunk_steps)
            bar.advance(note=f"t = {simulated:.2f}/{settings.max_time:g} s, residual {residual:.2e}")
            if not np.isfinite(residual):
                break
            if residual < settings.tolerance:
                converged = True
                break
    values_np = np.asarray(values if sharding is None else sharding.gather(values), dtype=np.float32)
    report = ConvergenceReport(
        converged=converged,
        simulated_time=round(simulated, 6),
        solver_steps=steps,
        residual=residual,
        tolerance=settings.tolerance,
        wall_time=wall_clock.perf_counter() - start,
        safe_fraction=float(np.mean(values_np >= 0.0)),
        accuracy=settings.accuracy,
        kernel="fused" if settings.uses_fused_kernel else "hj_reachability",
    )
    return values_np, report



def _check_step_count(settings: ConvergenceSettings, time_step: float | None, spec: GridSpec) -> None:
    """Refuse a solve whose CFL steps up to ``max_time`` exceed MAX_SOLVER_STEPS, before the first (an
    XLA loop of billions of steps cannot be interrupted): e.g. an axis a thousand times finer than the rates."""
    from svmpc.config.limits import MAX_SOLVER_STEPS
    from svmpc.errors import ConfigError

    if time_step is None or not np.isfinite(time_step) or time_step <= 0.0:
        return
    needed = settings.max_time / time_step
    if needed > MAX_SOLVER_STEPS:
        widths = ", ".join(f"{(hi - lo) / max(n - 1, 1):.3g}" for lo, hi, n in zip(spec.lower, spec.upper, spec.shape))
        raise ConfigError(f"the HJ solve's CFL step is {time_step:.3g} s (cell widths {widths} against the "
                          f"system's rates), so max_time = {settings.max_time:g} s takes {needed:.3g} steps, more "
                          f"than {MAX_SOLVER_STEPS:,}: widen the narrowest axis or lower max_time")


def _advance_function(system, spec, target, settings: ConvergenceSettings, disturbance, sharding=None):
    """``advance(time, values, target_time) -> (values, steps)`` of the chosen kernel, and its CFL step
    (None: the hj_reachability kernel chooses its own)."""
    if settings.uses_fused_kernel:
        from svmpc.safety.fused_scheme import build_advance

        if sharding is None:
            advance, time_step = build_advance(system, spec, target, disturbance, settings.accuracy)
        else:
            advance, time_step = build_advance(system, spec, target, disturbance, settings.accuracy, sharding)
        return advance, float(time_step)
    grid = hj_grid(spec)
    solver_settings = hj.SolverSettings.with_accuracy(
        settings.accuracy, value_postprocessor=lambda t, v: jnp.minimum(v, target)
    )
    dynamics = HjAvoidDynamics(system, disturbance)
    return functools.partial(_advance, solver_settings, dynamics, grid), None
