"""Benchmark: svmpc's CSQP step against CasADi's solvers on the same closed-loop problem.

    python benchmarks/casadi_comparison.py [--rollouts N] [--steps N] [--horizons 20,40] [--seed S]
        [--solvers svmpc,sqpmethod,sqpmethod-rti,fatrop,ipopt] [--json PATH] [--figure PATH] [--python-nodes]
        [--filter-line-search] [--rti] [--admm]

The peers: sqpmethod + qrqp (at most CSQP's SQP iterations), sqpmethod-rti (one SQP iteration a step: a
real-time iteration), fatrop (an interior point method that factors the optimal control problem's stages
by a Riccati recursion; CasADi finds the stages from the variables' order) and IPOPT.  ``--rti`` adds
svmpc-rti, CSQP with one SQP iteration a step, and ``--admm`` svmpc-admm, CSQP's own ADMM QP in place of
svmpc's interior-point QP (the default, ``MpcSettings.qp_solver``); every plan of every row passes the same
plan check.

Needs the ``bench`` extra (``pip install -e '.[bench]'``: casadi).  The shipped ``dubins`` scenario
(svmpc/config/scenarios/dubins.toml), its value function (cache/), seeded initial states (``svmpc bench
mpc``'s), RK4 plant and fallback.
svmpc runs its compiled nodes (``node_backend = "native"``; ``--python-nodes`` adds a row with its
Python nodes).  The CasADi problem is built from svmpc's own node models, not from a second copy of them:
the dynamics are the system's compiled scalar code (:mod:`svmpc.systems.scalar_code`, generated
from its JAX definition) re-executed on CasADi symbols, the task cost is the model's own
``_goal_cost`` evaluated on symbols, the rows, their bounds and order are the models' (unscaled:
row scaling is CSQP's conditioning knob), the terminal value row is CasADi's linear interpolant of
the same grid (multilinear, as svmpc's; heading wrapped, other axes clamped onto the grid, as
svmpc's ``extrapolate=True``), and the terminal level follows the same adaptive-margin rule.
Every solver plans from the shifted previous plan (IPOPT also from the previous multipliers) and
every plan goes through the same check: a plan whose worst dynamics gap or unscaled row violation
exceeds the scenario's constraint tolerance is rejected and svmpc's fallback supplies the control.
Closed loops run side by side from the same states; times are the solver call only (the plan check
is excluded for every solver), in wall ms on this machine (shared: compare ratios).

After each horizon's rows a verdict line: whether svmpc is ahead of every CasADi peer run (below
its median and p99, no more rejected plans) and whether its p99 is inside issue 34's target for
that horizon (1.5 ms at h = 20, 3 ms at h = 40; on an idle machine).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import re
import sys
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.control import system_action_model
from svmpc.control.fallback import FeasiblePlanFallback
from svmpc.control.mpc_controller import MpcController
from svmpc.control.node_rows import terminal_level_bounds
from svmpc.control.step_record import ControlSource, StepRecord
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.scenario_study import Method, build_controller

from dubins_bench import dubins_bench  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)

PERIOD_MS = 10.0
P99_TARGET_MS = {20: 1.5, 40: 3.0}  # issue 34's targets for svmpc's p99 step (idle machine)
PEERS = ("sqpmethod", "sqpmethod-rti", "fatrop", "ipopt")


def _controller(scenario: Any, method: Method, vf: GridValueFunction, backend: str) -> MpcController:
    """The study's MPC of ``method`` with the ``[mpc] node_backend`` forced to ``backend`` (python / native)."""
    forced = dataclasses.replace(scenario, mpc=dataclasses.replace(scenario.mpc, node_backend=backend))
    return build_controller(forced, method, vf)


def _casadi() -> Any:
    try:
        import casadi
    except ImportError:
        sys.exit("casadi_comparison: casadi is not installed (pip install -e '.[bench]')")
    return casadi


def _math_on_symbols(ca: Any) -> types.SimpleNamespace:
    """What the scalar code and the model's cost call as ``math.*``, on CasADi symbols."""
    return types.SimpleNamespace(
        sin=ca.sin, cos=ca.cos, tan=ca.tan, tanh=ca.tanh, exp=ca.exp, sqrt=ca.sqrt, asin=ca.asin,
        acos=ca.acos, atan=ca.atan, sinh=ca.sinh, cosh=ca.cosh, log1p=ca.log1p, expm1=ca.expm1,
        pow=ca.power, atan2=ca.atan2, fmod=ca.fmod, floor=ca.floor, ceil=ca.ceil, pi=math.pi,
        hypot=lambda a, b: ca.sqrt(a * a + b * b), nan=math.nan, inf=math.inf)


class _Symbols(list):
    """A list of scalar symbols that answers ``tolist()`` like the numpy arrays the scalar code reads."""

    def tolist(self) -> list:
        return list(self)


def _symbolic_step(ca: Any, model: Any, x: Any, u: Any) -> Any:
    """x+ of the node's compiled Euler step (its scalar code run on CasADi symbols)."""
    functions = model.functions
    source = functions.running.source
    if " if " in source:
        raise SystemExit("casadi_comparison: the system's step has a select (jnp.where); not supported here")
    name = re.search(r"def (\w+)\(\*args\)", source).group(1)
    shim = _math_on_symbols(ca)
    namespace = {"math": shim, "_sqrt": ca.sqrt, "_log": ca.log, "_sign": ca.sign, "_max": ca.fmax,
                 "_min": ca.fmin, "nan": math.nan, "inf": math.inf}
    exec(compile(source, "<svmpc scalar code on casadi symbols>", "exec"), namespace)  # noqa: S102
    n, m = functions.n, functions.m
    out = namespace[name](_Symbols(x[i] for i in range(n)), _Symbols(u[i] for i in range(m)))
    return ca.vertcat(*out[functions.slices["xnext"]])


@contextlib.contextmanager
def _model_math_on_symbols(ca: Any):
    saved = system_action_model.math
    system_action_model.math = _math_on_symbols(ca)
    try:
        yield
    finally:
        system_action_model.math = saved


def _node_cost(ca: Any, model: Any, x: Any, u: Any | None) -> Any:
    if model.functions.with_running_cost or model.functions.terminal is not None:
        raise SystemExit("casadi_comparison: user costs are not supported here")
    xl = [x[i] for i in range(model.state.nx)]
    with _model_math_on_symbols(ca):
        cost = model._goal_cost(xl, running=u is not None)
    if u is not None:
        cost = cost + 0.5 * model.task.control_weight * ca.sumsqr(u)
    return cost


def _value_interpolant(ca: Any, vf: GridValueFunction) -> Any:
    """x -> V(x): CasADi's linear interpolant of the grid (periodic axes closed by one wrapped node)."""
    spec = vf.spec
    values = vf.values
    axes = []
    for axis, (lo, h, n, periodic) in enumerate(zip(spec.lower, spec.spacings, spec.shape, spec.periodic)):
        count = n + 1 if periodic else n
        axes.append(list(lo + h * np.arange(count)))
        if periodic:
            first = np.take(values, [0], axis=axis)
            values = np.concatenate([values, first], axis=axis)
    table = ca.interpolant("V", "linear", axes, values.ravel(order="F"))
    x = ca.SX.sym("x", spec.ndim)
    clamped = []
    for axis, (lo, h, n, periodic) in enumerate(zip(spec.lower, spec.spacings, spec.shape, spec.periodic)):
        if periodic:
            period = h * n
            shifted = x[axis] - lo
            clamped.append(lo + shifted - period * ca.floor(shifted / period))
        else:
            clamped.append(ca.fmin(ca.fmax(x[axis], lo), lo + h * (n - 1)))
    return ca.Function("value", [x], [table(ca.vertcat(*clamped))])


def _node_rows(ca: Any, model: Any, x: Any, u: Any | None, value: Any) -> list:
    """The node's rows, unscaled, in the model's order (svmpc.control.system_action_model)."""
    a0, a1, _ = model.axes
    rows = []
    for name in model.row_names:
        if u is not None and name in model.system.control_names:
            rows.append(u[list(model.system.control_names).index(name)])
        elif name.startswith("limit_"):
            rows.append(x[list(model.system.state_names).index(name[len("limit_"):])])
        elif name == "wall_x":
            rows.append(x[a0])
        elif name == "wall_y":
            rows.append(x[a1])
        elif name.startswith("obstacle_"):
            shape = model.obstacles[int(name.split("_")[1].split(":")[0])]
            if shape.kind != "disc":
                raise SystemExit(f"casadi_comparison: obstacle kind {shape.kind!r} is not supported here")
            cx, cy = shape.center
            rows.append(ca.sqrt((x[a0] - cx) ** 2 + (x[a1] - cy) ** 2) - shape.radius)
        elif name == "value":
            rows.append(value(x))
        else:
            raise SystemExit(f"casadi_comparison: row {name!r} is not supported here")
    return rows


class CasadiMpc:
    """The SV-MPC problem of an :class:`MpcController`, solved by CasADi (same models, rows and check)."""

    def __init__(self, reference: MpcController, solver: str):
        ca = self.ca = _casadi()
        self.reference = reference
        self.solver_name = solver
        models = reference.models
        h = self.h = models.horizon
        n, m = self.n, self.m = reference.builder.state_dim, reference.builder.control_dim
        value = _value_interpolant(ca, reference.value_function)
        X = ca.SX.sym("X", n, h + 1)
        U = ca.SX.sym("U", m, h)
        x0 = ca.SX.sym("x0", n)
        xs_, us_ = ca.SX.sym("xs", n), ca.SX.sym("us", m)
        step = ca.Function("step", [xs_, us_], [_symbolic_step(ca, models.running[0], xs_, us_)])
        self._step = step
        # Stage-wise order (x_0, u_0, x_1, ..., x_h; node k's gap, then its rows, x_0 = p among node 0's), which
        # fatrop's structure detection reads as the optimal control problem; the other solvers take the same one.
        cost = 0
        g, lbg, ubg, equality, w_parts = [], [], [], [], []
        for k, model in enumerate((*models.running, models.terminal)):
            running = k < h
            xk, uk = X[:, k], (U[:, k] if running else None)
            w_parts += [xk] + ([uk] if running else [])
            cost = cost + _node_cost(ca, model, xk, uk)
            blocks = [(X[:, k + 1] - step(xk, uk), np.zeros(n), np.zeros(n))] if running else []
            if k == 0:
                blocks.append((X[:, 0] - x0, np.zeros(n), np.zeros(n)))
            rows = _node_rows(ca, model, xk, uk, value)
            if rows:
                blocks.append((ca.vertcat(*rows), np.asarray(model.g_lb, dtype=float) / model.row_scales,
                               np.asarray(model.g_ub, dtype=float) / model.row_scales))
            for expression, lower, upper in blocks:
                g.append(expression)
                lbg.append(lower)
                ubg.append(upper)
                equality += [bool(e) for e in np.equal(lower, upper)]
        self.value_row = -1
        self._terminal_rows = slice(sum(a.size for a in lbg) - len(models.terminal.row_names), None)
        if models.terminal.value_row_index >= 0:
            self.value_row = self._terminal_rows.start + models.terminal.value_row_index
        w = ca.vertcat(*w_parts)
        problem = {"x": w, "p": x0, "f": cost, "g": ca.vertcat(*g)}
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._g = ca.Function("g", [w, x0], [problem["g"]])
        quiet = {"print_time": False}
        if solver == "ipopt":
            options = {**quiet, "ipopt.print_level": 0, "ipopt.sb": "yes",
                       "ipopt.warm_start_init_point": "yes", "ipopt.max_iter": 100}
            self.nlp = ca.nlpsol("ipopt", "ipopt", problem, options)
        elif solver == "fatrop":  # interior point with a Riccati recursion over the stages (CasADi 3.8's)
            options = {**quiet, "structure_detection": "auto", "equality": equality,
                       "fatrop": {"print_level": 0, "max_iter": 100, "mu_init": 1e-1}}
            self.nlp = ca.nlpsol("fatrop", "fatrop", problem, options)
        elif solver in ("sqpmethod", "sqpmethod-rti"):  # -rti: one SQP iteration a step (real-time iteration)
            iterations = 1 if solver.endswith("-rti") else reference.settings.max_sqp_iterations
            options = {**quiet, "qpsol": "qrqp", "max_iter": iterations,
                       "print_header": False, "print_iteration": False, "print_status": False,
                       "convexify_strategy": "regularize", "error_on_fail": False,
                       "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                         "error_on_fail": False}}
            self.nlp = ca.nlpsol("sqp", "sqpmethod", problem, options)
        else:
            raise SystemExit(f"casadi_comparison: unknown solver {solver!r}")
        s = reference.settings
        self.fallback = FeasiblePlanFallback(reference.value_function,
                                             getattr(reference.builder, "tail_control", None), s.time_step)
        self.records: list[StepRecord] = []
        self.reset()

    def reset(self) -> None:
        self.fallback.reset()
        self.records = []
        self._w = self._lam_g = self._lam_x = None
        self._level: float | None = None  # the terminal level's ratchet (MpcController's rule)

    def _unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n, m, h = self.n, self.m, self.h
        stages = w[: (n + m) * h].reshape(h, n + m)
        return np.vstack([stages[:, :n], w[(n + m) * h:][None]]), stages[:, n:].copy()

    def _pack(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        return np.concatenate([np.hstack([xs[:-1], us]).reshape(-1), xs[-1]])

    def _initial_guess(self, x: np.ndarray) -> np.ndarray:
        if self._w is None:
            us = np.zeros((self.h, self.m))
            tail = self.fallback.tail()
            if tail.size:
                us[: min(self.h, len(tail))] = tail[: self.h]
            xs = [x]
            for u in us:
                xs.append(np.asarray(self._step(xs[-1], u)).reshape(-1))
            return self._pack(np.array(xs), us)
        xs, us = self._unpack(self._w)
        xs = np.vstack([xs[1:], xs[-1:]])
        us = np.vstack([us[1:], us[-1:]])
        xs[0] = x
        return self._pack(xs, us)

    def step(self, state: Any) -> tuple[np.ndarray, StepRecord]:
        x = np.asarray(state, dtype=float)
        s = self.reference.settings
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        margin = None
        if self.value_row >= 0:  # the controller's terminal rule: min(V, l) >= a level that never follows V down
            margin = s.value_margin
            if s.adaptive_value_margin:
                level, _ = self.reference.value_function.value_and_gradient(x, extrapolate=True)
                attainable = min(s.value_margin, max(float(level), 0.0)) if np.isfinite(level) else 0.0
                if self._level is None or attainable > self._level:
                    self._level = attainable
                margin = self._level
            terminal = self.reference.models.terminal
            lower, upper = terminal_level_bounds(terminal.node_rows, margin)
            lbg[self._terminal_rows] = lower / terminal.row_scales
            ubg[self._terminal_rows] = upper / terminal.row_scales
        arguments = {"x0": self._initial_guess(x), "p": x, "lbg": lbg, "ubg": ubg}
        if self.solver_name == "ipopt" and self._lam_g is not None:
            arguments.update(lam_g0=self._lam_g, lam_x0=self._lam_x)
        error = None
        start = time.perf_counter()
        try:
            solution = self.nlp(**arguments)
        except Exception as exc:  # noqa: BLE001
            error, solution = f"{type(exc).__name__}: {exc}", None
        solve_time = time.perf_counter() - start
        stats = self.nlp.stats()
        violation, cost = float("inf"), float("nan")
        if solution is not None:
            w = np.asarray(solution["x"]).reshape(-1)
            g = np.asarray(self._g(w, x)).reshape(-1)
            violation = float(max(np.max(lbg - g), np.max(g - ubg), 0.0))
            cost = float(solution["f"])
            if np.all(np.isfinite(w)):
                self._w = w
                self._lam_g = np.asarray(solution["lam_g"]).reshape(-1)
                self._lam_x = np.asarray(solution["lam_x"]).reshape(-1)
        if not np.isfinite(violation):
            violation = float("inf")
        if error is None and violation <= s.constraint_tolerance:
            xs, us = self._unpack(self._w)
            self.fallback.accept(us, xs)
            control, source = us[0].copy(), ControlSource.SOLVER
        else:
            control, source = self.fallback.next_control(x)
            if control is None:
                control = self._unpack(self._w)[1][0].copy() if self._w is not None else np.zeros(self.m)
        control = np.clip(control, self.reference._lower, self.reference._upper)
        record = StepRecord(step=len(self.records), solve_time=solve_time,
                            sqp_iterations=int(stats.get("iter_count", 0)), qp_iterations=0,
                            constraint_violation=violation, cost=cost, source=source,
                            control=tuple(float(c) for c in control), solver_error=error,
                            terminal_margin=margin)
        self.records.append(record)
        return control, record


class CpuTimed:
    """A controller whose steps are also timed in process CPU time (robust to a shared machine)."""

    def __init__(self, controller: Any):
        self.controller = controller
        self.cpu_times: list[float] = []

    @property
    def records(self) -> list:
        return self.controller.records

    def reset(self) -> None:
        self.controller.reset()

    def step(self, state: Any) -> tuple[np.ndarray, Any]:
        start = time.process_time()
        out = self.controller.step(state)
        self.cpu_times.append(time.process_time() - start)
        return out


def summary(rollouts: list, cpu_times: list[float]) -> dict[str, float]:
    """Per-step solve-time figures (ms), rejected plans, failures and mean closed-loop cost."""
    records = [r for rollout in rollouts for r in rollout.records]
    times = 1e3 * np.array([r.solve_time for r in records])
    cpu = 1e3 * np.array(cpu_times)
    return {"cpu_step_median_ms": float(np.median(cpu)), "cpu_step_p99_ms": float(np.percentile(cpu, 99)),"median_ms": float(np.median(times)), "p99_ms": float(np.percentile(times, 99)),
            "max_ms": float(np.max(times)), "over_period": float(np.mean(times > PERIOD_MS)),
            "steps": int(times.size), "rejected": sum(1 for r in records if r.used_fallback),
            "failures": sum(1 for r in rollouts if r.failed),
            "mean_cost": float(np.mean([r.cost for r in rollouts])), "times_ms": times.tolist()}


def verdict(horizon: int, entry: dict[str, dict[str, Any]]) -> str:
    """One line: svmpc against every CasADi peer in ``entry`` (median, p99, rejected) and its p99 target."""
    base = entry["svmpc"]
    peers = [name for name in PEERS if name in entry]
    parts = []
    if peers:
        checks = {"median": all(base["median_ms"] < entry[n]["median_ms"] for n in peers),
                  "p99": all(base["p99_ms"] < entry[n]["p99_ms"] for n in peers),
                  "rejected": all(base["rejected"] <= entry[n]["rejected"] for n in peers)}
        parts.append(f"ahead of {', '.join(peers)} on " +
                     ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in checks.items()))
    target = P99_TARGET_MS.get(horizon)
    if target is not None:
        met = base["p99_ms"] <= target
        parts.append(f"p99 {base['p99_ms']:.2f} ms against the {target:g} ms target: {'met' if met else 'MISSED'}")
    return f"    h = {horizon}, svmpc: " + ("; ".join(parts) if parts else "no peer run")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=0, help="steps per rollout (0: the task's 200)")
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solvers", default="svmpc,sqpmethod,sqpmethod-rti,fatrop,ipopt",
                        help="svmpc and CasADi's sqpmethod (+ qrqp), sqpmethod-rti (one SQP iteration a step), "
                             "fatrop, ipopt")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None, help="histogram of step times (PNG)")
    parser.add_argument("--python-nodes", action="store_true",
                        help="also run svmpc with its Python node models (svmpc-py)")
    parser.add_argument("--filter-line-search", action="store_true",
                        help="also run svmpc with CSQP's filter line search (svmpc-filt; the default is the merit one)")
    parser.add_argument("--rti", action="store_true",
                        help="also run svmpc as a real-time iteration (svmpc-rti: one SQP iteration a step)")
    parser.add_argument("--admm", action="store_true",
                        help="also run svmpc with CSQP's own ADMM QP (svmpc-admm; the default is the interior-point QP)")
    args = parser.parse_args()
    if args.rollouts < 1 or args.steps < 0:
        parser.error("--rollouts must be >= 1 and --steps >= 0")
    solvers = args.solvers.split(",")
    unknown = set(solvers) - {"svmpc", "sqpmethod", "sqpmethod-rti", "fatrop", "ipopt"}
    if unknown:
        parser.error(f"unknown solvers {sorted(unknown)}")
    if solvers[0] != "svmpc":
        solvers = ["svmpc"] + [s for s in solvers if s != "svmpc"]
    bench = dubins_bench(args.rollouts, args.seed, args.steps)
    scenario, vf, steps, starts, plant, cost = (bench.scenario, bench.vf, bench.steps, bench.starts, bench.plant,
                                                bench.cost)
    result: dict[str, Any] = {"rollouts": args.rollouts, "steps": steps, "seed": args.seed, "horizons": {}}
    print(f"{'h':>3} {'solver':<10} {'median':>7} {'p99':>7} {'max':>7} ms  >10ms  rejected fails  cost"
          f"   median/p99 ratio to svmpc   CPU ms per step median/p99 (ratio)")
    for horizon in (int(h) for h in args.horizons.split(",")):
        reference = _controller(scenario, Method(True, horizon), vf, "native")
        controllers = {"svmpc": CpuTimed(reference)}
        if args.python_nodes:
            controllers["svmpc-py"] = CpuTimed(_controller(scenario, Method(True, horizon), vf, "python"))
        if args.rti:
            controllers["svmpc-rti"] = CpuTimed(reference.with_settings(max_sqp_iterations=1))
        if args.admm:
            controllers["svmpc-admm"] = CpuTimed(reference.with_settings(qp_solver="admm"))
        if args.filter_line_search:
            controllers["svmpc-filt"] = CpuTimed(reference.with_settings(line_search="filter"))
        for name in solvers[1:]:  # CasADi's problem is the Python node models' own code on CasADi symbols
            python = _controller(scenario, Method(True, horizon), vf, "python")
            controllers[name] = CpuTimed(CasadiMpc(python, name))
        done: dict[str, list] = {name: [] for name in controllers}
        for x0 in starts:
            for name, controller in controllers.items():
                done[name].append(run_closed_loop(controller, plant, x0, steps, running_cost=cost))
        entry = {name: summary(rollouts, controllers[name].cpu_times) for name, rollouts in done.items()}
        result["horizons"][str(horizon)] = entry
        base = entry["svmpc"]
        for name, s in entry.items():
            print(f"{horizon:>3} {name:<10} {s['median_ms']:7.2f} {s['p99_ms']:7.2f} {s['max_ms']:7.2f}    "
                  f"{100 * s['over_period']:5.1f}% {s['rejected']:8d} {s['failures']:5d} {s['mean_cost']:6.3f}"
                  f"   {s['median_ms'] / base['median_ms']:.2f} / {s['p99_ms'] / base['p99_ms']:.2f}"
                  f"   {s['cpu_step_median_ms']:.2f} / {s['cpu_step_p99_ms']:.2f}"
                  f" ({s['cpu_step_median_ms'] / base['cpu_step_median_ms']:.2f})")
        print(verdict(horizon, entry))
    if args.json is not None:
        from svmpc.atomic_files import write_text_atomic

        write_text_atomic(args.json, json.dumps(result, indent=1) + "\n")
    if args.figure is not None:
        from svmpc.plots.solve_time_figures import step_time_histogram

        step_time_histogram(result, args.figure, PERIOD_MS)


if __name__ == "__main__":
    main()
