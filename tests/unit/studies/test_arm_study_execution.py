"""The arm study on the shared executor: an interrupted study resumed equals an uninterrupted one (in this
process; on 2 local workers and on a Ray cluster: slow), a record of another scenario is refused in one line
(exit 2) and left as it was, and a recorded trial that is not its job's is refused."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.execution import LocalExecutor, RecordSettings
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.studies.arm_study import run_study, write_outputs
from svmpc.studies.arm_trial import PlantError
from interrupted_executor import InterruptedExecutor

ARMS = REPO_ROOT / "examples" / "arms"
TIMINGS = ("solve_time_median_ms", "solve_time_p95_ms")
STUDY = {"trials": 2, "steps": 3, "friction": PlantError(0.5, 0.2), "log": lambda _: None}


def _results(result, folder: Path) -> dict:
    """results.json of ``result`` without the measured solve times."""
    write_outputs(result, folder)
    data = json.loads((folder / "results.json").read_text())
    for summary in data["summaries"].values():
        for key in TIMINGS:
            summary.pop(key)
    return data


@pytest.fixture(scope="module")
def ur5():
    return load_arm_scenario(ARMS / "ur5_shelf.toml")


@pytest.fixture(scope="module")
def whole(ur5, tmp_path_factory):
    """The uninterrupted study in this process: its result and its results.json (timings aside)."""
    result = run_study(ur5, **STUDY)
    return result, _results(result, tmp_path_factory.mktemp("whole"))


def _interrupted_then_resumed(ur5, record: Path, count: int, executor) -> tuple[object, list[str]]:
    """The study interrupted after ``count`` trials, then resumed on ``executor``: its result and log."""
    with pytest.raises(KeyboardInterrupt):
        run_study(ur5, executor=InterruptedExecutor(count), record=RecordSettings(record), **STUDY)
    assert len(record.read_text().splitlines()) == 1 + count  # the header and the finished trials
    notes: list[str] = []
    resumed = run_study(ur5, executor=executor, record=RecordSettings(record, resume=True),
                        **{**STUDY, "log": notes.append})
    assert f"{count} of 4 arm trials already done ({record.name}): skipped" in notes
    assert len(record.read_text().splitlines()) == 1 + 4
    return resumed, notes


def _same_trials(first, second) -> None:
    """Every field of every trial equal (the per-step paths included), the measured solve times aside."""
    assert list(first.trials) == list(second.trials)
    for method, trials in first.trials.items():
        assert [replace(t, solve_times=()) for t in second.trials[method]] == \
            [replace(t, solve_times=()) for t in trials]


def test_an_interrupted_arm_study_resumed_equals_the_uninterrupted_one(ur5, whole, tmp_path):
    resumed, _ = _interrupted_then_resumed(ur5, tmp_path / "jobs.jsonl", 3, LocalExecutor(1))
    assert _results(resumed, tmp_path / "out") == whole[1]
    _same_trials(whole[0], resumed)


def test_a_recorded_trial_that_is_not_its_jobs_is_refused(ur5, whole):
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_trial_batch import ArmTrialCheck

    result = whole[0]
    check = ArmTrialCheck(build_arm(result.scenario), result.scenario.task.steps, False)
    trial = result.trials["baseline"][1]
    job = ("baseline", 1, result.initial_states[1])
    check(job, trial)
    for bad, why in [(replace(trial, trial=0), "trial"), (replace(trial, method="sv-mpc-braking"), "method"),
                     (replace(trial, closest_distances=trial.closest_distances[:-1]), "closest_distances"),
                     (replace(trial, solve_times=trial.solve_times + (0.1,)), "solve_times"),
                     (replace(trial, joint_path=((0.0,),)), "joint_path"), (trial.cost, "float")]:
        with pytest.raises(ValueError, match=why):
            check(job, bad)
    with pytest.raises(ValueError, match="initial state"):  # another trial's result under this job
        check(("baseline", 1, result.initial_states[0]), trial)


def test_a_record_of_another_scenario_is_refused_in_one_line_and_kept(tmp_path, svmpc_main):
    common = ["--trials", "1", "--steps", "2", "--out", "out"]
    status, _, err = svmpc_main(["study", "--scenario", str(ARMS / "ur5_shelf.toml"), *common], tmp_path)
    assert status == 0, err
    record = tmp_path / "out" / "jobs.jsonl"
    before = record.read_bytes()
    assert len(before.splitlines()) == 1 + 2
    status, _, err = svmpc_main(["study", "--scenario", str(ARMS / "panda_table.toml"), *common, "--resume"],
                                tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "records another run" in lines[0], lines
    assert record.read_bytes() == before
    status, out, err = svmpc_main(["study", "--scenario", str(ARMS / "ur5_shelf.toml"), *common, "--resume"],
                                  tmp_path)
    assert status == 0 and "2 of 2 arm trials already done (jobs.jsonl): skipped" in out + err, err


def test_a_malformed_cluster_address_is_one_line(tmp_path, svmpc_main):
    status, _, err = svmpc_main(["study", "--scenario", str(ARMS / "ur5_shelf.toml"), "--cluster", "no-port",
                                 "--out", "out"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "--cluster" in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_an_arm_study_resumed_on_two_local_workers_or_on_ray_equals_the_uninterrupted_one(ur5, whole, tmp_path):
    resumed, _ = _interrupted_then_resumed(ur5, tmp_path / "local.jsonl", 1, LocalExecutor(2))  # 3 on 2 workers
    assert _results(resumed, tmp_path / "local") == whole[1]
    _same_trials(whole[0], resumed)
    ray = pytest.importorskip("ray")
    from svmpc.execution.ray_executor import RayExecutor

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=256 * 2**20)
    try:
        on_cluster = run_study(ur5, executor=RayExecutor(workers=2, log=lambda _: None), **STUDY)
        assert _results(on_cluster, tmp_path / "ray") == whole[1]
        resumed, _ = _interrupted_then_resumed(ur5, tmp_path / "ray.jsonl", 2, RayExecutor(workers=2, log=lambda _: None))
        assert _results(resumed, tmp_path / "ray-resumed") == whole[1]
        _same_trials(whole[0], resumed)
        assert np.array_equal(resumed.initial_states, whole[0].initial_states)
    finally:
        ray.shutdown()


@pytest.mark.parametrize("setting", ["arrival_radius = 0.08", "arrival_speed = 0.1", 'route = "none"'])
def test_a_record_with_other_arrival_settings_is_refused_in_one_line(setting, tmp_path, svmpc_main):
    """The task's arrival radius, arrival speed and route are in the record's fingerprint."""
    text = (ARMS / "ur5_shelf.toml").read_text()
    assert "\n[task]\n" in text
    (tmp_path / "other.toml").write_text(text.replace("\n[task]\n", f"\n[task]\n{setting}\n"))
    common = ["--trials", "1", "--steps", "2", "--out", "out", "--referee", "none"]
    status, _, err = svmpc_main(["study", "--scenario", str(ARMS / "ur5_shelf.toml"), *common], tmp_path)
    assert status == 0, err
    record = tmp_path / "out" / "jobs.jsonl"
    before = record.read_bytes()
    status, _, err = svmpc_main(["study", "--scenario", "other.toml", *common, "--resume"], tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "records another run" in lines[0], lines
    assert record.read_bytes() == before


@pytest.mark.parametrize("option", [["--route", "sideways"], ["--horizon", "1"]])
def test_a_bad_route_or_horizon_is_one_line(option, tmp_path, svmpc_main):
    status, _, err = svmpc_main(["study", "--scenario", str(ARMS / "ur5_shelf.toml"), *option, "--out", "out"],
                                tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and option[0] in lines[0], lines
    assert not (tmp_path / "out").exists()
