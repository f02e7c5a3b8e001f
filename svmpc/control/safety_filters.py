"""Safety filters around a nominal controller, over any safety value function (grid or arm).

Two filters, both :class:`~svmpc.simulation.closed_loop.Controller`\\ s:

- :class:`LeastRestrictiveFilter`: apply the nominal control u_nom while the
  model's next state keeps V(x+) >= ``level``, else the value's safe policy
  (``safe_control``).  The switch is the classic least-restrictive HJ filter.
- :class:`CbfQpFilter`: the control closest to u_nom subject to the
  value-based barrier condition dV/dx . (f(x) + G(x) u) >= -alpha (V(x) - level)
  and the control box, solved every step as a small dense QP by proxsuite
  (proxqp).  When the box cannot meet the condition the safe policy is applied.

Each step returns a :class:`FilterRecord` (solve time of the nominal controller
and of the filter, whether the filter intervened).  The model a filter needs is
a :class:`FilterModel`: the one-step prediction, the control-affine split
(f(x), G(x)) and the control box.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction

INTERVENTION_TOLERANCE = 1e-6  # a filtered control this close to u_nom (inf-norm, control units) counts as passed


@dataclass(frozen=True)
class FilterModel:
    """What a filter knows of the dynamics: x+ = predict(x, u), x' = f(x) + G(x) u, the control box.

    ``rows(x)``, optional, gives more linear limits lo <= C u <= hi the CBF-QP must keep (the arm's
    joint-acceleration box, linear in the torque).
    """

    predict: Callable[[np.ndarray, np.ndarray], np.ndarray]
    affine: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    control_lower: np.ndarray
    control_upper: np.ndarray
    rows: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None


@dataclass(frozen=True)
class FilterRecord:
    """One filtered step: timing, what the filter did, the control applied."""

    step: int
    solve_time: float  # s, nominal controller + filter
    nominal_time: float  # s, the nominal controller alone
    filter_time: float  # s, the filter alone
    intervened: bool  # the applied control differs from the nominal one
    safe_policy: bool  # the value's safe policy was applied
    nominal_fallback: bool  # the nominal MPC rejected its plan (its own fallback acted)
    value: float  # V(x) at the step
    control: tuple[float, ...]
    nominal_control: tuple[float, ...]

    @property
    def used_fallback(self) -> bool:
        """The nominal MPC's fallback (so RolloutResult.fallback_count counts the nominal's)."""
        return self.nominal_fallback


class _FilterBase:
    """Shared bookkeeping: the nominal controller, the value, the level, the records."""

    def __init__(self, nominal: Any, value_function: SafetyValueFunction, model: FilterModel, level: float):
        if not np.isfinite(level):
            raise ConfigError(f"filter level must be finite, got {level}")
        self.nominal = nominal
        self.value_function = value_function
        self.model = model
        self.level = float(level)
        self.records: list[FilterRecord] = []

    def reset(self) -> None:
        """Reset the nominal controller and forget the records."""
        self.nominal.reset()
        self.records = []

    @property
    def interventions(self) -> int:
        """Steps whose applied control differs from the nominal one."""
        return sum(1 for r in self.records if r.intervened)

    def step(self, state: Any) -> tuple[np.ndarray, FilterRecord]:
        """The nominal control, filtered, and the step's record."""
        x = np.asarray(state, dtype=float)
        start = time.perf_counter()
        u_nom, nominal_record = self.nominal.step(x)
        middle = time.perf_counter()
        u_nom = np.asarray(u_nom, dtype=float)
        value, control, safe = self._filter(x, u_nom)
        end = time.perf_counter()
        control = np.clip(control, self.model.control_lower, self.model.control_upper)
        record = FilterRecord(
            step=len(self.records), solve_time=end - start, nominal_time=middle - start, filter_time=end - middle,
            intervened=bool(np.max(np.abs(control - u_nom)) > INTERVENTION_TOLERANCE), safe_policy=safe,
            nominal_fallback=bool(getattr(nominal_record, "used_fallback", False)), value=value,
            control=tuple(float(c) for c in control), nominal_control=tuple(float(c) for c in u_nom))
        self.records.append(record)
        return control, record

    def _filter(self, x: np.ndarray, u_nom: np.ndarray) -> tuple[float, np.ndarray, bool]:
        raise NotImplementedError


class LeastRestrictiveFilter(_FilterBase):
    """u_nom while V(predict(x, u_nom)) >= level, else the value's safe policy."""

    def _filter(self, x: np.ndarray, u_nom: np.ndarray) -> tuple[float, np.ndarray, bool]:
        value, _ = self.value_function.value_and_gradient(x, extrapolate=True)
        next_value, _ = self.value_function.value_and_gradient(self.model.predict(x, u_nom), extrapolate=True)
        if np.isfinite(next_value) and next_value >= self.level:
            return float(value), u_nom, False
        return float(value), np.asarray(self.value_function.safe_control(x), dtype=float), True


class CbfQpFilter(_FilterBase):
    """argmin ||u - u_nom||^2 s.t. dV/dx . (f + G u) >= -alpha (V - level), lower <= u <= upper (proxqp)."""

    def __init__(self, nominal: Any, value_function: SafetyValueFunction, model: FilterModel, level: float,
                 alpha: float):
        super().__init__(nominal, value_function, model, level)
        if not (np.isfinite(alpha) and alpha > 0.0):
            raise ConfigError(f"--alpha must be a finite number > 0, got {alpha}")
        self.alpha = float(alpha)
        self._lower = np.asarray(model.control_lower, dtype=float)
        self._upper = np.asarray(model.control_upper, dtype=float)
        self._scale = self._upper - self._lower  # the QP runs in controls scaled to unit range
        self.last_status: str = ""

    def barrier_row(self, x: np.ndarray) -> tuple[float, np.ndarray, float]:
        """V(x), a and b of the barrier condition a . u >= b at x."""
        value, gradient = self.value_function.value_and_gradient(x, extrapolate=True)
        drift, matrix = self.model.affine(x)
        a = np.asarray(gradient, dtype=float) @ np.asarray(matrix, dtype=float)
        b = -self.alpha * (float(value) - self.level) - float(np.asarray(gradient) @ np.asarray(drift))
        return float(value), a, b

    def solve_qp(self, u_nom: np.ndarray, a: np.ndarray, b: float,
                 rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
        """The QP's solution in control units, or None when the box (and ``rows``) cannot meet a . u >= b."""
        from proxsuite import proxqp

        if float(np.sum(np.maximum(a * self._lower, a * self._upper))) < b:  # max over the box of a . u
            self.last_status = "infeasible"
            return None
        if self._admissible(u_nom, a, b, rows, 0.0):
            self.last_status = "inactive"
            return u_nom.copy()
        n = u_nom.size
        s = self._scale  # u = lower + s * z with z in [0, 1]; ||u - u_nom||^2 = ||s (z - z_nom)||^2
        hessian = np.diag((s / np.max(s)) ** 2)  # divided by max(s)^2 for conditioning only
        z_nom = (u_nom - self._lower) / s
        gradient = -hessian @ z_nom
        matrix, low, high = a[None, :], np.array([b]), np.array([1e20])
        if rows is not None:
            matrix, low, high = np.vstack([matrix, rows[0]]), np.append(low, rows[1]), np.append(high, rows[2])
        scale = np.maximum(np.max(np.abs(matrix * s), axis=1), 1e-12)  # unit rows: u = lower + s z
        offset = matrix @ self._lower
        qp = proxqp.dense.QP(n, 0, len(low), True)
        qp.settings.eps_abs = 1e-9
        qp.settings.check_duality_gap = True  # without it proxqp stopped ~1e-4 (in z) short of the optimum
        qp.settings.eps_duality_gap_abs = 1e-10
        qp.settings.verbose = False
        qp.init(hessian, gradient, None, None, (matrix * s) / scale[:, None], (low - offset) / scale,
                np.minimum((high - offset) / scale, 1e20), np.zeros(n), np.ones(n))
        qp.solve()
        self.last_status = str(qp.results.info.status).rsplit(".", 1)[-1]
        z = np.asarray(qp.results.x, dtype=float)
        if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(np.isfinite(z)):
            return None
        u = self._lower + s * np.clip(z, 0.0, 1.0)
        return u if self._admissible(u, a, b, rows, 1e-6) else None

    def _admissible(self, u: np.ndarray, a: np.ndarray, b: float,
                    rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None, tolerance: float) -> bool:
        """u in the box, a . u >= b and lo <= C u <= hi, each within ``tolerance`` (relative to the row)."""
        if np.any(u < self._lower - tolerance * self._scale) or np.any(u > self._upper + tolerance * self._scale):
            return False
        if float(a @ u) < b - tolerance * max(1.0, float(np.abs(a) @ self._scale)):
            return False
        if rows is not None:
            values = rows[0] @ u
            slack = tolerance * np.maximum(1.0, np.abs(rows[0]) @ self._scale)
            return bool(np.all(values >= rows[1] - slack) and np.all(values <= rows[2] + slack))
        return True

    def _filter(self, x: np.ndarray, u_nom: np.ndarray) -> tuple[float, np.ndarray, bool]:
        value, a, b = self.barrier_row(x)
        solution = self.solve_qp(u_nom, a, b, None if self.model.rows is None else self.model.rows(x))
        if solution is None:
            return value, np.asarray(self.value_function.safe_control(x), dtype=float), True
        return value, solution, False
