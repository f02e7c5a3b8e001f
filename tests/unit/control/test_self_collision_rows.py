"""The MPC's self-collision rows (``c_self``): Python and compiled twins, and a plan that folds into itself is
rejected by the plan check; without ``[collision] self`` the nodes are the ones they were."""

from __future__ import annotations

from dataclasses import replace

import crocoddyl
import numpy as np
import pytest

from svmpc.control import native_build
from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.arm_problem import ArmGoalTask, ArmProblemBuilder
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.self_collision_rows import SelfCollisionResidual
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm

from shipped_files import REPO_ROOT

try:
    native_build.arm_rows_module()
    NATIVE, WHY = True, ""
except native_build.NativeBuildError as exc:
    NATIVE, WHY = False, str(exc)
needs_native = pytest.mark.skipif(not NATIVE, reason=f"compiled arm rows not buildable here: {WHY}")
BACKENDS = ["python", pytest.param("native", marks=needs_native)]


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_self.toml")
    return scenario, build_arm(scenario)


def _folded_rest_state(scenario, robot):
    """A state at rest whose spheres overlap (a self pair < -2 cm) but clear the table, gravity held within
    the torque limits: every row but the self rows is satisfied by holding it."""
    collision = arm_collision(scenario, robot)
    rng = np.random.default_rng(5)
    for q in rng.uniform(robot.q_lower + 0.05, robot.q_upper - 0.05, size=(2000, robot.nq)):
        if collision.self_collision.min_distance(q) < -0.02 and collision.pair_distances(q).min() > 0.05:
            tau = robot.inverse_dynamics(q, np.zeros(robot.nq), np.zeros(robot.nq))
            if np.all(np.abs(tau) < 0.9 * robot.torque_limits):
                return np.concatenate([q, np.zeros(robot.nq)]), tau
    raise AssertionError("no folded rest state found")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_plan_through_a_self_overlap_is_rejected(panda, backend, monkeypatch):
    monkeypatch.setenv("SVMPC_NODE_BACKEND", backend)
    scenario, robot = panda
    x, tau = _folded_rest_state(scenario, robot)
    depth = arm_collision(scenario, robot).self_collision.min_distance(x[: robot.nq])
    settings = arm_settings(scenario)
    h = settings.horizon
    xs, us = np.tile(x, (h + 1, 1)), np.tile(tau, (h, 1))  # holding still: no dynamics gap
    checked = make_arm_controller(scenario, None, settings, robot)
    unchecked = make_arm_controller(replace(scenario, self_collision=False), None, settings, robot)
    assert checked.builder.compiled_rows == (backend == "native")
    violation, _ = checked._check_plan(xs, us)
    assert violation == pytest.approx(0.01 - depth, abs=1e-9)  # the margin less the (negative) distance
    assert violation > settings.constraint_tolerance  # so the controller does not apply it
    assert unchecked._check_plan(xs, us)[0] < 1e-9
    names = list(checked.models.running[1].differential.constraints.constraints.todict())
    assert names == sorted(names) and "c_self" in names
    assert "c_self" not in unchecked.models.running[1].differential.constraints.constraints.todict()


@needs_native
@pytest.mark.parametrize("rows", [1, 4, 500])
def test_compiled_self_rows_equal_the_python_rows(panda, rows):
    from svmpc.control.native_arm_rows import ArmRowFactory

    scenario, robot = panda
    collision = arm_collision(scenario, robot)
    state = crocoddyl.StateMultibody(robot.model)
    factory = ArmRowFactory(collision)
    compiled = factory.self_collision(state, robot.nq, rows, 10.0)
    python = SelfCollisionResidual(state, robot.nq, collision.self_collision, 10.0, rows)
    assert compiled.nr == python.nr == min(rows, collision.self_collision.pair_count)
    rng = np.random.default_rng(rows)
    overlapping = 0
    for q in rng.uniform(robot.q_lower, robot.q_upper, size=(40, robot.nq)):
        x, u = np.concatenate([q, rng.normal(size=robot.nq)]), np.zeros(robot.nq)
        r, rx, _ = factory.module.evaluate_residual(compiled, x, u)
        data = python.createData(crocoddyl.DataCollectorMultibody(robot.model.createData()))
        python.calc(data, x)
        python.calcDiff(data, x)
        np.testing.assert_allclose(np.atleast_1d(r), np.atleast_1d(data.r), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.reshape(rx, (python.nr, -1)), np.reshape(data.Rx, (python.nr, -1)),
                                   rtol=0, atol=1e-12)
        overlapping += int(np.min(r) < 0.0)
    assert overlapping > 0


@needs_native
def test_first_steps_agree_on_both_backends(panda, monkeypatch):
    scenario, robot = panda
    value = braking_value_function(scenario, robot)
    x0 = np.concatenate([np.array(scenario.initial_states.posture), np.array(scenario.initial_states.velocity)])
    controls = []
    for backend in ("python", "native"):
        monkeypatch.setenv("SVMPC_NODE_BACKEND", backend)
        controller = make_arm_controller(scenario, value, arm_settings(scenario), robot)
        x = x0.copy()
        applied = []
        for _ in range(3):
            u, _record = controller.step(x)
            applied.append(u)
            x = robot.step(x, u, scenario.task.time_step, scenario.task.plant_substeps)
        controls.append(np.array(applied))
    np.testing.assert_allclose(controls[1], controls[0], rtol=0, atol=1e-6)


def test_nodes_without_self_collision_have_no_self_rows(panda):
    scenario, robot = panda
    plain = replace(scenario, self_collision=False)
    builder = ArmProblemBuilder.from_scenario(plain, robot, backend="python")
    models = builder.build(ArmGoalTask(goal=plain.task.goal), 4, 0.01,
                           TerminalValueRow(braking_value_function(plain, robot), 0.01, 100.0))
    for model in models.running[1:]:
        assert list(model.differential.constraints.constraints.todict()) == [
            "a_acceleration", "b_torque", "c_collision", "d_limits"]
