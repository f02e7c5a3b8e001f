"""The compiled arm rows (svmpc/control/native/arm_rows.cpp) against the Python ones: every residual,
whole nodes, the braking value, closed loops, and the backend choice where they cannot be used."""

from __future__ import annotations

import logging
from dataclasses import replace

import crocoddyl
import numpy as np
import pytest

from svmpc.control import native_build
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.control.arm_problem import (
    ArmGoalTask,
    ArmProblemBuilder,
    CollisionResidual,
    StepEndAcceleration,
    ValueResidual,
    _Scaled,
)
from svmpc.control.native_arm_rows import ArmRowFactory
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.geometry.arm_spheres import CollisionSphere, SphereModel
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere, rotation_from_rpy
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.shipped import load_shipped
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.studies.arm_trial import initial_states, run_trial

from derivative_checks import numeric_jacobian

try:
    native_build.arm_rows_module()
    AVAILABLE, WHY = True, ""
except native_build.NativeBuildError as exc:
    AVAILABLE, WHY = False, str(exc)
pytestmark = pytest.mark.skipif(not AVAILABLE, reason=f"compiled arm rows not buildable here: {WHY}")

OBSTACLES = (  # every kind the fused kernel holds, placed so that random postures reach inside some
    OrientedBox((0.4, -0.2, 0.4), (0.15, 0.2, 0.25), rotation_from_rpy(0.2, 0.1, 0.4)),
    Cylinder.vertical((0.35, 0.3), 0.12, 0.0, 0.8),
    Sphere((0.15, 0.0, 0.45), 0.1),
    Capsule((-0.4, 0.3, 0.3), (-0.3, -0.3, 0.6), 0.1),
    HalfSpace.table_top(0.1),
)


@pytest.fixture(scope="module")
def iiwa():
    scenario = load_shipped("kuka-paper")
    return scenario, build_arm(scenario)


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario("examples/arms/panda_table.toml")
    robot = build_arm(scenario)
    spheres = SphereModel(robot.model, [CollisionSphere(link, center, radius) for link, center, radius in (
        ("panda_link2", (0.0, -0.1, 0.0), 0.08), ("panda_link3", (0.04, 0.0, -0.06), 0.07),
        ("panda_link4", (-0.04, 0.05, 0.0), 0.07), ("panda_link5", (0.0, 0.05, -0.15), 0.06),
        ("panda_link7", (0.0, 0.0, 0.08), 0.05), ("panda_hand", (0.0, 0.0, 0.1), 0.0))])
    return scenario, robot, ArmCollision(spheres, OBSTACLES)


def _python(residual, robot, x, u):
    data = residual.createData(crocoddyl.DataCollectorMultibody(robot.model.createData()))
    residual.calc(data, x, u)
    residual.calcDiff(data, x, u)
    nr = residual.nr
    return np.atleast_1d(data.r), np.reshape(data.Rx, (nr, -1)), np.reshape(data.Ru, (nr, -1))


def _compiled(factory, residual, x, u):
    r, rx, ru = factory.module.evaluate_residual(residual, x, u)
    return np.atleast_1d(r), np.reshape(rx, (residual.nr, -1)), np.reshape(ru, (residual.nr, -1))


def _states(robot, count, seed, speed=1.0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        yield np.concatenate([q, speed * rng.normal(size=robot.nq)]), rng.normal(size=robot.nq)


@pytest.mark.parametrize("rows", [1, 8, 30])
def test_sphere_rows_equal_the_python_rows_for_every_shape(panda, rows):
    _, robot, collision = panda
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(collision)
    python = CollisionResidual(state, robot.nq, collision, 10.0, rows)
    compiled = factory.collision(state, robot.nq, rows, 10.0)
    assert compiled.nr == python.rows
    inside = 0
    for x, u in _states(robot, 150, seed=rows):
        r, rx, _ = _compiled(factory, compiled, x, u)
        r_py, rx_py, _ = _python(python, robot, x, u)
        np.testing.assert_allclose(r, r_py, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rx, rx_py, rtol=0, atol=1e-12)
        inside += int(r.min() < 0.0)
    assert inside > 10  # overlapping pairs were checked too


def test_sphere_rows_jacobian_matches_finite_differences(panda):
    _, robot, collision = panda
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(collision)
    compiled = factory.collision(state, robot.nq, 8, 1.0)
    everything = factory.collision(state, robot.nq, collision.pair_count, 1.0)
    for x, u in _states(robot, 10, seed=4):
        r, rx, _ = _compiled(factory, everything, x, u)  # every pair, in pair order
        _, rx8, _ = _compiled(factory, compiled, x, u)
        np.testing.assert_array_equal(rx8, rx[np.argsort(r, kind="stable")[:8]])
        fd = numeric_jacobian(lambda xx: _compiled(factory, everything, xx, u)[0], x, step=1e-7,
                              indices=range(robot.nq))
        for j in range(robot.nq):
            np.testing.assert_allclose(fd[:, j], rx[:, j], atol=2e-6)


def test_step_end_acceleration_and_scaled_rows_equal_the_python_rows(iiwa):
    _, robot = iiwa
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(arm_collision(iiwa[0], robot))
    scale = np.linspace(0.5, 2.0, robot.nq)
    compiled = factory.step_end_acceleration(state, robot.nq, 0.01, scale)
    python = StepEndAcceleration(state, robot.nq, robot, 0.01, scale)
    for x, u in _states(robot, 40, seed=1):
        u = 20.0 * u
        for a, b in zip(_compiled(factory, compiled, x, u), _python(python, robot, x, u)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-10)
    # (the scaled acceleration rows read the action model's data: the whole-node test covers them)
    compiled = factory.scaled(crocoddyl.ResidualModelControl(state, robot.nq), 0.1)
    python = _Scaled(crocoddyl.ResidualModelControl(state, robot.nq), 0.1, state, robot.nq, robot.nq)
    for x, u in _states(robot, 5, seed=2):
        for a, b in zip(_compiled(factory, compiled, x, u), _python(python, robot, x, u)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


@pytest.mark.parametrize("relaxation", [0.0, 0.05])
def test_braking_value_row_equals_the_braking_value(panda, iiwa, relaxation):
    for scenario, robot, collision in (panda, (*iiwa, arm_collision(*iiwa))):
        value = BrakingValueFunction.from_scenario(scenario, robot)
        value = BrakingValueFunction(robot, collision, value.a_lo, value.a_hi, value.tau_max, value.sample_dt,
                                     value.control_dt, value.plant_substeps, relaxation)
        state = crocoddyl.StateMultibody(robot.model)
        factory = ArmRowFactory(collision)
        row = factory.value_row(state, robot.nq, value, 100.0)
        terms = set()
        for x, u in _states(robot, 150, seed=7, speed=0.6):
            r, rx, _ = _compiled(factory, row, x, u)
            v, g = value.value_and_gradient(x)
            assert r[0] == pytest.approx(100.0 * v, abs=1e-12)
            np.testing.assert_allclose(rx[0], 100.0 * g, rtol=0, atol=1e-11)
            terms.add(int(np.count_nonzero(g)))
        assert len(terms) >= 2  # the collision term and a limit term were both active somewhere


def test_a_value_other_than_braking_keeps_the_python_value_row(iiwa):
    scenario, robot = iiwa

    class Shifted(BrakingValueFunction):  # a subclass may change the value: not compiled
        pass

    factory = ArmRowFactory(arm_collision(scenario, robot))
    base = BrakingValueFunction.from_scenario(scenario, robot)
    shifted = Shifted(robot, base.collision, base.a_lo, base.a_hi)
    assert factory.value_row(crocoddyl.StateMultibody(robot.model), robot.nq, shifted, 1.0) is None


def _node_fields(model, data, x, u):
    if u is None:
        model.calc(data, x)
        model.calcDiff(data, x)
    else:
        model.calc(data, x, u)
        model.calcDiff(data, x, u)
    return {name: np.array(getattr(data, name), dtype=float)
            for name in ("cost", "xnext", "g", "Fx", "Fu", "Lx", "Lu", "Lxx", "Luu", "Lxu", "Gx", "Gu")}


@pytest.mark.parametrize("with_value", [False, True])
def test_whole_nodes_equal_the_python_nodes(iiwa, with_value):
    scenario, robot = iiwa
    task = ArmGoalTask(goal=scenario.task.goal)
    value_row = TerminalValueRow(braking_value_function(scenario, robot), 0.01, 100.0) if with_value else None
    python = ArmProblemBuilder.from_scenario(scenario, robot, backend="python").build(task, 4, 0.01, value_row)
    native_builder = ArmProblemBuilder.from_scenario(scenario, robot, backend="native")
    native = native_builder.build(task, 4, 0.01, value_row)
    assert native_builder.compiled_rows
    for a_models, b_models in ((python.running, native.running), ((python.terminal,), (native.terminal,))):
        for a, b in zip(a_models, b_models):
            a_data, b_data = a.createData(), b.createData()
            np.testing.assert_array_equal(a.g_lb, b.g_lb)
            for x, u in _states(robot, 8, seed=3, speed=0.5):
                u = None if b is native.terminal else 10.0 * u
                fa, fb = _node_fields(a, a_data, x, u), _node_fields(b, b_data, x, u)
                for name in fa:
                    np.testing.assert_allclose(fb[name], fa[name], rtol=1e-11, atol=1e-10, err_msg=name)
    for a, b in zip(python.row_scales, native.row_scales):
        np.testing.assert_array_equal(a, b)


def test_closed_loops_are_the_same_on_both_backends(iiwa, monkeypatch):
    scenario, robot = iiwa
    scenario = replace(scenario, task=replace(scenario.task, duration=0.4))
    value = braking_value_function(scenario, robot)
    settings = arm_settings(scenario)
    for x0 in initial_states(scenario, robot, value, 2):
        results = []
        for backend in ("python", "native"):
            monkeypatch.setenv("SVMPC_NODE_BACKEND", backend)  # the study's builders are on auto
            results.append(run_trial("sv-mpc", 0, x0, scenario, robot, value, settings))
        a, b = results
        assert (a.success, a.collided, a.fallbacks) == (b.success, b.collided, b.fallbacks)
        np.testing.assert_allclose(b.ee_path, a.ee_path, rtol=0, atol=1e-6)
        assert b.cost == pytest.approx(a.cost, rel=1e-9)


def test_other_shapes_fall_back_on_auto_and_are_one_line_on_native(iiwa, monkeypatch, caplog):
    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)
    scenario, robot = iiwa

    class Ball(Sphere):  # a user shape: not in the fused kernel
        pass

    collision = ArmCollision(arm_collision(scenario, robot).spheres, (Ball((0.5, 0.0, 0.5), 0.1),))
    builder = ArmProblemBuilder(robot, collision, np.array(scenario.acceleration_lower),
                                np.array(scenario.acceleration_upper), robot.torque_limits, backend="auto")
    with caplog.at_level(logging.WARNING):
        models = builder.build(ArmGoalTask(goal=scenario.task.goal), 3, 0.01, None)
    assert not builder.compiled_rows and "Ball" in caplog.text
    assert isinstance(models.terminal.differential.constraints.constraints["c_collision"].constraint.residual,
                      CollisionResidual)
    builder = ArmProblemBuilder(robot, collision, np.array(scenario.acceleration_lower),
                                np.array(scenario.acceleration_upper), robot.torque_limits, backend="native")
    with pytest.raises(ConfigError, match="native node backend: compiled arm rows support") as error:
        builder.build(ArmGoalTask(goal=scenario.task.goal), 3, 0.01, None)
    assert "\n" not in str(error.value)


def test_the_python_backend_keeps_the_python_rows(iiwa):
    scenario, robot = iiwa
    builder = ArmProblemBuilder.from_scenario(scenario, robot, backend="python")
    value_row = TerminalValueRow(braking_value_function(scenario, robot), 0.01, 100.0)
    models = builder.build(ArmGoalTask(goal=scenario.task.goal), 3, 0.01, value_row)
    assert not builder.compiled_rows
    residual = models.terminal.differential.constraints.constraints["e_value"].constraint.residual
    assert isinstance(residual, ValueResidual)


def test_a_non_finite_state_is_an_error_not_a_value(iiwa):
    scenario, robot = iiwa
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(arm_collision(scenario, robot))
    row = factory.value_row(state, robot.nq, braking_value_function(scenario, robot), 1.0)
    x = np.full(2 * robot.nq, np.nan)
    with pytest.raises(ValueError, match="finite"):
        factory.module.evaluate_residual(row, x, np.zeros(robot.nq))


def test_a_braking_value_among_other_shapes_keeps_its_python_row(iiwa):
    scenario, robot = iiwa

    class Ball(Sphere):  # a user shape: not in the fused kernel
        pass

    base = BrakingValueFunction.from_scenario(scenario, robot)
    collision = ArmCollision(base.collision.spheres, (Ball((0.5, 0.0, 0.5), 0.1),))
    value = BrakingValueFunction(robot, collision, base.a_lo, base.a_hi)
    factory = ArmRowFactory(arm_collision(scenario, robot))
    assert factory.value_row(crocoddyl.StateMultibody(robot.model), robot.nq, value, 1.0) is None


def test_the_verified_extension_row_is_its_relaxed_braking_value(iiwa):
    from svmpc.safety.braking_extension import BrakingExtensionValueFunction

    scenario, robot = iiwa
    extension = BrakingExtensionValueFunction(BrakingValueFunction.from_scenario(scenario, robot), 0.0113)
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(arm_collision(scenario, robot))
    row = factory.value_row(state, robot.nq, extension, 1.0)
    for x, u in _states(robot, 60, seed=11, speed=0.6):
        r, rx, _ = _compiled(factory, row, x, u)
        v, g = extension.value_and_gradient(x)
        assert r[0] == pytest.approx(v, abs=1e-12)
        np.testing.assert_allclose(rx[0], g, rtol=0, atol=1e-12)


def test_the_compiled_plan_check_equals_the_python_one(iiwa):
    from svmpc.control.mpc_controller import MpcController

    scenario, robot = iiwa
    value = braking_value_function(scenario, robot)
    builder = ArmProblemBuilder.from_scenario(scenario, robot, backend="native")
    controller = MpcController(builder, ArmGoalTask(goal=scenario.task.goal), arm_settings(scenario), value)
    assert controller._checked_plan is not None
    x = initial_states(scenario, robot, value, 1)[0]
    for _ in range(5):
        control, record = controller.step(x)
        violation, cost, xs, us = controller._checked_plan(controller.solver, controller._all_scales)
        expected = controller._check_plan(np.array(controller.solver.xs), np.array(controller.solver.us))
        assert violation == pytest.approx(expected[0], abs=1e-12) and cost == pytest.approx(expected[1], rel=1e-12)
        np.testing.assert_array_equal(xs, np.array(controller.solver.xs))
        x = xs[1]


def test_threads_that_crocoddyl_ignores_are_logged_once(iiwa, caplog, monkeypatch):
    import svmpc.control.mpc_controller as mpc

    scenario, robot = iiwa
    monkeypatch.setattr(mpc, "_WARNED_THREADS", [])
    settings = arm_settings(scenario, threads=2)
    python = ArmProblemBuilder.from_scenario(scenario, robot, backend="python")
    with caplog.at_level(logging.WARNING):
        for _ in range(2):  # a Python model exists in this process: Crocoddyl keeps 1 thread
            controller = mpc.MpcController(python, ArmGoalTask(goal=scenario.task.goal), settings, None)
    assert controller.problem.nthreads == 1
    assert caplog.text.count("MpcSettings.threads = 2 has no effect") == 1


def test_an_arm_scenario_chooses_its_rows_in_its_mpc_table(tmp_path, monkeypatch):
    from svmpc.scenarios.arm_scenario import load_arm_scenario

    monkeypatch.delenv("SVMPC_NODE_BACKEND", raising=False)
    text = open("svmpc/config/scenarios/kuka.toml").read()
    for backend, compiled in (("python", False), ("native", True)):
        path = tmp_path / f"{backend}.toml"
        path.write_text(text + f'\n[mpc]\nnode_backend = "{backend}"\n')
        scenario = load_arm_scenario(path)
        assert scenario.node_backend == backend
        builder = ArmProblemBuilder.from_scenario(scenario)
        builder.build(ArmGoalTask(goal=scenario.task.goal), 3, 0.01, None)
        assert builder.compiled_rows is compiled
    path = tmp_path / "bad.toml"
    path.write_text(text + '\n[mpc]\nnode_backend = "gpu"\n')
    with pytest.raises(ConfigError, match="bad.toml.mpc.node_backend: expected one of .*got .gpu."):
        load_arm_scenario(path)


def test_a_diverged_iterate_fails_the_solve_instead_of_hanging(iiwa):
    scenario, robot = iiwa
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(arm_collision(scenario, robot))
    row = factory.value_row(state, robot.nq, braking_value_function(scenario, robot), 1.0)
    x = np.concatenate([np.zeros(robot.nq), np.full(robot.nq, 1e6)])  # rad/s: hours of braking
    with pytest.raises(ValueError, match="more than 100000 samples"):
        factory.module.evaluate_residual(row, x, np.zeros(robot.nq))
    from svmpc.errors import StateError

    with pytest.raises(StateError, match="more than 100000 samples"):  # the Python value refuses it alike
        braking_value_function(scenario, robot).value(x)
