"""svmpc's interior-point QP inside CSQP's SQP (MpcSettings.qp_solver, native/interior_point_csqp.cpp):
the same QP step and multipliers as CSQP's ADMM run to convergence, the same closed loop, and ADMM where
the interior-point method cannot solve a QP."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from svmpc.config.scenario_tables import TaskConfig, ValueGridConfig, parse_mpc
from svmpc.control import GoalDistanceCost, MpcController, MpcSettings
from svmpc.control import mpc_controller
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry
from svmpc.scenarios import Scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.systems.builtin_systems import builtin_system
from svmpc.systems.c_code import NativeBuildError

GOAL = (3.0, 1.0)


def _scenario() -> Scenario:
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Disc((0.0, 0.0), 0.8),))
    return Scenario("interior-point", builtin_system("dubins4d"), failure, TaskConfig(GOAL, 1.0, 0.01),
                    ValueGridConfig((21, 21, 16, 9), 0.5, "low", 1e-3, 0.5, 0.1))


def _controller(backend: str = "native", **settings) -> MpcController:
    return MpcController(SystemProblemBuilder(_scenario(), backend=backend), GoalDistanceCost(goal=GOAL),
                         MpcSettings(horizon=12, **settings))


def _dense_qp_step(controller: MpcController, xs: np.ndarray, us: np.ndarray):
    """The SQP subproblem at (xs, us), written out as one dense QP and solved by proxsuite to 1e-10:
    the reference (dx, du, row multipliers y with CSQP's sign: upper bound > 0, where they belong, and the
    QP's objective and rows as a function of (dx, du))."""
    from proxsuite import proxqp

    problem = controller.problem
    problem.calc(list(xs), list(us))
    problem.calcDiff(list(xs), list(us))
    T, models, datas = problem.T, list(problem.runningModels), list(problem.runningDatas)
    nx, nu = xs.shape[1], us.shape[1]
    # w = [du_0 .. du_{T-1}, dx_1 .. dx_T]; dx_0 = 0
    n = T * nu + T * nx
    iu = lambda t: slice(t * nu, (t + 1) * nu)  # noqa: E731
    ix = lambda t: slice(T * nu + (t - 1) * nx, T * nu + t * nx)  # noqa: E731  (t >= 1)
    H, g = np.zeros((n, n)), np.zeros(n)
    A, b = np.zeros((T * nx, n)), np.zeros(T * nx)
    rows, lower, upper, where = [], [], [], []
    for t in range(T + 1):
        d = datas[t] if t < T else problem.terminalData
        m = models[t] if t < T else problem.terminalModel
        if t < T:
            H[iu(t), iu(t)] += d.Luu
            g[iu(t)] += d.Lu
        if t > 0:
            H[ix(t), ix(t)] += d.Lxx
            g[ix(t)] += d.Lx
            if t < T:
                H[ix(t), iu(t)] += d.Lxu
                H[iu(t), ix(t)] += d.Lxu.T
        if t < T:  # dx_{t+1} = Fx dx_t + Fu du_t + gap
            eq = slice(t * nx, (t + 1) * nx)
            A[eq, ix(t + 1)] = np.eye(nx)
            A[eq, iu(t)] = -d.Fu
            if t > 0:
                A[eq, ix(t)] = -d.Fx
            b[eq] = m.state.diff(xs[t + 1], np.array(d.xnext))  # CSQP's gap: xnext (-) x_{t+1}
        G = np.atleast_2d(np.array(d.Gx)).reshape(m.ng, nx)
        for k in range(m.ng):
            row = np.zeros(n)
            if t > 0:
                row[ix(t)] = G[k]
            if t < T:
                row[iu(t)] = np.atleast_2d(np.array(d.Gu)).reshape(m.ng, nu)[k]
            rows.append(row)
            lower.append(m.g_lb[k] - d.g[k])
            upper.append(m.g_ub[k] - d.g[k])
            where.append((t, k))
    C = np.array(rows)
    lower, upper = np.array(lower), np.array(upper)
    qp = proxqp.dense.QP(n, T * nx, len(rows))
    qp.settings.eps_abs = 1e-10
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 10_000
    qp.init(H, g, A, b, C, np.maximum(lower, -1e20), np.minimum(upper, 1e20))
    qp.solve()
    w, z = qp.results.x, qp.results.z
    du = np.array([w[iu(t)] for t in range(T)])
    dx = np.array([np.zeros(nx)] + [w[ix(t)] for t in range(1, T + 1)])

    def objective_and_rows(dx_: np.ndarray, du_: np.ndarray) -> tuple[float, float]:
        v = np.concatenate([np.ravel(du_), np.ravel(dx_[1:])])
        c = C @ v
        return 0.5 * v @ H @ v + g @ v, float(max(np.max(c - upper), np.max(lower - c)))

    return dx, du, z, where, objective_and_rows


def _ipm_step(controller: MpcController, xs: np.ndarray, us: np.ndarray):
    solver = controller.solver
    solver.setCandidate(list(xs), list(us), False)
    solver.calc(True)
    solver.computeDirection(True)
    y = [np.ravel(v) for v in solver.y]
    return np.array(solver.dx), np.array(solver.du), y


@pytest.mark.parametrize("x0", [(-3.0, -2.0, 0.3, 0.5), (-1.05, 0.0, 0.0, 2.0), (1.0, 1.0, 2.5, 2.0)])
def test_the_step_and_multipliers_are_the_dense_qp_solution(x0):
    """The interior-point step and its bound multipliers against the same QP written out densely and solved
    by proxsuite (an independent QP solver).  The turn rate and acceleration bounds are tightened on every
    node so that rows are active at the solution."""
    x0 = np.array(x0)
    controller = _controller()
    assert type(controller.solver).__name__ == "InteriorPointCSQP"
    for model in controller.models.running:
        lb, ub = np.array(model.g_lb), np.array(model.g_ub)
        lb[0], ub[0], ub[1] = -0.01, 0.01, 0.02  # scaled rows: |turn rate| <= 0.1 rad/s, dv/dt <= 0.2 m/s^2
        model.g_lb, model.g_ub = lb, ub
    controller.step(x0)
    xs, us = np.array(controller.solver.xs), np.array(controller.solver.us)
    xs[0] = x0
    controller.solver.ipm_tolerance = 1e-8
    dx, du, y = _ipm_step(controller, xs, us)
    assert controller.solver.ipm_converged and controller.solver.qp_iters < 50
    dx_ref, du_ref, z_ref, where, evaluate = _dense_qp_step(controller, xs, us)
    assert np.count_nonzero(np.abs(z_ref) > 1e-3) >= 3  # rows are active
    (objective, violation), (best, _) = evaluate(dx, du), evaluate(dx_ref, du_ref)
    # a convex QP's duality gap bounds how far a primal-dual feasible point is from optimal: sum s z, at most
    # (number of bounds) x the tolerance on mu
    bounds = sum(np.isfinite(m.g_lb).sum() + np.isfinite(m.g_ub).sum()
                 for m in (*controller.models.running, controller.models.terminal))
    assert violation <= 1e-7 and best - 1e-9 <= objective <= best + bounds * 1e-8 + 1e-9
    # (the step itself is not compared: the QP's Hessian is singular, so its minimisers form a set and an
    # active row's slack of 1e-8 moves the step along it; the objective above is the sharp test)
    y_flat = np.array([y[t][k] for t, k in where])
    assert np.allclose(y_flat, z_ref, atol=1e-3 * max(1.0, np.abs(z_ref).max()))


def test_the_fixed_size_kernel_is_the_dynamic_one():
    """The kernel with compile-time sizes (4 states, 2 controls here) computes the dynamic kernel's step,
    multipliers and closed loop, up to round-off; a shape without one runs the dynamic kernel."""
    x0 = np.array([-1.05, 0.0, 0.0, 2.0])
    results = {}
    for fixed in (True, False):
        controller = _controller()
        controller.solver.ipm_fixed_size = fixed
        controller.step(x0)
        xs, us = np.array(controller.solver.xs), np.array(controller.solver.us)
        results[fixed] = (_ipm_step(controller, xs, us), controller.solver.ipm_kernel, xs, us)
    (dx, du, y), kernel, xs, us = results[True]
    (dx_d, du_d, y_d), kernel_d, xs_d, us_d = results[False]
    assert (kernel, kernel_d) == ("4x2", "dynamic")
    assert np.allclose(xs, xs_d, atol=1e-9) and np.allclose(us, us_d, atol=1e-9)
    assert np.allclose(dx, dx_d, atol=1e-9) and np.allclose(du, du_d, atol=1e-9)
    assert all(np.allclose(a, b, atol=1e-6) for a, b in zip(y, y_d))


@pytest.mark.parametrize("system, x0, kernel", [
    ("unicycle3d", (-2.5, -0.6, 0.3), "3x1"),
    ("kinematic_car5d", (-2.5, -0.6, 0.3, 0.5, 0.0), "5x2"),
])
def test_each_fixed_size_kernel_runs_the_dynamic_ones_closed_loop(system, x0, kernel):
    """The other compile-time shapes (one control; five states) against the dynamic kernel, on a closed loop."""
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0), (Disc((0.0, 0.0), 0.8),))
    dims = builtin_system(system).state_dim
    scenario = Scenario(system, builtin_system(system), failure, TaskConfig(GOAL, 1.0, 0.01),
                        ValueGridConfig((11,) * dims, 0.5, "low", 1e-3, 0.5, 0.1))
    plant = scenario_plant(scenario)
    runs, kernels = {}, {}
    for fixed in (True, False):
        controller = MpcController(SystemProblemBuilder(scenario, backend="native"), GoalDistanceCost(goal=GOAL),
                                   MpcSettings(horizon=12))

        class Configured:  # the kernel choice survives the closed loop's reset (a new solver)
            records = property(lambda self: controller.records)

            def reset(self) -> None:
                controller.reset()
                controller.solver.ipm_fixed_size = fixed

            def step(self, state):
                return controller.step(state)

        runs[fixed] = run_closed_loop(Configured(), plant, np.array(x0), 60)
        kernels[fixed] = controller.solver.ipm_kernel
    assert kernels == {True: kernel, False: "dynamic"}
    assert not runs[True].failed and runs[True].cost == pytest.approx(runs[False].cost, rel=1e-9)
    assert [r.qp_iterations for r in runs[True].records] == [r.qp_iterations for r in runs[False].records]


@pytest.mark.parametrize("backend", ["native", "python"])
def test_the_closed_loop_is_the_admm_one(backend):
    plant = scenario_plant(_scenario())
    x0 = np.array([-2.5, -0.6, 0.3, 0.5])
    runs = {qp: run_closed_loop(_controller(backend, qp_solver=qp), plant, x0, 120) for qp in ("interior-point", "admm")}
    ipm, admm = runs["interior-point"], runs["admm"]
    assert not ipm.failed and not admm.failed
    assert ipm.cost == pytest.approx(admm.cost, rel=5e-3)
    assert sum(r.used_fallback for r in ipm.records) <= sum(r.used_fallback for r in admm.records)
    # the interior-point QP needs fewer iterations (counts, not times)
    assert np.mean([r.qp_iterations for r in ipm.records]) < np.mean([r.qp_iterations for r in admm.records])


def test_a_qp_without_interior_goes_to_admm():
    """A row with lb == ub (an equality) has no interior: that QP is CSQP's ADMM's."""
    controller = _controller("python")
    model = controller.models.running[4]
    lb, ub = np.array(model.g_lb), np.array(model.g_ub)
    lb[0] = ub[0] = 0.0  # the turn rate pinned to zero at node 4
    model.g_lb, model.g_ub = lb, ub
    _, record = controller.step(np.array([-2.5, -0.6, 0.3, 0.5]))
    assert controller.solver.admm_fallbacks >= 1 and controller.solver.ipm_solved == 0
    assert np.isfinite(record.cost)


def test_an_infeasible_qp_gets_the_step_of_least_violation():
    """Elastic rows: a linearisation no step can satisfy is still solved (no hand-over to ADMM); the
    impossible row keeps a violation and its multiplier sits at the elastic weight."""
    controller = _controller("python")
    model = controller.models.running[3]
    lb = np.array(model.g_lb)
    lb[2] = 2.9  # speed >= 2.9 m/s at node 3, from 0.5 m/s with |dv/dt| <= 3: no plan reaches it
    model.g_lb = lb
    control, _ = controller.step(np.array([-2.5, -0.6, 0.3, 0.5]))
    solver = controller.solver
    assert solver.admm_fallbacks == 0 and solver.ipm_solved >= 1 and solver.ipm_converged
    assert np.all(np.isfinite(control))
    assert np.array(solver.y[3])[2] == pytest.approx(-solver.ipm_elastic, rel=1e-3)  # lower bound: y < 0


def test_bad_qp_solver_names_are_refused():
    with pytest.raises(ConfigError, match="qp_solver"):
        MpcSettings(qp_solver="osqp")
    with pytest.raises(ConfigError, match="qp_solver"):
        parse_mpc({"qp_solver": "ipm"}, "scenario.mpc")
    assert parse_mpc({}, "scenario.mpc").qp_solver == "interior-point"
    assert parse_mpc({"qp_solver": "admm"}, "scenario.mpc").qp_solver == "admm"
    assert MpcSettings().qp_solver == "interior-point"


def test_without_the_extension_admm_runs_and_says_why(monkeypatch, caplog):
    def unavailable():
        raise NativeBuildError("no C++ compiler 'c++' on PATH")

    monkeypatch.setattr(mpc_controller, "interior_point_module", unavailable)
    monkeypatch.setattr(mpc_controller, "_WARNED_QP", [])
    with caplog.at_level(logging.WARNING, logger="svmpc.control.mpc_controller"):
        controller = _controller()
    assert type(controller.solver).__name__ == "SolverCSQP"
    assert any("ADMM" in r.getMessage() and "compiler" in r.getMessage() for r in caplog.records)


def test_a_budget_that_runs_out_mid_qp_keeps_the_interior_point_iterate():
    """With MpcSettings.time_budget the interior-point QP stops at the budget and its current iterate is the
    step (CSQP then stops): the QP is not handed to ADMM with no time left, and the plan is checked as ever."""
    controller = _controller(time_budget=3e-4)
    x = np.array([-2.5, -0.6, 0.3, 0.5])
    for _ in range(5):
        control, record = controller.step(x)
        assert np.all(np.isfinite(control))
        assert record.used_fallback == (record.constraint_violation > controller.settings.constraint_tolerance)
    assert controller.solver.admm_fallbacks == 0


def test_the_budget_clock_starts_at_each_solve():
    """The QP's time budget counts from the start of the solve that runs it, not from the solver's
    construction (mim_solvers' binding calls SolverCSQP::solve by name, so the class binds its own)."""
    import time

    controller = _controller(time_budget=0.05)
    time.sleep(0.1)  # longer than the budget, before the first solve
    _, record = controller.step(np.array([-2.5, -0.6, 0.3, 0.5]))
    solver = controller.solver
    assert solver.ipm_converged and not solver.max_solve_time_reached
    assert solver.qps_in_solve == solver.ipm_solved  # the count restarts at the (first) solve
    assert not record.used_fallback


def test_the_warm_start_keeps_the_closed_loop_with_fewer_iterations():
    """Each QP after the first starts from the step 0 and the previous multipliers
    (MpcSettings.qp_warm_start): the closed loop of cold starts, in fewer interior-point iterations."""
    plant = scenario_plant(_scenario())
    x0 = np.array([-2.5, -0.6, 0.3, 0.5])
    runs, warm_starts = {}, {}
    for warm in (True, False):
        controller = _controller(qp_warm_start=warm)
        runs[warm] = run_closed_loop(controller, plant, x0, 120)
        warm_starts[warm] = controller.solver.ipm_warm_starts
    assert warm_starts[True] > 0 and warm_starts[False] == 0
    assert not runs[True].failed and runs[True].cost == pytest.approx(runs[False].cost, rel=1e-5)
    iterations = {warm: sum(r.qp_iterations for r in run.records) for warm, run in runs.items()}
    assert iterations[True] < 0.9 * iterations[False]
    with pytest.raises(ConfigError, match="qp_warm_start"):
        MpcSettings(qp_warm_start="yes")


def test_an_arm_file_chooses_its_qp_and_a_bad_name_is_refused():
    from svmpc.config.toml_fields import read_toml
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.scenarios.arm_scenario import parse_arm_scenario
    from shipped_files import arm_file

    data = read_toml(arm_file("kuka-paper"))
    assert arm_settings(parse_arm_scenario(data)).qp_solver == "admm"  # the arms' default
    mpc = dict(data.get("mpc", {}))
    chosen = parse_arm_scenario({**data, "mpc": {**mpc, "qp_solver": "interior-point"}})
    assert chosen.qp_solver == "interior-point" and arm_settings(chosen).qp_solver == "interior-point"
    with pytest.raises(ConfigError, match="qp_solver"):
        parse_arm_scenario({**data, "mpc": {**mpc, "qp_solver": "osqp"}})
