"""The MPC loop: SV-MPC (Problem 4) with a value function, the baseline (Problem 3) without.

Each :meth:`MpcController.step` warm starts CSQP from the previous plan shifted
by one node, runs at most ``max_sqp_iterations`` SQP iterations, checks the
new plan (dynamics gaps and unscaled constraint rows, on the Euler model), and
applies its first control if it is feasible.  Otherwise the plan is rejected
and :class:`svmpc.control.fallback.FeasiblePlanFallback` supplies the control.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import crocoddyl  # noqa: F401  (must be imported before mim_solvers)
import mim_solvers
import numpy as np

from svmpc.control.fallback import FeasiblePlanFallback
from svmpc.control.native_build import arm_rows_module, interior_point_module, loaded_native_module
from svmpc.control.problem_builder import NodeModels, ProblemBuilder, TerminalValueRow, row_violation
from svmpc.control.settings import MpcSettings
from svmpc.control.step_record import ControlSource, StepRecord
from svmpc.errors import StateError
from svmpc.systems.c_code import NativeBuildError
from svmpc.safety.value_function import SafetyValueFunction


_LOG = logging.getLogger(__name__)
_WARNED_THREADS: list[int] = []  # the thread warning is logged once per process


class _QpIterationCounter(mim_solvers.CallbackAbstract):
    """Sums CSQP's QP iterations over the SQP iterations of one solve."""

    def __init__(self) -> None:
        mim_solvers.CallbackAbstract.__init__(self)
        self.total = 0

    def __call__(self, solver: Any, solver_type: str) -> None:
        self.total += int(solver.qp_iters)


class MpcController:
    """Receding-horizon CSQP controller with a recursive-feasibility fallback."""

    def __init__(
        self,
        builder: ProblemBuilder,
        task: Any,
        settings: MpcSettings | None = None,
        value_function: SafetyValueFunction | None = None,
    ):
        self.builder = builder
        self.settings = settings or MpcSettings()
        self.value_function = value_function
        s = self.settings
        if value_function is not None and getattr(value_function, "state_dim", None) != builder.state_dim:
            raise StateError(
                f"value function has state_dim {getattr(value_function, 'state_dim', None)}, "
                f"the system has {builder.state_dim}"
            )
        value_row = (
            TerminalValueRow(value_function, s.value_margin, s.value_scale) if value_function is not None else None
        )
        self.models: NodeModels = builder.build(task, s.horizon, s.time_step, value_row)
        self._task = task
        x0 = np.zeros(builder.state_dim)
        self.problem = crocoddyl.ShootingProblem(x0, list(self.models.running), self.models.terminal)
        # Crocoddyl's OpenMP node loops (only with all-C++ nodes): one thread unless asked; a worker pool
        # of studies on as many processes as cores with 2 threads each was measured to stall on spinning
        # threads (a 600-rollout study stopped progressing)
        if self.problem.nthreads != s.threads:  # (setting it on Python nodes prints a warning)
            self.problem.nthreads = s.threads
            if self.problem.nthreads != s.threads and s.threads > 1 and not _WARNED_THREADS:
                _WARNED_THREADS.append(s.threads)
                _LOG.warning("MpcSettings.threads = %d has no effect: Crocoddyl turns multithreading off for the "
                             "whole process once a model written in Python exists (the python node backend, a "
                             "Python value row); this process runs its nodes on 1 thread", s.threads)
        self._counter = _QpIterationCounter()
        self.solver = self._new_solver()
        self.fallback = FeasiblePlanFallback(value_function, getattr(builder, "tail_control", None), s.time_step)
        self._lower = np.asarray(builder.control_lower(), dtype=float)
        self._upper = np.asarray(builder.control_upper(), dtype=float)
        self._lb = [np.asarray(m.g_lb, dtype=float) for m in (*self.models.running, self.models.terminal)]
        self._ub = [np.asarray(m.g_ub, dtype=float) for m in (*self.models.running, self.models.terminal)]
        self._all_ub = np.concatenate(self._ub)
        self._all_scales = check_scales(self.models, s.constraint_tolerance)
        self._all_lb = np.concatenate(self._lb)
        self._checked_plan = _native_plan_check(self.models, builder)
        self.records: list[StepRecord] = []
        self._xs: np.ndarray | None = None
        self._us: np.ndarray | None = None
        self._duals: list[np.ndarray] | None = None
        self._terminal_level: float | None = None  # the ratchet of MpcSettings.adaptive_value_margin

    # -- public API ---------------------------------------------------------------------
    @property
    def task(self) -> Any:
        return self._task

    def set_task(self, task: Any) -> None:
        """Swap the task cost (takes effect at the next step; constraints are untouched)."""
        self.builder.set_task(self.models, task)
        self._task = task

    def with_settings(self, **changes: Any) -> "MpcController":
        """A new controller on the same problem, task and value, with ``changes`` to its settings."""
        settings = dataclasses.replace(self.settings, **changes)
        return MpcController(self.builder, self.task, settings, self.value_function)

    def reset(self) -> None:
        """Forget the warm start, the fallback plan, the records and the solver's state.

        CSQP keeps ADMM state (duals, penalty) between solves, so the solver is
        rebuilt: a reset controller behaves exactly like a fresh one, and a
        rollout's result does not depend on what the controller ran before.
        """
        self.solver = self._new_solver()
        self._xs = self._us = None
        self._duals = None
        self._terminal_level = None
        self.fallback.reset()
        self.records = []

    @property
    def fallback_count(self) -> int:
        """Number of steps whose new plan was rejected."""
        return sum(1 for r in self.records if r.used_fallback)

    @property
    def budget_hits(self) -> int:
        """Number of steps whose solve was stopped by the real-time budget (MpcSettings.time_budget)."""
        return sum(1 for r in self.records if r.budget_hit)

    @property
    def planned_states(self) -> np.ndarray | None:
        """The last plan's states (h+1, nx), or None before the first step and after a rejected plan
        (``MpcSettings.restart_after_rejection``: the next step starts from the fallback's tail)."""
        return None if self._xs is None else self._xs.copy()

    def step(self, state: Any) -> tuple[np.ndarray, StepRecord]:
        """Plan from ``state`` and return the control to apply now, with the step's record."""
        step_start = time.perf_counter()
        x = self.builder.check_state(state)
        s = self.settings
        terminal_margin = self._update_terminal_margin(x)
        # a cold start (no previous plan) gets more iterations: its plan is the next step's warm start
        iterations = s.max_sqp_iterations if self._us is not None else max(s.max_sqp_iterations,
                                                                            s.cold_start_sqp_iterations)
        init_xs, init_us = self._warm_start(x)
        self.problem.x0 = x
        if s.shift_duals and self._duals is not None:
            self.solver.y = shifted_duals(self._duals)
        self._counter.total = 0
        error: str | None = None
        start = time.perf_counter()
        try:
            self.solver.solve(init_xs, init_us, iterations, False)
        except Exception as exc:  # noqa: BLE001 - any solver failure is handled by the fallback
            error = f"{type(exc).__name__}: {exc}"
        solve_time = time.perf_counter() - start
        if error is None and self._checked_plan is not None:  # compiled nodes: read and check the plan in C++
            violation, cost, xs, us = self._checked_plan(self.solver, self._all_scales)
        else:
            xs, us = self._read_solution()
            violation, cost = self._check_plan(xs, us) if error is None else (float("inf"), float("nan"))
        self._duals = self._read_duals() if error is None and s.shift_duals else None
        if error is None and not np.isfinite(violation):
            error = "non-finite solution"
        budget_hit = s.time_budget is not None and bool(self.solver.max_solve_time_reached)
        feasible = error is None and violation <= s.constraint_tolerance
        if feasible:
            self.fallback.accept(us, xs)
            control, source = us[0].copy(), ControlSource.SOLVER
        else:
            control, source = self.fallback.next_control(x, terminal_margin if s.tail_guard else None)
            if control is None:
                finite = us is not None and np.all(np.isfinite(us[0]))
                control = us[0].copy() if finite else np.zeros(self.builder.control_dim)
            control = self._check_control(control)
        keep = feasible or not s.restart_after_rejection  # (else the next step starts from the fallback's tail)
        if keep and us is not None and np.all(np.isfinite(xs)) and np.all(np.isfinite(us)):
            self._xs, self._us = xs, us
        else:
            self._xs = self._us = None
        control = np.clip(control, self._lower, self._upper)
        record = StepRecord(
            step=len(self.records),
            solve_time=solve_time,
            sqp_iterations=int(self.solver.iter),
            qp_iterations=int(self._counter.total),
            constraint_violation=violation,
            cost=cost,
            source=source,
            control=tuple(float(c) for c in control),
            solver_error=error,
            terminal_margin=terminal_margin,
            budget_hit=budget_hit,
            step_time=time.perf_counter() - step_start,
        )
        self.records.append(record)
        return control, record

    # -- internals ----------------------------------------------------------------------
    def _new_solver(self) -> Any:
        """A CSQP solver on this controller's problem, with its budget and QP counter."""
        solver = _interior_point_solver(self.problem) if self.settings.qp_solver == "interior-point" else None
        if solver is None:
            solver = mim_solvers.SolverCSQP(self.problem)
        else:
            solver.ipm_warm_start = self.settings.qp_warm_start
        solver.max_qp_iters = self.settings.max_qp_iterations
        solver.termination_tolerance = self.settings.termination_tolerance
        solver.rho_update_interval = self.settings.rho_update_interval
        solver.adaptive_rho_tolerance = self.settings.adaptive_rho_tolerance
        if self.settings.line_search == "merit":
            # CSQP's filter (its default) accepts a step that lowers the cost, the gaps or the violations; the
            # merit line search asks the step to lower cost + mu (gaps + violations): mu < 0 tells CSQP to use
            # 10 x the largest multiplier (the exact-penalty weight; docs/performance.md, "Rejected plans")
            solver.use_filter_line_search = False
            penalty = -1.0 if self.settings.merit_penalty is None else float(self.settings.merit_penalty)
            solver.mu_dynamic = penalty
            solver.mu_constraint = penalty
        if self.settings.time_budget is not None:
            # CSQP checks the clock before each SQP and each QP iteration and keeps its last accepted
            # iterate; step() then checks that plan like any other (used if feasible, else the fallback)
            solver.max_solve_time = self.settings.time_budget
        solver.setCallbacks([self._counter])
        return solver

    def _update_terminal_margin(self, x: np.ndarray) -> float | None:
        """The terminal level demanded at this step (see MpcSettings.adaptive_value_margin)."""
        if self.value_function is None:
            return None
        margin = self.settings.value_margin
        setter = getattr(self.builder, "set_value_margin", None)
        if self.settings.adaptive_value_margin and setter is not None:
            level, _ = self.value_function.value_and_gradient(x, extrapolate=True)
            attainable = min(margin, max(float(level), 0.0)) if np.isfinite(level) else 0.0
            # a ratchet: the level rises with V(x0) up to the margin and never follows it down
            if self._terminal_level is None or attainable > self._terminal_level:
                self._terminal_level = attainable
            margin = self._terminal_level
            setter(self.models, margin)
            self._lb[-1] = np.asarray(self.models.terminal.g_lb, dtype=float)
            self._ub[-1] = np.asarray(self.models.terminal.g_ub, dtype=float)
            self._all_lb[self._all_lb.size - self._lb[-1].size:] = self._lb[-1]
            self._all_ub[self._all_ub.size - self._ub[-1].size:] = self._ub[-1]
        return margin

    def _warm_start(self, x: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        h = self.settings.horizon
        if self._us is None:
            tail = self.fallback.tail()
            us = np.zeros((h, self.builder.control_dim))
            if tail.size:
                us[: min(h, len(tail))] = tail[:h]
            self.problem.x0 = x
            rollout = getattr(self.builder, "rollout", None)
            try:
                xs = rollout(self.models, x, us) if rollout is not None else np.array(self.problem.rollout(list(us)))
            except (ValueError, ArithmeticError, StateError):  # a node refused a diverged state (a long fall)
                xs = None
            if xs is None or not np.all(np.isfinite(xs)):
                # the open-loop rollout diverged (an arm falling for seconds under zero torque at a long
                # horizon): start from the state held at every node; CSQP's multiple shooting closes the gaps
                xs = np.repeat(x[None, :], h + 1, axis=0)
            return list(xs), list(us)
        xs = np.vstack([self._xs[1:], self._xs[-1:]])
        us = np.vstack([self._us[1:], self._us[-1:]])
        xs[0] = x
        return list(xs), list(us)

    def _read_solution(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        try:
            return np.array(self.solver.xs), np.array(self.solver.us)
        except Exception:  # noqa: BLE001
            return None, None

    def _read_duals(self) -> list[np.ndarray] | None:
        try:
            duals = [np.array(y, dtype=float) for y in self.solver.y]
        except Exception:  # noqa: BLE001
            return None
        return duals if all(np.all(np.isfinite(y)) for y in duals) else None

    def _check_plan(self, xs: np.ndarray | None, us: np.ndarray | None) -> tuple[float, float]:
        """Largest unscaled row violation or dynamics gap of the plan, and its cost."""
        if xs is None or us is None or not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
            return float("inf"), float("nan")
        try:
            cost = float(self.problem.calc(list(xs), list(us)))
        except Exception:  # noqa: BLE001
            return float("inf"), float("nan")
        datas = self.problem.runningDatas
        terminal = self.problem.terminalData
        xnext = np.array([data.xnext for data in datas])
        worst = float(np.max(np.abs(xnext - xs[1:]))) if len(datas) else 0.0
        g = np.concatenate([np.asarray(data.g) for data in datas] + [np.asarray(terminal.g)])
        worst = max(worst, row_violation(g, self._all_lb, self._all_ub, self._all_scales))
        return (worst if np.isfinite(cost) else float("inf")), cost

    def _check_control(self, control: Any) -> np.ndarray:
        u = np.asarray(control, dtype=float)
        if u.shape != (self.builder.control_dim,) or not np.all(np.isfinite(u)):
            raise StateError(f"fallback produced an invalid control {u.tolist()}")
        return u


_WARNED_QP: list[str] = []  # why the interior-point QP is unavailable, logged once per process


def _interior_point_solver(problem: Any) -> Any:
    """CSQP with svmpc's interior-point QP on ``problem`` (``MpcSettings.qp_solver``), or None (logged once)
    where its extension cannot be built: the caller then runs CSQP's own ADMM QP."""
    try:
        module = interior_point_module()
    except NativeBuildError as exc:
        if not _WARNED_QP:
            _WARNED_QP.append(str(exc))
            _LOG.warning("MpcSettings.qp_solver = 'interior-point' is unavailable (%s); CSQP's ADMM QP runs instead",
                         exc)
        return None
    return module.InteriorPointCSQP(problem)


def _native_plan_check(models: NodeModels, builder: ProblemBuilder) -> Any:
    """The compiled plan check (same numbers as ``MpcController._check_plan``) for compiled nodes or a builder
    whose rows are compiled (``builder.compiled_rows``; the arm-row extension has the same check), else None."""
    module = loaded_native_module()
    compiled_nodes = module is not None and all(
        isinstance(m, module.NativeNodeModel) for m in (*models.running, models.terminal))
    if not compiled_nodes:
        if not getattr(builder, "compiled_rows", False):
            return None
        module = arm_rows_module()  # (already built: the builder's rows come from it)
    nx, nu = models.terminal.state.nx, models.terminal.nu

    def check(solver: Any, scales: np.ndarray) -> tuple[float, float, np.ndarray | None, np.ndarray | None]:
        violation, cost, xs, us = module.checked_plan(solver, scales)
        if xs is None:
            return violation, cost, None, None
        # a one-column Eigen matrix comes back 1-D
        return violation, cost, np.reshape(xs, (-1, nx)), np.reshape(us, (-1, nu))

    return check


def check_scales(models: NodeModels, tolerance: float) -> np.ndarray:
    """The divisors of the plan check: each row's scale, times its own tolerance over ``tolerance`` where a row
    has a larger one (:attr:`NodeModels.row_tolerances`), so that "violation <= tolerance" holds a row to its own
    tolerance; the violation is then in units of ``tolerance``'s rows."""
    scales = np.concatenate(models.row_scales)
    if models.row_tolerances is None:
        return scales
    own = np.concatenate(models.row_tolerances)
    return scales * np.maximum(own / tolerance, 1.0)


def shifted_duals(duals: list[np.ndarray]) -> list[np.ndarray]:
    """The QP duals of the last solve moved one node earlier, like the primal warm start.

    Node k takes node k+1's multipliers where the two nodes have the same rows; otherwise (node 0,
    which has no state rows, the last running node and the terminal node) it keeps its own.
    """
    shifted = list(duals)
    for k in range(len(duals) - 2):
        if duals[k + 1].shape == duals[k].shape:
            shifted[k] = duals[k + 1]
    return shifted
