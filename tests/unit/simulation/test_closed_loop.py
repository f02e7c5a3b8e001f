"""The closed loop on a toy plant: a start in the failure set, and the referee's verdict beside the samples'."""

import numpy as np

from svmpc.simulation.closed_loop import Plant, run_closed_loop


class _Push:
    """Always the same control; records nothing."""

    records: list = []

    def reset(self) -> None:
        self.records = []

    def step(self, state):
        return np.array([1.0]), None


def _plant(refereed: bool) -> Plant:
    step = lambda x, u: x + 0.1 * u  # noqa: E731
    margin = lambda x: float(x[0])  # noqa: E731  failure set: x < 0
    judged = (lambda x, u: (step(x, u), min(float(x[0]), float(step(x, u)[0])) - 0.05)) if refereed else None
    return Plant(step=step, failure_margin=margin, refereed_step=judged, referee="toy")


def test_a_start_in_the_failure_set_fails_at_step_0_and_runs_no_step():
    result = run_closed_loop(_Push(), _plant(True), np.array([-0.5]), 10, stop_on_failure=True)
    assert result.failed and result.failure_step == 0 and result.referee_failure_step == 0
    assert result.states.shape == (1, 1) and result.controls.shape[0] == 0


def test_the_referee_sees_between_the_samples():
    result = run_closed_loop(_Push(), _plant(True), np.array([0.01]), 3)
    assert not result.failed and result.min_margin == 0.01  # the samples stay out
    assert result.referee_failed and result.referee_failure_step == 1 and result.referee_min_margin < 0.0
    plain = run_closed_loop(_Push(), _plant(False), np.array([0.01]), 3)
    assert plain.referee_failed is None and plain.referee_min_margin is None
