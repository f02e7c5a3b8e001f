"""Sound enclosures of a control-affine system's flow from a box of states under a held control box.

For x' = f(x) + G(x) u (+ d), with u held in a box U over [0, T] (zero-order hold) and d in a box D,
:meth:`FlowEnclosure.enclose` returns, for every box X of a batch, boxes that contain

* ``path``: every x(t), t in [0, T], of every solution from X (one box per substep), and
* ``end``: every x(T),

or marks the box as not enclosed (``valid`` false) when the a-priori step below fails.

Each substep of length h is one first-order validated step (Picard-Lindelof): a candidate box B
is accepted when X + [0, h] F(B) lies in B, where F is the interval extension of the rate
(:mod:`svmpc.systems.interval_code`, from the system's own jax trace).  Then every solution stays
in B over the substep, its path lies in P = X + [0, h] F(B), and its end in X + h F(P) (the mean
of the rates lies in their box).  The candidate starts at X + [0, h] F(X), grown by 10 % of its
width; a rejected candidate B is replaced by X + [0, h] F(B), grown again, up to 8 times.
Substeps keep the boxes tight: a path box covers one substep's motion.

Saturated axes (a state that integrates a control and stops at its limits): where a box touches a
limit, that control's interval is widened to hold 0 and that state's rate too, and the state is
clipped to its limits.  This contains every way the saturation can act (the control zeroed at the
sample, zeroed while the state rests at its limit, the state clamped), so the enclosure holds for
the continuous-time system svmpc's plant integrates with RK4; it does not bound RK4's own error.

Periodic axes are not wrapped here (boxes live on the real line); callers wrap when they look up
cells.
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from svmpc.errors import ConfigError
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.interval_code import Interval, compile_interval_function
from svmpc.systems.scalar_code import UnsupportedTrace

_GROWTH = 0.1  # inflation of a rejected candidate box, relative to its width
_ATTEMPTS = 8


@dataclass(frozen=True)
class EnclosedFlow:
    """Boxes (lo, hi), each (N, n): ``path[k]`` holds substep k's path, ``end`` the state at T."""

    path: list[tuple[np.ndarray, np.ndarray]]
    end: tuple[np.ndarray, np.ndarray]
    valid: np.ndarray  # (N,) bool: False where a substep's a-priori box could not be validated

    @property
    def path_hull(self) -> tuple[np.ndarray, np.ndarray]:
        """One box around the whole path."""
        return (np.minimum.reduce([lo for lo, _ in self.path]), np.maximum.reduce([hi for _, hi in self.path]))


class FlowEnclosure:
    """Interval enclosures of ``system``'s flow (``disturbance_bounds``: |d_i| <= b_i on ``disturbance_axes``)."""

    def __init__(self, system: ControlAffineSystem, disturbance_axes: tuple[int, ...] = (),
                 disturbance_bounds: tuple[float, ...] = ()):
        import jax.numpy as jnp

        self.system = system
        n, m = system.state_dim, system.control_dim
        example = [np.zeros(n)]
        try:
            self._drift = compile_interval_function(lambda x: jnp.asarray(system.drift(x, jnp)), example, "drift")
            self._matrix = compile_interval_function(lambda x: jnp.asarray(system.control_matrix(x, jnp)),
                                                     example, "control_matrix")
        except UnsupportedTrace as exc:
            raise ConfigError(f"the deterministic certificate cannot bound the dynamics of "
                              f"'{getattr(system, 'name', type(system).__name__)}': {exc}") from None
        except Exception as exc:  # noqa: BLE001 - a system not written in jax.numpy
            raise ConfigError(f"the deterministic certificate needs dynamics traceable by jax: "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
        self._constant_matrix = self._matrix.constants
        self.state_dim, self.control_dim = n, m
        self._disturbance = np.zeros(n)
        for axis, bound in zip(disturbance_axes, disturbance_bounds):
            self._disturbance[int(axis)] = float(bound)

    def control_matrix(self, box: list[Interval]) -> list[Interval]:
        """G over each box, its entries row-major (n * m Intervals)."""
        return self._matrix(box)[0]

    def rates(self, box: list[Interval], control: list[Interval]) -> list[Interval]:
        """Interval rates f(B) + G(B) U (+ D) with the saturation widening of the module docstring."""
        n, m = self.state_dim, self.control_dim
        control = list(control)
        for axis in self.system.saturated_axes:  # the control zeroed at a limit it pushes past
            x = box[axis.state_index]
            u = control[axis.control_index]
            at_lower = (x.lo <= axis.lower) & (u.lo < 0.0)
            at_upper = (x.hi >= axis.upper) & (u.hi > 0.0)
            blocked = at_lower | at_upper
            if np.any(blocked):
                control[axis.control_index] = Interval(np.where(blocked, np.minimum(u.lo, 0.0), u.lo),
                                                       np.where(blocked, np.maximum(u.hi, 0.0), u.hi))
        rate = list(self._drift(box)[0])
        matrix = None if len(self._constant_matrix) == n * m else self._matrix(box)[0]
        for i in range(n):
            for j in range(m):
                k = i * m + j
                if k in self._constant_matrix:
                    g = self._constant_matrix[k]
                    if g != 0.0:
                        rate[i] = rate[i] + control[j] * g
                else:
                    rate[i] = rate[i] + matrix[k] * control[j]
            if self._disturbance[i] > 0.0:
                rate[i] = rate[i] + Interval(-self._disturbance[i], self._disturbance[i])
        for axis in self.system.saturated_axes:  # the state rests at a limit its rate pushes past
            r = rate[axis.state_index]
            x = box[axis.state_index]
            rests = ((x.lo <= axis.lower) & (r.lo < 0.0)) | ((x.hi >= axis.upper) & (r.hi > 0.0))
            rate[axis.state_index] = Interval(np.where(rests, np.minimum(r.lo, 0.0), r.lo),
                                              np.where(rests, np.maximum(r.hi, 0.0), r.hi))
        return rate

    def enclose(self, lower: np.ndarray, upper: np.ndarray, control_lower: np.ndarray, control_upper: np.ndarray,
                duration: float, substeps: int) -> EnclosedFlow:
        """Enclosures from the boxes [lower, upper] (N, n) under controls held in [control_lower,
        control_upper] (N, m) or (m,) for ``duration`` seconds, in ``substeps`` validated steps."""
        if substeps < 1 or not duration > 0.0:
            raise ConfigError(f"flow enclosure: need substeps >= 1 and a positive duration, got {substeps}, "
                              f"{duration}")
        lo, hi = np.array(lower, dtype=float), np.array(upper, dtype=float)
        count = lo.shape[0]
        u_lo = np.broadcast_to(np.asarray(control_lower, dtype=float), (count, self.control_dim))
        u_hi = np.broadcast_to(np.asarray(control_upper, dtype=float), (count, self.control_dim))
        control = [Interval(u_lo[:, j], u_hi[:, j]) for j in range(self.control_dim)]
        h = duration / substeps
        valid = np.ones(count, dtype=bool)
        path = []
        for _ in range(substeps):
            (p_lo, p_hi), (lo, hi), ok = self._step(lo, hi, control, h)
            valid &= ok
            path.append((p_lo, p_hi))
        return EnclosedFlow(path, (lo, hi), valid)

    # ------------------------------------------------------------------ internals
    def _columns(self, lo: np.ndarray, hi: np.ndarray) -> list[Interval]:
        return [Interval(lo[:, i], hi[:, i]) for i in range(self.state_dim)]

    def _sweep(self, lo: np.ndarray, hi: np.ndarray, rate: list[Interval], h: float) -> tuple[np.ndarray, np.ndarray]:
        """X + [0, h] F, rounded outward and clipped at the saturation limits."""
        r_lo = np.stack([r.lo for r in rate], axis=1)
        r_hi = np.stack([r.hi for r in rate], axis=1)
        box = Interval(lo, hi) + Interval(np.minimum(r_lo, 0.0), np.maximum(r_hi, 0.0)) * h
        return self._clip(box.lo, box.hi)

    def _clip(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for axis in self.system.saturated_axes:
            i = axis.state_index
            lo[:, i] = np.clip(lo[:, i], axis.lower, axis.upper)
            hi[:, i] = np.clip(hi[:, i], axis.lower, axis.upper)
        return lo, hi

    def _inflated(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The box grown by _GROWTH of its width on each side (and 1e-12), clipped at the saturation limits."""
        width = hi - lo
        return self._clip(lo - _GROWTH * width - 1e-12, hi + _GROWTH * width + 1e-12)

    def _step(self, lo: np.ndarray, hi: np.ndarray, control: list[Interval], h: float):
        """One validated substep: (path box, end box, validated) for every row."""
        b_lo, b_hi = self._inflated(*self._sweep(lo, hi, self.rates(self._columns(lo, hi), control), h))
        accepted = np.zeros(lo.shape[0], dtype=bool)
        path_lo, path_hi = b_lo.copy(), b_hi.copy()
        for _ in range(_ATTEMPTS):
            todo = np.flatnonzero(~accepted)
            if not todo.size:
                break
            c_lo, c_hi = self._sweep(lo[todo], hi[todo], self.rates(self._columns(b_lo[todo], b_hi[todo]),
                                                                    _rows(control, todo)), h)
            inside = np.all((c_lo >= b_lo[todo]) & (c_hi <= b_hi[todo]), axis=1)
            done = todo[inside]
            accepted[done] = True
            path_lo[done], path_hi[done] = c_lo[inside], c_hi[inside]
            grow = todo[~inside]  # next candidate: the swept box, grown (not the hull: that would balloon)
            b_lo[grow], b_hi[grow] = self._inflated(c_lo[~inside], c_hi[~inside])
        # rows never accepted keep their last candidate (not a sound enclosure: ``valid`` is False)
        rate = self.rates(self._columns(path_lo, path_hi), control)
        r_lo = np.stack([r.lo for r in rate], axis=1)
        r_hi = np.stack([r.hi for r in rate], axis=1)
        end = Interval(lo, hi) + Interval(r_lo, r_hi) * h
        e_lo, e_hi = self._clip(np.maximum(end.lo, path_lo), np.minimum(end.hi, path_hi))
        return (path_lo, path_hi), (e_lo, e_hi), accepted


def _rows(control: list[Interval], rows: np.ndarray) -> list[Interval]:
    return [Interval(u.lo[rows], u.hi[rows]) for u in control]
