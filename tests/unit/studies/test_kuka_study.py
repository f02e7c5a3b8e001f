"""Smoke run of the arm study and the controllers' basic behaviour."""

from __future__ import annotations

import json

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.studies.arm_study import run_study, write_outputs
from svmpc.studies.arm_values import make_value_function
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped


def test_study_smoke(tmp_path) -> None:
    result = run_study(trials=1, value="braking", steps=15)
    assert set(result.summaries) == {"baseline", "sv-mpc-braking"}
    x0 = result.initial_states[0]
    assert x0.shape == (12,) and x0[6] > 0.5  # A1 starts moving fast
    assert result.braking_torque_margin_min >= 0.0
    paths = write_outputs(result, tmp_path)
    assert all(p.exists() for p in paths)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summaries"]["sv-mpc-braking"]["trials"] == 1
    sv = result.trials["sv-mpc-braking"][0]
    assert sv.success and len(sv.ee_path) == 16


def test_value_none_runs_baseline_only() -> None:
    result = run_study(trials=1, value="none", steps=3)
    assert list(result.summaries) == ["baseline"]


def test_unknown_value_is_one_line_error() -> None:
    kuka = load_shipped("kuka-paper")
    with pytest.raises(ConfigError, match="unknown value function 'no-such-value'"):
        make_value_function("no-such-value", kuka, build_arm(kuka))


@pytest.mark.slow
def test_sv_mpc_never_fails_on_default_states() -> None:
    result = run_study(value="braking")
    assert result.summaries["sv-mpc-braking"].successes == result.summaries["sv-mpc-braking"].trials
    assert np.isfinite(result.summaries["baseline"].mean_cost)
