"""The fallback's tail guard (MpcSettings.tail_guard): the last plan's tail is applied only while V at the
actual state is at least the terminal level; below it the safe policy takes over for good."""

from __future__ import annotations

import numpy as np

from svmpc.control.arm_controllers import arm_settings
from svmpc.control.fallback import FeasiblePlanFallback
from svmpc.control.settings import MpcSettings
from svmpc.control.step_record import ControlSource
from svmpc.scenarios.shipped import load_shipped


class _Value:
    """V(x) = x[0]; its safe policy returns -1."""

    state_dim = 1

    def value(self, x: np.ndarray) -> float:
        return float(x[0])

    def safe_control(self, x: np.ndarray) -> np.ndarray:
        return np.array([-1.0])


def _fallback() -> FeasiblePlanFallback:
    fallback = FeasiblePlanFallback(_Value())  # type: ignore[arg-type]
    fallback.accept(np.array([[0.0], [1.0], [2.0], [3.0]]))
    return fallback


def test_the_tail_runs_while_the_state_keeps_the_level_then_the_safe_policy():
    fallback = _fallback()
    control, source = fallback.next_control(np.array([0.5]), guard_level=0.1)
    assert source is ControlSource.PLAN_TAIL and control[0] == 1.0
    control, source = fallback.next_control(np.array([0.05]), guard_level=0.1)  # drifted below the level
    assert source is ControlSource.SAFE_CONTROL and control[0] == -1.0
    _, source = fallback.next_control(np.array([0.5]), guard_level=0.1)  # the dropped tail does not come back
    assert source is ControlSource.SAFE_CONTROL and fallback.tail_left == 0


def test_without_a_level_the_tail_runs_out_first():
    fallback = _fallback()
    sources = [fallback.next_control(np.array([-5.0]))[1] for _ in range(4)]
    assert sources == [ControlSource.PLAN_TAIL] * 3 + [ControlSource.SAFE_CONTROL]


def test_the_guard_is_on_for_arms_and_off_for_planar_systems():
    assert arm_settings(load_shipped("kuka")).tail_guard
    assert not MpcSettings().tail_guard
