"""Model error an arm scenario states: the witness search, the braking tube, the observer, the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from svmpc.config.model_error_bounds import ModelErrorBounds
from svmpc.control.torque_observer import TorqueObserver
from svmpc.errors import ConfigError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.model_error import acceleration_witness, certifiable_inertia
from svmpc.scenarios.arm_scenario import load_arm_scenario, parse_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.simulation.inertia_error import link_scales, scaled_links
from svmpc.config.toml_fields import read_toml

from derivative_checks import check_gradient
from shipped_files import REPO_ROOT

PANDA = REPO_ROOT / "examples" / "arms" / "panda_table.toml"


@pytest.fixture(scope="module")
def panda():  # type: ignore[no-untyped-def]
    scenario = load_arm_scenario(PANDA)
    return scenario, build_arm(scenario)


def _with_model_error(**table: object):  # type: ignore[no-untyped-def]
    data = dict(read_toml(PANDA))
    data["model_error"] = table
    return parse_arm_scenario(data, str(PANDA))


@pytest.mark.parametrize("table, words", [
    ({"inertia": -0.1}, "model_error.inertia"),
    ({"inertia": 0.7}, "below 0.5"),
    ({"damping": float("nan")}, "damping"),
    ({"observer": "yes"}, "true or false"),
    ({"mass": 0.1}, "mass"),
])
def test_bad_model_error_tables_are_refused(table, words) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=words):
        _with_model_error(**table)


def test_the_stated_bounds_enter_the_safety_hash(panda) -> None:  # type: ignore[no-untyped-def]
    scenario, _ = panda
    stated = _with_model_error(inertia=0.02, observer=True)
    assert stated.safety_hash() != scenario.safety_hash()
    assert stated.model_error == ModelErrorBounds(inertia=0.02, observer=True)
    assert "model_error" not in scenario.to_dict()  # a scenario without one keeps its hash and record


def test_a_witness_is_a_real_plant_whose_acceleration_leaves_the_spare(panda) -> None:  # type: ignore[no-untyped-def]
    """The search's witness, replayed on the scaled model: the error it reports is really there."""
    scenario, robot = panda
    lower, upper = np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper)
    witness = acceleration_witness(robot, ModelErrorBounds(inertia=0.1), lower, upper, scenario.braking_fraction,
                                   observer=False, samples=300, period=0.01)
    assert not witness.certified and witness.ratio > 1.0
    assert "more than" in witness.line()
    # a bigger error is found as often: the errors grow with the bound
    smaller = acceleration_witness(robot, ModelErrorBounds(inertia=0.05), lower, upper, scenario.braking_fraction,
                                   observer=False, samples=300, period=0.01)
    assert smaller.ratio < witness.ratio


def test_the_observer_leaves_less_error_and_certifies_more() -> None:  # type: ignore[no-untyped-def]
    """On the UR5 the observer certifies about twice the share the held torques do (2.1 against 1.1 % at
    2,000 samples); on the Panda the commands' jump at the wrist leaves it about even (1.1 against 1.0 %)."""
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "ur5_shelf.toml")
    robot = build_arm(scenario)
    lower, upper = np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper)
    held = certifiable_inertia(robot, lower, upper, scenario.braking_fraction, False, samples=100, steps=10,
                               period=0.01)
    observed = certifiable_inertia(robot, lower, upper, scenario.braking_fraction, True, samples=100, steps=10,
                                   period=0.01)
    assert 0.0 < held < observed < 0.1


def test_an_uncertifiable_statement_is_refused_with_the_witness(panda) -> None:  # type: ignore[no-untyped-def]
    scenario = _with_model_error(inertia=0.1, observer=True)
    with pytest.raises(ConfigError, match=r"cannot be certified.*certifies link inertias within"):
        BrakingValueFunction.from_scenario(scenario, build_arm(scenario))


def test_a_certified_statement_widens_the_braking_tube(panda) -> None:  # type: ignore[no-untyped-def]
    scenario, robot = panda
    stated = _with_model_error(inertia=0.01, observer=True)
    exact = BrakingValueFunction.from_scenario(scenario, robot)
    robust = BrakingValueFunction.from_scenario(stated, robot)
    assert robust.decel_error is not None and np.all(robust.decel_error > 0.0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.concatenate([np.array(scenario.initial_states.posture) + rng.uniform(-0.3, 0.3, robot.nq),
                            rng.uniform(-1.0, 1.0, robot.nq)])
        assert robust.value(x) <= exact.value(x) + 1e-12  # the tube only takes clearance away
        value, grad = robust.value_and_gradient(x)
        check_gradient(robust.value, grad, x, rtol=1e-4, atol=1e-6)


def test_the_tube_bounds_the_braking_path_of_a_slower_or_faster_deceleration(panda) -> None:  # type: ignore[no-untyped-def]
    """Braking at b - d or b + d ends within w = tube v^2 of braking at b (the tube's derivation)."""
    scenario, robot = panda
    value = BrakingValueFunction.from_scenario(_with_model_error(inertia=0.01, observer=True), robot)
    v = np.linspace(-2.0, 2.0, robot.nq)
    b, d = value.deceleration(v), value.decel_error
    stop = lambda rate: np.abs(v) ** 2 / (2.0 * rate)  # noqa: E731
    w = value.tube_gains(v) * v**2
    assert np.all(stop(b - d) - stop(b) <= w + 1e-12) and np.all(stop(b) - stop(b + d) <= w + 1e-12)


def test_link_scales_are_seeded_corners_and_scaled_links_scale_every_mass(panda) -> None:  # type: ignore[no-untyped-def]
    _, robot = panda
    assert set(link_scales(robot, 0.1, seed=0, trial=0)) == {1.1} and set(link_scales(robot, 0.1, 5, 1)) == {0.9}
    scales = link_scales(robot, 0.1, seed=0, trial=3)
    assert scales == link_scales(robot, 0.1, seed=0, trial=3) and set(scales) <= {0.9, 1.1}
    assert scales != link_scales(robot, 0.1, seed=0, trial=4) or scales != link_scales(robot, 0.1, seed=1, trial=3)
    model = scaled_links(robot.model, scales)
    for j, factor in enumerate(scales, start=1):
        assert model.inertias[j].mass == pytest.approx(factor * robot.model.inertias[j].mass)
    assert robot.model.inertias[1].mass != model.inertias[1].mass or scales[0] == 1.0  # a copy: the model stays


def test_the_observer_cancels_a_constant_torque_error(panda) -> None:  # type: ignore[no-untyped-def]
    """A plant that adds a constant torque the model lacks: after one period the observer has it."""
    scenario, robot = panda
    dt, substeps = scenario.task.time_step, scenario.task.plant_substeps
    observer = TorqueObserver(robot, dt, substeps)
    q, v = np.array(scenario.initial_states.posture), np.zeros(robot.nq)
    missing = np.linspace(-1.0, 1.0, robot.nq)  # N·m the plant loses
    hold = robot.zoh_torque(q, v, np.zeros(robot.nq), dt, substeps)
    for _ in range(3):
        applied = observer.command(hold)
        _, vs = robot.flow(q, v, applied - missing, dt, substeps)
        observer.observe(q, v, applied, vs[-1])
    np.testing.assert_allclose(observer.correction, missing, atol=1e-6)
    observer.reset()
    assert not np.any(observer.correction)


def _chatter(scenario, robot, damping: float, seed: int, periods: int = 30) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The largest |plant - model| acceleration per joint after the observer's first period, on a plant at a
    seeded link corner (+ ``damping``) whose commands jump between opposite corners of the box every period,
    as the MPC and its fallback did on the Panda in turn (the worst jump the certificate must absorb).  The
    model's acceleration is taken at the plant's state under the model's torque, at every substep."""
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    scales = 1.0 + scenario.model_error.inertia * rng.choice((-1.0, 1.0), size=robot.model.njoints - 1)
    model = scaled_links(robot.model, tuple(scales))
    data = model.createData()
    dt, substeps = scenario.task.time_step, scenario.task.plant_substeps
    observer = TorqueObserver(robot, dt, substeps)
    lower, upper = np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper)
    q = rng.uniform(0.7 * robot.q_lower + 0.3 * robot.q_upper, 0.3 * robot.q_lower + 0.7 * robot.q_upper)
    v = rng.uniform(-0.2, 0.2, robot.nq) * robot.v_max
    pattern = rng.choice((0.0, 1.0), size=robot.nq)
    worst = np.zeros(robot.nq)
    for k in range(periods):
        corner = np.where((pattern + k) % 2 == 0, upper, lower)  # every joint flips each period
        u = robot.inverse_dynamics(q, v, 0.8 * corner)  # the model's torque, held
        applied = observer.command(u)
        q0, v0 = q, v
        for _ in range(substeps):
            a_model = robot.forward_dynamics(q, v, u)
            a_plant = pin.aba(model, data, q, v, applied - damping * v)
            if k > 0:  # the observer has an estimate from the second period on
                worst = np.maximum(worst, np.abs(a_plant - a_model))
            v = v + (dt / substeps) * a_plant
            q = q + (dt / substeps) * v
        observer.observe(q0, v0, applied, v)
    return worst


@pytest.mark.parametrize("seed", range(4))
def test_a_certified_statement_bounds_the_plant_error_under_chattering(panda, seed) -> None:  # type: ignore[no-untyped-def]
    """The observer's certified error absorbs the worst jump of the commands: after its first period the
    plant's acceleration is within that error of the model's, so it stays in the box when the model's sits
    in the box shrunk by the error (the MPC's rows and tails)."""
    from svmpc.safety.model_error import certified_decel_error

    scenario, robot = panda
    stated = _with_model_error(inertia=0.01, observer=True)
    error = certified_decel_error(stated, robot)
    assert error is not None and np.all(error > 0.0)
    assert np.all(_chatter(stated, robot, 0.0, seed) <= error)


def test_unstated_damping_breaks_the_box_under_chattering_and_its_statement_is_refused(panda) -> None:  # type: ignore[no-untyped-def]
    """Damping the observer sees only a period late: a jump changes the speeds and so the friction torque.
    Before the search counted that drift it certified +/-2 % with 0.5 N·m·s/rad on the Panda, and a study
    on such plants left the box by 0.4-0.65 rad/s^2 while the MPC and its fallback alternated."""
    from svmpc.safety.model_error import certified_decel_error

    scenario, robot = panda
    stated = _with_model_error(inertia=0.01, observer=True)
    error = certified_decel_error(stated, robot)
    assert any(np.any(_chatter(stated, robot, 0.5, seed) > error) for seed in range(4))
    with pytest.raises(ConfigError, match="cannot be certified"):
        certified_decel_error(_with_model_error(inertia=0.02, damping=0.5, observer=True), robot)
