"""The paper's metrics, on hand-made outcomes."""

import math

import numpy as np

from svmpc.simulation.metrics import higher_cost_share, percentiles_ms, success_rate


def test_success_rate_counts_trials_that_never_failed():
    assert success_rate([False, False, True, False]) == 0.75
    assert math.isnan(success_rate([]))


def test_higher_cost_share_only_counts_jointly_successful_trials():
    costs = [2.0, 1.0, 5.0, 3.0]
    failed = [False, False, True, False]
    reference = [1.0, 2.0, 1.0, 3.0]
    reference_failed = [False, False, False, True]
    share, count = higher_cost_share(costs, failed, reference, reference_failed)
    assert count == 2  # trials 0 and 1
    assert share == 0.5  # trial 0 is higher, trial 1 is lower


def test_equal_trajectories_are_not_higher_cost():
    share, count = higher_cost_share([1.0 + 1e-13], [False], [1.0], [False])
    assert (share, count) == (0.0, 1)


def test_percentiles_in_milliseconds():
    stats = percentiles_ms(np.array([0.001, 0.002, 0.003]))
    assert stats["median"] == 2.0 and stats["max"] == 3.0


def test_referee_verdict_counts_only_refereed_rollouts():
    from types import SimpleNamespace as Rollout

    from svmpc.simulation.metrics import referee_cell, referee_verdict

    rollouts = [Rollout(referee_min_margin=0.02, referee_failure_step=None),
                Rollout(referee_min_margin=-0.01, referee_failure_step=7),
                Rollout(referee_min_margin=None, referee_failure_step=None)]
    assert referee_verdict(rollouts) == (1, -0.01)
    assert referee_verdict(rollouts[2:]) == (None, None) and referee_verdict([]) == (None, None)
    assert referee_cell(1, -0.01) == "1 / -0.0100" and referee_cell(None, None) == "-"
