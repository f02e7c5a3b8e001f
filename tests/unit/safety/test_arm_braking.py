"""The braking safe set for any arm and sphere set: sound by simulation, its gradient, its soundness margin."""

from __future__ import annotations


import numpy as np
import pytest

from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_trial import ArmPlant

from derivative_checks import check_gradient
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT


@pytest.fixture(scope="module", params=["panda_table", "ur5_shelf"])
def case(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    scenario = load_arm_scenario(ROOT / "examples" / "arms" / f"{request.param}.toml")
    robot = build_arm(scenario)
    return scenario, robot, BrakingValueFunction.from_scenario(scenario, robot)


def _sample_safe(scenario, robot, value, count: int, seed: int) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    init = scenario.initial_states
    out = []
    for _ in range(200 * count):
        q = np.array(init.posture) + rng.uniform(-0.4, 0.4, robot.nq)
        v = rng.uniform(-0.8, 0.8, robot.nq)
        x = np.concatenate([q, v])
        if value.value(x) >= 0.0:
            out.append(x)
            if len(out) == count:
                break
    return out


def test_braking_brakes_at_the_share_of_the_box(case) -> None:  # type: ignore[no-untyped-def]
    scenario, _, value = case
    np.testing.assert_allclose(value.a_hi, scenario.braking_fraction * np.array(scenario.acceleration_upper))


def test_braking_set_is_safe_under_the_braking_policy(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, value = case
    plant = ArmPlant(scenario, robot).closed_loop_plant()
    states = _sample_safe(scenario, robot, value, 4, seed=3)
    assert len(states) == 4
    for x0 in states:
        assert value.torque_margin(x0) >= 0.0
        x = x0
        for _ in range(80):
            x = plant.step(x, value.safe_control(x))
            assert plant.failure_margin(x) >= 0.0
        assert np.max(np.abs(x[robot.nq:])) < 1e-2  # at rest


def test_gradient_matches_finite_differences(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, value = case
    x = _sample_safe(scenario, robot, value, 1, seed=5)[0]
    v0, g = value.value_and_gradient(x)
    check_gradient(value.value, g, x, rtol=1e-7, atol=1e-5, step=1e-6)
