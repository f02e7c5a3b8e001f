"""The compiled (native) shooting nodes against the Python ones: every number of every node kind, the
grid interpolant, the task swap, closed loops, and the backend choice where the native build fails."""

from __future__ import annotations

import logging
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.config.scenario_tables import TaskConfig, ValueGridConfig, parse_mpc
from svmpc.control import GoalDistanceCost, MpcController, MpcSettings, native_build, node_backend
from svmpc.control.native_build import native_available
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.system_action_model import SystemActionModel
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import (
    Arena,
    Box,
    CombinedFailure,
    Disc,
    FunctionFailure,
    PlanarFailureGeometry,
)
from svmpc.safety.scenario_value import compute_value
from svmpc.scenarios import CustomCost, Scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import draw_initial_states as draw_dubins_states
from svmpc.systems.builtin_systems import builtin_system
from shipped_files import REPO_ROOT

AVAILABLE, WHY = native_available()
pytestmark = pytest.mark.skipif(not AVAILABLE, reason=f"native node model not buildable here: {WHY}")

SYSTEMS = ("unicycle3d", "dubins4d", "double_integrator2d", "kinematic_bicycle4d")
SHAPES = {3: (15, 15, 12), 4: (15, 15, 12, 7)}
FIELDS = ("cost", "xnext", "g", "Fx", "Fu", "Lx", "Lu", "Lxx", "Luu", "Lxu", "Gx", "Gu")
HORIZON, DT = 4, 0.05


def _running(x, u):
    return 0.5 * jnp.sum((x[:2] - 1.0) ** 2) + 0.3 * jnp.sum(u ** 2) + 0.2 * jnp.sin(x[2]) * u[0]


def _terminal(x):
    return jnp.sum(x ** 2) + jnp.cos(x[2])


def _ring(x):  # a user failure margin: stay outside a ring of radius 1 around (-2, 2)
    return jnp.abs(jnp.hypot(x[0] + 2.0, x[1] - 2.0) - 1.0) - 0.2


def _scenario(name: str, with_cost: bool) -> Scenario:
    system = builtin_system(name)
    planar = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0),
                                   (Disc((0.0, 0.0), 0.8), Box((2.0, -2.0), (0.6, 0.3), 0.4)))
    failure = CombinedFailure((planar, FunctionFailure(_ring, system.state_dim, "ring")))
    grid = ValueGridConfig(SHAPES[system.state_dim], 0.5, "low", 1e-3, 0.3, 0.1)
    cost = CustomCost(running=_running, terminal=_terminal, name="native-test") if with_cost else None
    return Scenario(f"native-{name}", system, failure, TaskConfig((3.0, 1.0), 1.0, 0.01), grid, cost=cost)


@pytest.fixture(scope="module")
def values():
    """A coarse (unconverged) grid value per system, without the user failure function (any grid will do)."""
    out = {}
    for name in SYSTEMS:
        scenario = _scenario(name, False)
        planar = replace(scenario, failure=scenario.failure.parts[0])
        out[name] = compute_value(planar, progress=False, allow_unconverged=True)
    return out


def _pairs(name, with_cost, task, value):
    scenario = _scenario(name, with_cost)
    row = TerminalValueRow(value, 0.1, 10.0) if value is not None else None
    python = SystemProblemBuilder(scenario).build(task, HORIZON, DT, row)
    native = SystemProblemBuilder(scenario, backend="native").build(task, HORIZON, DT, row)
    assert not isinstance(native.terminal, SystemActionModel)
    return list(zip((*python.running, python.terminal), (*native.running, native.terminal))), scenario


def _numbers(model, x, u):
    data = model.createData()
    args = (x,) if u is None else (x, u)
    model.calc(data, *args)
    model.calcDiff(data, *args)
    return {f: np.array(getattr(data, f), dtype=float) for f in FIELDS}


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("with_cost", [False, True])
def test_native_nodes_equal_python_nodes(values, name, with_cost):
    task = GoalDistanceCost(goal=(3.0, 1.0), heading_weight=1.5, stop_weight=2.0)
    rng = np.random.default_rng(7)
    for value in (values[name], None):
        pairs, scenario = _pairs(name, with_cost, task, value)
        system = scenario.system
        for python, native in pairs:
            assert native.row_names == python.row_names
            np.testing.assert_array_equal(native.g_lb, python.g_lb)
            np.testing.assert_array_equal(native.g_ub, python.g_ub)
            np.testing.assert_array_equal(native.row_scales, python.row_scales)
            assert native.value_row_index == python.value_row_index
            terminal = python.terminal
            for _ in range(8):
                x = rng.uniform(system.state_lower + 0.1, system.state_upper - 0.1)
                u = None if terminal else rng.uniform(system.control_lower, system.control_upper)
                a, b = _numbers(python, x, u), _numbers(native, x, u)
                for field in FIELDS:
                    if terminal and field in ("xnext", "Fx", "Fu", "Lu", "Luu", "Lxu", "Gu"):
                        continue
                    np.testing.assert_allclose(b[field], a[field], rtol=1e-9, atol=1e-9,
                                               err_msg=f"{name} {field} at {x}, {u} (terminal={terminal})")


def test_native_grid_interpolant_equals_the_python_query(values):
    from svmpc.control.native_action_model import native_grid_value

    rng = np.random.default_rng(3)
    for name in ("unicycle3d", "dubins4d"):
        value = values[name]
        grid = native_grid_value(value)
        assert native_grid_value(value) is grid  # built once per value function
        lower, upper = np.asarray(value.spec.lower, dtype=float), np.asarray(value.spec.upper, dtype=float)
        span = upper - lower
        for _ in range(200):  # inside, outside (projected) and around the periodic heading axis
            x = rng.uniform(lower - 0.3 * span, upper + 0.3 * span)
            expected, gradient = value.value_and_gradient(x, extrapolate=True)
            got, got_gradient = grid.value_and_gradient(x)
            assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(got_gradient, gradient, rtol=1e-10, atol=1e-10)
        nan_value, nan_gradient = grid.value_and_gradient(np.full(value.state_dim, np.nan))
        assert np.isnan(nan_value) and np.all(np.isnan(nan_gradient))


def test_native_task_swap_and_value_margin(values):
    scenario = _scenario("dubins4d", False)
    value = values["dubins4d"]
    settings = MpcSettings(horizon=HORIZON, time_step=DT)
    first, second = GoalDistanceCost(goal=(3.0, 1.0)), GoalDistanceCost(goal=(-2.0, 0.5), heading_weight=1.0)
    python = MpcController(SystemProblemBuilder(scenario), first, settings, value)
    native = MpcController(SystemProblemBuilder(scenario, backend="native"), first, settings, value)
    for controller in (python, native):
        controller.set_task(second)
        controller.builder.set_value_margin(controller.models, 0.25)
    x = np.array([1.0, -1.0, 0.4, 0.8])
    pairs = zip((*python.models.running, python.models.terminal), (*native.models.running, native.models.terminal))
    for a, b in pairs:
        u = None if a.terminal else np.array([0.3, -0.2])
        na, nb = _numbers(a, x, u), _numbers(b, x, u)
        assert nb["cost"] == pytest.approx(float(na["cost"]), rel=1e-12)
        np.testing.assert_allclose(nb["Lx"], na["Lx"], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(b.g_lb, a.g_lb)
    assert native.models.terminal.task is second
    assert native.models.terminal.g_lb[native.models.terminal.value_row_index] == pytest.approx(0.25 * settings.value_scale)


@pytest.mark.parametrize("with_value", [True, False])
def test_native_dubins_mpc_equals_python_in_closed_loop(coarse_dubins_scenario, coarse_dubins_value, with_value):
    scenario = coarse_dubins_scenario
    value = coarse_dubins_value if with_value else None
    plant = scenario_plant(scenario)
    settings = MpcSettings(horizon=10, time_step=0.01, value_margin=0.1)
    task = GoalDistanceCost(goal=scenario.task.goal)
    python = MpcController(SystemProblemBuilder(scenario), task, settings, value)
    native = MpcController(SystemProblemBuilder(scenario, backend="native"), task, settings, value)
    for x0 in draw_dubins_states(coarse_dubins_scenario, coarse_dubins_value, 2, seed=0):
        a = run_closed_loop(python, plant, x0, 80)
        b = run_closed_loop(native, plant, x0, 80)
        np.testing.assert_allclose(b.states, a.states, rtol=0, atol=1e-6)
        assert [r.source for r in b.records] == [r.source for r in a.records]
        assert [r.qp_iterations for r in b.records] == [r.qp_iterations for r in a.records]


def _broken_build(monkeypatch, tmp_path):
    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)  # the suite's python default off: auto is auto
    monkeypatch.setattr(native_build, "_loaded", {})
    monkeypatch.setenv("SVMPC_NATIVE_CACHE", str(tmp_path))
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))


def test_auto_backend_falls_back_to_python_where_native_cannot_build(monkeypatch, tmp_path, caplog, values):
    _broken_build(monkeypatch, tmp_path)
    scenario = _scenario("unicycle3d", False)
    task = GoalDistanceCost(goal=(3.0, 1.0))
    with caplog.at_level(logging.WARNING):
        models = SystemProblemBuilder(scenario, backend="auto").build(task, HORIZON, DT, None)
    assert isinstance(models.terminal, SystemActionModel)
    assert "no-such-compiler" in caplog.text
    with pytest.raises(ConfigError, match="native node backend: no C\\+\\+ compiler") as error:
        SystemProblemBuilder(scenario, backend="native").build(task, HORIZON, DT, None)
    assert "\n" not in str(error.value)
    assert not list(tmp_path.glob("*.so"))  # nothing half-built is left behind


def test_native_backend_refuses_a_value_that_is_not_a_grid(values, monkeypatch, caplog):
    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)
    class Analytic:
        state_dim = 3

        def value_and_gradient(self, x, extrapolate=False):
            return float(x[0]), np.array([1.0, 0.0, 0.0])

    scenario = _scenario("unicycle3d", False)
    task = GoalDistanceCost(goal=(3.0, 1.0))
    row = TerminalValueRow(Analytic(), 0.0, 10.0)
    with pytest.raises(ConfigError, match="needs a grid value function"):
        SystemProblemBuilder(scenario, backend="native").build(task, HORIZON, DT, row)
    with caplog.at_level(logging.WARNING):
        models = SystemProblemBuilder(scenario, backend="auto").build(task, HORIZON, DT, row)
    assert isinstance(models.terminal, SystemActionModel)
    assert "grid value function" in caplog.text or "needs a grid" in str(node_backend._WARNED)


def test_node_backend_is_validated(monkeypatch):
    with pytest.raises(ConfigError, match="node backend must be one of"):
        SystemProblemBuilder(_scenario("unicycle3d", False), backend="fast")
    assert parse_mpc({"node_backend": "native"}, "[mpc]").node_backend == "native"
    with pytest.raises(ConfigError, match=r"\[mpc\].node_backend"):
        parse_mpc({"node_backend": "gpu"}, "[mpc]")
    monkeypatch.setenv("SVMPC_NODE_BACKEND", "gpu")
    with pytest.raises(ConfigError, match="SVMPC_NODE_BACKEND must be one of"):
        SystemProblemBuilder(_scenario("unicycle3d", False)).build(GoalDistanceCost(goal=(3.0, 1.0)), HORIZON, DT, None)


def test_compiled_plan_check_equals_the_python_check(coarse_dubins_scenario, coarse_dubins_value):
    scenario = coarse_dubins_scenario
    settings = MpcSettings(horizon=10, time_step=0.01, value_margin=0.1)
    controller = MpcController(SystemProblemBuilder(scenario, backend="native"),
                               GoalDistanceCost(goal=scenario.task.goal), settings, coarse_dubins_value)
    assert controller._checked_plan is not None
    for x0 in draw_dubins_states(coarse_dubins_scenario, coarse_dubins_value, 3, seed=1):
        for _ in range(5):
            _, record = controller.step(x0)
            violation, cost, xs, us = controller._checked_plan(controller.solver, controller._all_scales)
            python_xs, python_us = controller._read_solution()
            np.testing.assert_array_equal(xs, python_xs)
            np.testing.assert_array_equal(us, python_us)
            assert (violation, cost) == pytest.approx(controller._check_plan(python_xs, python_us), abs=1e-12)
            assert violation == pytest.approx(record.constraint_violation, abs=1e-12)
    bad = np.array(controller.solver.xs)
    bad[3, 0] = np.nan
    controller.solver.setCandidate(list(bad), list(np.array(controller.solver.us)), False)
    violation, cost, xs, us = controller._checked_plan(controller.solver, controller._all_scales)
    assert violation == np.inf and np.isnan(cost) and xs is None and us is None


def test_a_study_from_the_cli_runs_the_compiled_nodes_on_auto(tmp_path, svmpc_main, monkeypatch):
    from pathlib import Path

    from svmpc.control import native_action_model

    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)  # the suite's python default off: the product's auto
    gusts = REPO_ROOT / "examples" / "dubins4d_gusts.toml"
    text = gusts.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    (tmp_path / "tiny.toml").write_text(text.replace("duration = 6.0", "duration = 0.3"))
    monkeypatch.setattr(native_action_model, "_NODES", {})
    status, out, err = svmpc_main(["study", "--scenario", "tiny.toml", "--trials", "2", "--horizons", "10",
                                   "--workers", "1", "--cache", "cache", "--out", "out", "--no-certify"], tmp_path)
    assert status == 0, err
    assert native_action_model._NODES, "the study did not build compiled nodes"
    assert (tmp_path / "out" / "results.json").exists()


@pytest.mark.parametrize("model", ["fast", "python,python", ",", "native,gpu"])
def test_bench_mpc_refuses_a_bad_model_list_before_any_work(tmp_path, svmpc_main, model):
    status, _, err = svmpc_main(["bench", "mpc", "--model", model, "--cache", "cache"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "--model" in lines[0], lines
    assert not (tmp_path / "cache").exists()


def test_an_unwritable_cache_falls_back_on_auto_and_is_one_line_on_native(monkeypatch, tmp_path, caplog):
    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)
    monkeypatch.setattr(native_build, "_loaded", {})
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SVMPC_NATIVE_CACHE", str(blocker / "cache"))  # mkdir under a file fails
    scenario = _scenario("unicycle3d", False)
    task = GoalDistanceCost(goal=(3.0, 1.0))
    with caplog.at_level(logging.WARNING):
        models = SystemProblemBuilder(scenario, backend="auto").build(task, HORIZON, DT, None)
    assert isinstance(models.terminal, SystemActionModel)
    with pytest.raises(ConfigError, match="native node backend: compiled-code cache") as error:
        SystemProblemBuilder(scenario, backend="native").build(task, HORIZON, DT, None)
    assert "\n" not in str(error.value)
