"""The generic MPC node (SystemActionModel) against finite differences, and a closed-loop SV-MPC rollout of
the unicycle."""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import replace

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.config.scenario_tables import MpcConfig, TaskConfig, ValueGridConfig
from svmpc.control import ControlSource, GoalDistanceCost, MpcController, MpcSettings
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Box, Disc, PlanarFailureGeometry
from svmpc.safety.scenario_value import compute_value
from svmpc.scenarios import CustomCost, Scenario, parse_scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import draw_initial_states
from svmpc.systems.builtin_systems import builtin_system
from svmpc.systems.jax_system import JaxControlAffineSystem, StateAxis

from derivative_checks import analytic_action_derivatives, check_action_model
from shipped_files import REPO_ROOT

BUILTINS = ("unicycle3d", "dubins4d", "double_integrator2d", "kinematic_bicycle4d")
SHAPES = {3: (21, 21, 16), 4: (21, 21, 16, 9)}
GOAL = (3.0, 1.0)
STEP = 1e-6
HORIZON, DT = 5, 0.02


def _running_cost(x, u):
    return 0.5 * jnp.sum((x[:2] - 1.0) ** 2) + 0.3 * jnp.sum(u ** 2) + 0.2 * jnp.sin(x[2]) * u[0] + 0.1 * x[2] ** 2


def _terminal_cost(x):
    return jnp.sum(x ** 2) + jnp.cos(x[2]) + 0.5 * x[0] * x[1]


COST = CustomCost(running=_running_cost, terminal=_terminal_cost, name="test-cost")


def _scenario(name: str, cost: CustomCost | None) -> Scenario:
    system = builtin_system(name)
    failure = PlanarFailureGeometry((0, 1), Arena(-4.0, 4.0, -4.0, 4.0),
                                    (Disc((0.0, 0.0), 0.8), Box((2.0, -2.0), (0.6, 0.3), 0.4)))
    grid = ValueGridConfig(SHAPES[system.state_dim], 0.5, "low", 1e-3, 0.5, 0.1)
    return Scenario(f"fd-{name}", system, failure, TaskConfig(GOAL, 1.0, 0.01), grid, cost=cost)


@pytest.fixture(scope="module")
def node_models():
    """Per system and cost: the SV-MPC and baseline nodes, on a coarse (unconverged) grid value."""
    out = {}
    for name in BUILTINS:
        value = None
        for with_cost in (False, True):
            scenario = _scenario(name, COST if with_cost else None)
            if value is None:  # the cost does not change the value
                value = compute_value(scenario, progress=False, allow_unconverged=True)
            builder = SystemProblemBuilder(scenario)
            for heading in (0.0, 2.0):
                task = GoalDistanceCost(goal=GOAL, heading_weight=heading)
                sv = builder.build(task, HORIZON, DT, TerminalValueRow(value, 0.1, 10.0))
                base = builder.build(task, HORIZON, DT, None)
                out[(name, with_cost, heading)] = dict(first=sv.running[0], path=sv.running[2], sv_terminal=sv.terminal,
                                                       base_terminal=base.terminal, value=value,
                                                       scenario=scenario)
    return out


def _evaluate(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    xnext = np.array(data.xnext, dtype=float).reshape(-1) if u is not None else np.zeros(model.state.nx)
    return xnext, float(data.cost), np.array(data.g, dtype=float).reshape(-1)


def _states(scenario, value, count, seed):
    """States inside the arena, clear of obstacles and goal, saturated axes inside their limits, and away
    from the value grid's cell faces (where the multilinear interpolant's gradient jumps)."""
    rng = np.random.default_rng(seed)
    system = scenario.system
    lower, upper = system.state_lower.copy(), system.state_upper.copy()
    lower[:2], upper[:2] = -3.6, 3.6
    for axis in system.saturated_axes:
        lower[axis.state_index] += 0.15
        upper[axis.state_index] -= 0.15
    spec = value.spec
    states = []
    while len(states) < count:
        x = rng.uniform(lower, upper)
        if scenario.failure.margin(x) < 0.15 or math.hypot(x[0] - GOAL[0], x[1] - GOAL[1]) < 0.2:
            continue
        cells = (x - np.asarray(spec.lower)) / np.asarray(spec.spacings)
        if np.any(np.abs(cells - np.round(cells)) < 0.05):
            continue
        states.append(x)
    return states


NODES = ("first", "path", "sv_terminal", "base_terminal")


@pytest.mark.parametrize("heading", [0.0, 2.0], ids=["distance", "heading"])
@pytest.mark.parametrize("with_cost", [False, True], ids=["goal-cost", "custom-cost"])
@pytest.mark.parametrize("name", BUILTINS)
def test_node_derivatives_match_finite_differences(node_models, name, with_cost, heading):
    entry = node_models[(name, with_cost, heading)]
    system = entry["scenario"].system
    rng = np.random.default_rng(1)
    for x in _states(entry["scenario"], entry["value"], 3, seed=hash((name, with_cost, heading)) % 2**16):
        u = rng.uniform(system.control_lower, system.control_upper) * 0.8
        for node in NODES:
            model = entry[node]
            terminal = node.endswith("terminal")
            control = None if terminal else u
            # the heading term's Hessian is a PSD approximation (checked below)
            analytic = check_action_model(model, x, control, rtol=1e-5, atol=2e-5, step=STEP,
                                          skip=("Lxx",) if heading > 0.0 else (),
                                          err_msg=f"{name} cost={with_cost} heading={heading} {node} x={x}")
            if heading > 0.0:
                lxx = analytic["Lxx"]
                assert np.min(np.linalg.eigvalsh(0.5 * (lxx + lxx.T))) >= -1e-9 or with_cost
            if not with_cost and not terminal:
                np.testing.assert_array_equal(analytic["Lxu"], 0.0)


def test_node_rows_and_bounds(node_models):
    entry = node_models[("dubins4d", False, 0.0)]
    assert entry["first"].row_names == ("turn_rate", "acceleration")
    assert entry["path"].row_names == ("turn_rate", "acceleration", "limit_v", "wall_x", "wall_y",
                                       "obstacle_0:disc", "obstacle_1:box")
    failure_rows = ("limit_v", "wall_x", "wall_y", "obstacle_0:disc", "obstacle_1:box")
    assert entry["sv_terminal"].row_names == failure_rows + ("value",)  # min(V, l) >= level: both rows
    assert entry["base_terminal"].row_names == failure_rows
    assert entry["sv_terminal"].value_row_index == 5
    unicycle = node_models[("unicycle3d", False, 0.0)]
    assert unicycle["first"].row_names == ("turn_rate",)
    assert unicycle["sv_terminal"].row_names[-1] == "value"
    path = entry["path"]
    np.testing.assert_allclose(path.g_lb[:2] / path.row_scales[:2], [-2.5, -3.0])
    np.testing.assert_allclose(path.g_lb[3:5], [-4.0 + 0.01, -4.0 + 0.01])  # walls tightened by path_margin


def test_the_terminal_level_tightens_the_failure_rows_too(node_models):
    """SV-MPC's terminal demands l(x_h) >= level beside V(x_h) >= level (the true V is <= l)."""
    from svmpc.control.problem_builder import set_terminal_value_margin

    entry = node_models[("dubins4d", False, 0.0)]
    terminal = entry["sv_terminal"]
    rows, scales = terminal.node_rows, terminal.row_scales
    lower, upper = np.array(terminal.g_lb), np.array(terminal.g_ub)
    models = type("Models", (), {"terminal": terminal})()
    try:
        set_terminal_value_margin(models, 0.25)
        np.testing.assert_allclose(terminal.g_lb[1:5] / scales[1:5], [-4.0 + 0.25, -4.0 + 0.25, 0.25, 0.25])
        np.testing.assert_allclose(terminal.g_ub[1:3] / scales[1:3], [4.0 - 0.25, 4.0 - 0.25])
        assert terminal.g_lb[5] / scales[5] == pytest.approx(0.25)
        set_terminal_value_margin(models, 0.0)  # below the path margin: the failure rows keep theirs
        np.testing.assert_allclose(terminal.g_lb[1:5] / scales[1:5], [-4.0 + 0.01, -4.0 + 0.01, 0.01, 0.01])
        assert terminal.g_lb[5] == 0.0 and rows.path_margin == pytest.approx(0.01)
    finally:
        terminal.g_lb, terminal.g_ub = lower, upper


def test_node_value_row_is_the_scaled_value(node_models):
    entry = node_models[("kinematic_bicycle4d", False, 0.0)]
    model, value = entry["sv_terminal"], entry["value"]
    for x in _states(entry["scenario"], value, 5, seed=3):
        _, _, g = _evaluate(model, x, None)
        assert g[model.value_row_index] == pytest.approx(10.0 * value.value(x), rel=1e-12, abs=1e-12)


def test_calcdiff_without_calc_at_the_same_point(node_models):
    """calcDiff at a point calc did not see recomputes the rows and derivatives (and keeps xnext)."""
    entry = node_models[("dubins4d", True, 0.0)]
    model = entry["path"]
    x1, x2 = _states(entry["scenario"], entry["value"], 2, seed=5)
    u = np.array([0.5, -1.0])
    data = model.createData()
    model.calc(data, x1, u)
    xnext = np.array(data.xnext)
    model.calcDiff(data, x2, u)
    np.testing.assert_array_equal(np.array(data.xnext), xnext)
    reference = analytic_action_derivatives(model, x2, u)
    np.testing.assert_allclose(np.array(data.Fx), reference["Fx"], rtol=1e-14)
    np.testing.assert_allclose(np.array(data.Lx), reference["Lx"], rtol=1e-14)
    np.testing.assert_allclose(np.array(data.Gx), reference["Gx"], rtol=1e-14)


def test_builder_rollout_is_the_euler_model(node_models):
    entry = node_models[("unicycle3d", False, 0.0)]
    scenario = entry["scenario"]
    builder = SystemProblemBuilder(scenario)
    models = builder.build(GoalDistanceCost(goal=GOAL), HORIZON, DT, None)
    x0 = np.array([0.5, -2.0, 0.3])
    controls = np.array([[1.0], [-0.5], [0.0], [1.5], [-1.5]])
    states = builder.rollout(models, x0, controls)
    x = x0.copy()
    for k, u in enumerate(controls):
        x = x + DT * np.array([math.cos(x[2]), math.sin(x[2]), u[0]])
        np.testing.assert_allclose(states[k + 1], x, rtol=1e-14, atol=1e-14)


def test_builder_refuses_bad_margin_and_task(node_models):
    scenario = node_models[("unicycle3d", False, 0.0)]["scenario"]
    with pytest.raises(ConfigError, match="path_margin"):
        SystemProblemBuilder(scenario, path_margin=0.5)
    builder = SystemProblemBuilder(scenario)
    with pytest.raises(ConfigError, match="GoalDistanceCost"):
        builder.build("go east", HORIZON, DT, None)
    models = builder.build(GoalDistanceCost(goal=GOAL), HORIZON, DT, None)
    with pytest.raises(ConfigError, match="no terminal value row"):
        builder.set_value_margin(models, 0.1)


def _user_unicycle(gain: float) -> JaxControlAffineSystem:
    matrix = np.array([[0.0], [0.0], [gain]])
    return JaxControlAffineSystem(
        "my-unicycle", (StateAxis("px", -5, 5), StateAxis("py", -5, 5), StateAxis("theta", -math.pi, math.pi, True)),
        ("turn_rate",), (-1.5,), (1.5,), lambda x: jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), 0.0 * x[2]]),
        lambda x: jnp.asarray(matrix), heading_axis=2)


def test_node_functions_of_a_changed_system_are_not_reused():
    x, u = np.zeros(3), np.array([1.0])
    steps = []
    for gain in (1.0, 2.0):
        system = _user_unicycle(gain)
        scenario = Scenario("gain", system, PlanarFailureGeometry((0, 1), Arena(-4, 4, -4, 4)),
                            TaskConfig((3.0, 0.0), 1.0, 0.01), ValueGridConfig((11, 11, 8), 0.5, "low", 1e-3, 1.0, 0.1))
        functions = SystemProblemBuilder(scenario).node_functions(0.1)
        steps.append(functions.evaluate(x, u)[functions.slices["xnext"]][2])
        assert system.dynamics(x, u)[2] == gain
    assert steps == pytest.approx([0.1, 0.2])


# ------------------------------------------------------------------ SV-MPC of the unicycle in closed loop
EXAMPLE = REPO_ROOT / "examples" / "unicycle3d.toml"


@pytest.fixture(scope="module")
def unicycle():
    with open(EXAMPLE, "rb") as handle:
        data = tomllib.load(handle)
    data = copy.deepcopy(data)
    data["value_grid"].update(shape=[21, 21, 16], max_time=20.0)
    # value_margin 0.2 as in the example file (with 0.1, 3 of 20 such rollouts failed: see the report)
    scenario = replace(parse_scenario(data), mpc=MpcConfig(value_margin=0.2))
    value = compute_value(scenario, progress=False, allow_unconverged=True)
    return scenario, value


def test_unicycle_sv_mpc_stays_safe_from_seeded_states(unicycle):
    scenario, value = unicycle
    starts = draw_initial_states(scenario, value, 4, seed=0, level=0.2)
    assert np.all(value.values_at(starts) >= 0.2)
    mpc = scenario.mpc
    settings = MpcSettings(horizon=10, time_step=scenario.task.time_step, value_margin=mpc.value_margin,
                           max_sqp_iterations=mpc.max_sqp_iterations, max_qp_iterations=mpc.max_qp_iterations,
                           constraint_tolerance=mpc.constraint_tolerance)
    controller = MpcController(SystemProblemBuilder(scenario), GoalDistanceCost(goal=scenario.task.goal), settings,
                               value)
    plant = scenario_plant(scenario)
    for x0 in starts:
        result = run_closed_loop(controller, plant, x0, 200)
        assert not result.failed, f"SV-MPC entered the failure set at step {result.failure_step} from {x0}"
        assert result.min_margin >= 0.0
        assert len(result.states) == 201
        solver = sum(r.source == ControlSource.SOLVER for r in result.records)
        # on this coarse grid V reads above l near the walls, and the terminal's l >= level rows then
        # reject some plans that V alone would pass: 98 to 200 of 200 steps come from the solver
        assert solver >= 80, f"only {solver} solver steps from {x0}"
