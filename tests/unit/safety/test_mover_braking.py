"""The braking certificate against a mover of bounded speed: below the static one, sound, its gradient."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.geometry.moving_obstacles import MoverObservations
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.mover_braking import MoverBrakingTerm, MovingBrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm


@pytest.fixture(scope="module")
def case():  # type: ignore[no-untyped-def]
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    observations = MoverObservations(scenario.movers)
    term = MoverBrakingTerm(braking, ArmMoverClearance(braking.collision.spheres, observations))
    return scenario, robot, braking, observations, term


def _place(observations: MoverObservations, position) -> None:  # type: ignore[no-untyped-def]
    observations.feeds[0].reset(position, 0.0)
    observations.version += 1


def _states(scenario, count: int, seed: int):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    posture = np.array(scenario.initial_states.posture)
    for _ in range(count):
        yield np.concatenate([posture + rng.uniform(-0.4, 0.4, posture.size), rng.uniform(-1.2, 1.2, posture.size)])


def test_value_against_a_mover_is_below_the_static_one(case) -> None:  # type: ignore[no-untyped-def]
    scenario, _, braking, observations, term = case
    value = MovingBrakingValueFunction(braking, term)
    near = far = 0
    for i, x in enumerate(_states(scenario, 12, seed=0)):
        _place(observations, [0.9 + 0.1 * (i % 4), 0.2, 0.9])
        static, moving = braking.value(x), value.value(x)
        assert moving <= static
        near += moving < static
        _place(observations, [20.0, 0.0, 0.9])
        far += value.value(x) == static
    assert near >= 6 and far == 12  # a person near lowers it; a person far away leaves V_b as it is


def test_nonnegative_value_keeps_the_braking_path_out_of_the_grown_set(case) -> None:  # type: ignore[no-untyped-def]
    """Sampled soundness: W(x; t0) >= 0 means every sphere clears the mover grown by v (t0 + t) at every
    time t of the braking path (checked on a grid 10x finer than the value's samples).  The person is put on
    a random ray where W is just above 0 (bisection), so the check is tight."""
    scenario, robot, braking, observations, term = case
    rng = np.random.default_rng(1)
    spheres = braking.collision.spheres
    radii = spheres.radii()
    tightest = np.inf
    for x in _states(scenario, 12, seed=2):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        t0 = float(rng.uniform(0.0, 0.15))
        near, far = 0.0, 6.0  # W < 0 with the person at the base, > 0 far away
        for _ in range(30):
            middle = 0.5 * (near + far)
            _place(observations, middle * direction + [0.0, 0.0, 0.9])
            near, far = (middle, far) if term.value(x, t0) < 0.0 else (near, middle)
        _place(observations, far * direction + [0.0, 0.0, 0.9])
        value = term.value(x, t0)
        assert 0.0 <= value < 1e-6
        stop = float(np.max(braking.stop_times(x[robot.nq:])))
        lowest = np.inf
        for t in np.linspace(0.0, stop, max(2, int(stop / 1e-3) + 2)):
            q = braking.braking_state(x, float(t))[: robot.nq]
            clearance = observations.distances(spheres.centers(q).T, t0 + t)[0] - radii
            lowest = min(lowest, float(clearance.min()))
        assert lowest >= value - 1e-12
        tightest = min(tightest, lowest)
    assert tightest < 0.02  # within the half-sample terms (8 mm here) of what the path attains


def test_gradient_matches_finite_differences(case) -> None:  # type: ignore[no-untyped-def]
    scenario, _, _, observations, term = case
    _place(observations, [0.8, 0.3, 0.9])
    for x in _states(scenario, 4, seed=4):
        value, grad = term.value_and_gradient(x, 0.15)
        e = 1e-6
        fd = np.array([(term.value(x + e * unit, 0.15) - term.value(x - e * unit, 0.15)) / (2 * e)
                       for unit in np.eye(x.size)])
        np.testing.assert_allclose(grad, fd, atol=1e-5)
