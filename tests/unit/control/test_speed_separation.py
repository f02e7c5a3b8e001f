"""ISO/TS 15066 speed and separation monitoring: S_p, the robot's stopping data, the protective stop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import arm_settings, make_arm_controller
from svmpc.control.speed_separation import (
    SeparationSettings, SpeedSeparationMonitor, protective_separation_distance, stopping_data)
from svmpc.control.step_record import ControlSource
from svmpc.errors import ConfigError
from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.geometry.moving_obstacles import MoverObservations
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm


def test_protective_separation_distance_by_hand() -> None:
    # S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r = 1.6 (0.1 + 0.3) + 0.5 0.1 + 0.2 + 0.1 + 0.05 + 0.02
    assert protective_separation_distance(1.6, 0.5, 0.1, 0.3, 0.2, 0.1, 0.05, 0.02) == pytest.approx(1.06, abs=1e-12)
    assert protective_separation_distance(1.6, 0.0, 0.0, 0.0, 0.0) == 0.0
    with pytest.raises(ConfigError, match="intrusion"):
        SeparationSettings(intrusion=-1.0)


@pytest.fixture(scope="module")
def case():  # type: ignore[no-untyped-def]
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    return scenario, robot, braking


def test_stopping_data_come_from_the_braking_model(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, braking = case
    n = robot.nq
    rest = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(n)])
    data = stopping_data(braking, rest)
    assert (data.time, data.distance, data.speed) == (0.0, 0.0, 0.0)
    moving = rest.copy()
    moving[n] = 1.0  # joint 1 at 1 rad/s: it brakes at 0.8 x 3 rad/s^2
    data = stopping_data(braking, moving)
    assert data.time == pytest.approx(1.0 / 2.4)
    spheres = braking.collision.spheres
    start, stop = spheres.centers(moving[:n]), spheres.centers(braking.braking_state(moving, data.time)[:n])
    chord = float(np.max(np.linalg.norm(stop - start, axis=1)))
    slack = float(np.max(0.5 * braking.sample_dt * spheres.reach_radii() @ np.abs(moving[n:])))
    assert chord <= data.distance <= chord + slack + 1e-9  # the farthest chord (joint 1 moves monotonically)
    _, jacobians = spheres.centers_and_jacobians(moving[:n])
    assert data.speed == pytest.approx(float(np.max(np.linalg.norm(jacobians @ moving[n:], axis=1))))


def test_monitor_stops_when_closer_than_s_p_and_resumes_when_clear(case) -> None:  # type: ignore[no-untyped-def]
    scenario, robot, braking = case
    n = robot.nq
    observations = MoverObservations(scenario.movers)
    inner = make_arm_controller(replace(scenario, movers=()), None, arm_settings(scenario), robot)
    clearance = ArmMoverClearance(braking.collision.spheres, observations)
    monitor = SpeedSeparationMonitor(inner, braking, clearance, scenario.task.time_step)
    x = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(n)])
    x[n] = 1.0
    far = [5.0, 0.0, 0.9]
    observations.reset(time=0.0)
    observations.feeds[0].reset(far, 0.0)
    monitor.step(x)
    assert not monitor.stopped and monitor.protective_stops == 0
    s_p = float(monitor.protective_distances(x)[0])
    assert s_p > 1.6 * (1.0 / 2.4)  # at least v_h T_s
    # put the person where the separation is just below S_p: a protective stop, braking
    hand = robot.ee_position(x[:n])
    direction = np.array([hand[0], hand[1], 0.0]) / np.hypot(hand[0], hand[1])
    near, away = 0.0, 6.0
    for _ in range(40):
        middle = 0.5 * (near + away)
        observations.feeds[0].reset(middle * direction + [0.0, 0.0, 0.9], 0.0)
        near, away = (middle, away) if monitor.separations(x)[0] < s_p - 0.01 else (near, middle)
    control, record = monitor.step(x)
    assert monitor.stopped and monitor.protective_stops == 1 and record.source is ControlSource.SAFE_CONTROL
    np.testing.assert_allclose(control, braking.safe_control(x))
    monitor.step(x)  # still within the latched S_p: stays stopped, no new stop counted
    assert monitor.stopped and monitor.protective_stops == 1 and monitor.stop_steps == 2
    observations.feeds[0].reset(far, 0.0)
    monitor.step(x)
    assert not monitor.stopped and monitor.protective_stops == 1
    assert monitor.fallback_count <= 2 and len(monitor.records) == 4
