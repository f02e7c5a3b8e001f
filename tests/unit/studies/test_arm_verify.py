"""``svmpc verify`` / ``svmpc value --scenario ARMFILE``: the braking set checked on the plant (issue 30)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from svmpc.control.arm_controllers import braking_value_function
from svmpc.safety.scenario_approach import required_samples
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_braking_check import brake_on_plant, certify_braking_level, draw_level_states, sampling_box
from shipped_files import REPO_ROOT, iiwa_point_file

ROOT = REPO_ROOT
ARM = str(iiwa_point_file())  # the fastest arm: one point among one cylinder
LOOSE = ["--eps", "0.3", "--beta", "0.1"]  # N = 23


@pytest.fixture(scope="module")
def iiwa():
    scenario = load_arm_scenario(ARM)
    robot = build_arm(scenario)
    return scenario, robot, braking_value_function(scenario, robot)


class ClaimsButCoasts:
    """A value double wrong on purpose: V_b's values (so states are drawn as usual), but no torque at all."""

    def __init__(self, value, control=None):
        self.value = value.value
        self._control = control or (lambda x: np.zeros(len(x) // 2))

    def safe_control(self, x):
        return self._control(x)


def test_verify_certifies_a_level_and_writes_the_record(tmp_path, svmpc_main):
    status, out, err = svmpc_main(["verify", "--scenario", ARM, *LOOSE, "--levels", "0,0.01", "--out", "v"], tmp_path)
    assert status == 0, err
    record = json.loads((tmp_path / "v" / "verification.json").read_text())
    n = required_samples(0.3, 0.1)
    assert record["samples_per_level"] == n and record["settings"]["levels"] == [0.0, 0.01]
    tried = record["levels_tried"]
    assert record["certified_level"] == tried[-1]["level"] and tried[-1]["failures"] == 0
    assert all(level["failures"] > 0 for level in tried[:-1])
    assert 0.0 < record["eps_achieved"] <= 0.3 and record["confidence"] == pytest.approx(0.9)
    assert "not the URDF's meshes" in record["covers"] and "not between substeps" in record["covers"]
    assert all(level["torque_saturated"] <= n for level in tried)
    assert f"of {n} states failed under the braking policy" in out and "certified level delta" in out


def test_verify_without_a_certified_level_writes_the_record_and_exits_2(tmp_path, svmpc_main):
    status, _, err = svmpc_main(["verify", "--scenario", ARM, *LOOSE, "--levels", "5", "--out", "v"], tmp_path)
    assert status == 2 and err.startswith("svmpc: error: no level of the braking set certified")
    assert len(err.strip().splitlines()) == 1
    record = json.loads((tmp_path / "v" / "verification.json").read_text())
    assert record["certified_level"] is None and "V_b >= 5" in record["levels_tried"][0]["refused"]


def test_value_reports_the_braking_set(tmp_path, svmpc_main):
    status, out, err = svmpc_main(["value", "--scenario", ARM, "--samples", "30", "--out", "r"], tmp_path)
    assert status == 0, err
    report = json.loads((tmp_path / "r" / "value_report.json").read_text())
    assert report["samples"] == 30 and 0 <= report["inside"] <= 30
    assert report["share_inside"] == pytest.approx(report["inside"] / 30)
    assert report["box_longest_braking_time_s"] > 0.0 and "no grid" in report["note"]
    assert "in the braking set" in out and "smallest torque margin" in out


def test_value_reports_the_model_error_search_both_ways(tmp_path, svmpc_main):
    status, out, err = svmpc_main(["value", "--scenario", ARM, "--samples", "10", "--model-error", "0.1",
                                   "--out", "r"], tmp_path)
    assert status == 0, err
    searches = json.loads((tmp_path / "r" / "value_report.json").read_text())["model_error"]["searches"]
    assert [s["observer"] for s in searches] == [False, True]
    assert all(not s["certified"] and 0.0 < s["largest_certifiable_inertia"] < 0.1 for s in searches)
    assert "with the torque observer" in out and "certifiable: link inertias within" in out


@pytest.mark.parametrize("args, words", [
    (["verify", "--levels", "a,b"], "--levels"),
    (["verify", "--levels", "-1"], "--levels"),
    (["verify", "--levels", "0,nan"], "--levels"),
    (["verify", "--eps", "0"], "eps"),
    (["verify", "--eps", "1.5"], "eps"),
    (["verify", "--beta", "nan"], "beta"),
    (["verify", "--eps", "1e-9"], "rollouts a level"),
    (["verify", "--seed", "-1"], "--seed"),
    (["value", "--samples", "0"], "--samples"),
    (["value", "--samples", "100000000"], "--samples"),
])
def test_bad_options_are_one_line_before_any_work(tmp_path, svmpc_main, args, words):
    status, out, err = svmpc_main([args[0], "--scenario", ARM, *args[1:], "--out", "o"], tmp_path)
    assert status == 2 and err.startswith("svmpc: error:") and words in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists() and "level" not in out


def test_a_policy_that_does_not_brake_is_counted_as_failing(iiwa):
    scenario, robot, value = iiwa
    check = certify_braking_level(scenario, robot, ClaimsButCoasts(value), eps=0.9, beta=0.5, levels=(0.0,),
                                  log=lambda _line: None)
    level = check.levels[0]
    assert check.certified_level is None and level.samples == required_samples(0.9, 0.5)
    assert level.failures == level.samples and level.not_at_rest + level.diverged + level.collisions > 0
    honest = certify_braking_level(scenario, robot, value, eps=0.9, beta=0.5, levels=(0.0,), log=lambda _line: None)
    assert honest.levels[0].failures < level.failures  # the same states, braked: the count is the policy's


def test_diverging_and_saturating_policies_are_caught(iiwa):
    scenario, robot, value = iiwa
    (x,), _ = draw_level_states(value, sampling_box(scenario), 1, 0.0, np.random.default_rng(0))
    nan = brake_on_plant(scenario, robot, ClaimsButCoasts(value, lambda s: np.full(len(s) // 2, np.nan)), x)
    assert nan.failed and not nan.finite and nan.steps == 0
    huge = brake_on_plant(scenario, robot, ClaimsButCoasts(value, lambda s: 1e3 * value.safe_control(s)), x)
    assert huge.saturated
    braked = brake_on_plant(scenario, robot, value, x)
    assert braked.stopped and braked.finite and not braked.failed and not braked.saturated
