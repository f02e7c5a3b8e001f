"""The execution layer without a cluster: result codec, job record, local executor, option parsing."""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from svmpc.errors import ArtifactError, ConfigError, ExecutionError
from svmpc.execution import JobBatch, JobRecord, LocalExecutor, StagedFile, executor_for, parse_cluster
from svmpc.execution.result_codec import decode_result, encode_result


# ---------------------------------------------------------------- a toy batch (module level: pickled by name)
@dataclasses.dataclass(frozen=True)
class SquareWorkload:
    offset: float

    def build(self) -> dict:
        return {"offset": self.offset, "calls": 0}


def square_job(context: dict, job: int) -> float:
    context["calls"] += 1
    return float(job) ** 2 + context["offset"]


def _outcome(trial: int, times: np.ndarray):
    from svmpc.studies.compare_study import CompareOutcome  # here: spawned workers import this module

    return CompareOutcome(trial=trial, controller="sv-mpc", level=0.5, failed=False, min_margin=np.float64(0.1) / 3,
                          cost=float("inf") if trial else 1.0 / 3, time_to_goal=None, interventions=np.int64(2),
                          safe_policy_steps=0, fallbacks=1, smoothness=float("nan"), solve_times=times)


def test_codec_round_trips_outcomes_bit_for_bit():
    times = np.random.default_rng(0).random(7)
    for trial in (0, 1):
        original = _outcome(trial, times)
        line = json.dumps(encode_result(original), allow_nan=False)
        decoded = decode_result(json.loads(line))
        assert type(decoded) is type(original)
        assert decoded.solve_times.tobytes() == times.tobytes() and decoded.solve_times.dtype == times.dtype
        assert decoded.min_margin == original.min_margin and type(decoded.min_margin) is np.float64
        assert np.isnan(decoded.smoothness) and decoded.cost == original.cost
        assert type(decoded.interventions) is np.int64


@settings(max_examples=60, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda inner: st.lists(inner, max_size=3) | st.tuples(inner, inner)
                    | st.dictionaries(st.text(alphabet="abc", max_size=3), inner, max_size=3), max_leaves=10))
def test_codec_round_trips_sampled_values(value):
    decoded = decode_result(json.loads(json.dumps(encode_result(value), allow_nan=False)))
    assert repr(decoded) == repr(value)  # repr: nan == nan, and tuples stay tuples


@pytest.mark.parametrize("data", [
    {"__dataclass__": "os:PathLike", "fields": {}},
    {"__dataclass__": "svmpc.execution.job_record:JobRecord", "fields": {}},
    {"__enum__": "builtins:int", "value": 1},
    {"__ndarray__": "|O", "shape": [1], "data": ""},
    {"__ndarray__": "<f8", "shape": [3], "data": "AAAA"},
    {"__unknown__": 1},
])
def test_codec_refuses_what_it_would_not_write(data):
    with pytest.raises(ArtifactError):
        decode_result(data)


def test_record_resumes_drops_a_torn_line_and_refuses_another_run(tmp_path):
    path = tmp_path / "jobs.jsonl"
    record = JobRecord(path, "run-a", 4)
    record.append(2, _outcome(2, np.arange(3.0)))
    record.append(0, {"x": (1, 2.5)})
    with open(path, "a") as handle:
        handle.write('{"index": 3, "result": {"__tup')  # killed while writing
    record.close()  # the run ended (a process that dies releases its record the same way)
    resumed = JobRecord(path, "run-a", 4, resume=True).finished(4)
    assert sorted(resumed) == [0, 2] and resumed[0] == {"x": (1, 2.5)}
    assert path.read_text().endswith("\n") and path.read_text().count("\n") == 3  # header + 2 lines
    with pytest.raises(ArtifactError, match="another run"):
        JobRecord(path, "run-b", 4, resume=True)
    assert JobRecord(path, "run-a", 4, resume=False).finished(4) == {}  # without --resume: a fresh record


@pytest.mark.parametrize("workers", [1, 2])
def test_local_executor_returns_job_order_and_skips_recorded_jobs(tmp_path, workers):
    jobs = [3, 1, 4, 1, 5, 9, 2, 6]
    batch = JobBatch(square_job, SquareWorkload(0.5), "squares")
    expected = [j * j + 0.5 for j in jobs]
    assert LocalExecutor(workers).run(batch, jobs, progress=False) == expected
    record = JobRecord(tmp_path / "jobs.jsonl", "squares", len(jobs))
    record.append(1, -1.0)  # a "finished" job: the executor must take it from the record, not rerun it
    context = {"offset": 0.5, "calls": 0}
    here = JobBatch(square_job, SquareWorkload(0.5), "squares", local_context=context)
    done = LocalExecutor(1).run(here, jobs, progress=False, record=record)
    assert done == expected[:1] + [-1.0] + expected[2:] and context["calls"] == len(jobs) - 1
    assert sorted(JobRecord(tmp_path / "jobs.jsonl", "squares", len(jobs), resume=True).finished(len(jobs))) \
        == list(range(len(jobs)))


def test_staged_file_checks_its_content(tmp_path):
    source = tmp_path / "v.npz"
    source.write_bytes(b"PK\x03\x04 payload")
    staged = StagedFile.read(source)
    with staged.local_copy() as copy:
        assert copy.read_bytes() == source.read_bytes() and copy.suffix == ".npz"
    assert not copy.exists()
    with pytest.raises(ArtifactError):
        with dataclasses.replace(staged, content=b"other").local_copy():
            pass


@pytest.mark.parametrize("text", ["auto", "127.0.0.1:6379", "head-node.lab:10001", "ray://10.0.0.2:10001",
                                  "[::1]:6379"])
def test_cluster_addresses(text):
    assert parse_cluster(text) == text


@pytest.mark.parametrize("text", ["", "Auto", "localhost", "host:0", "host:70000", "http://h:1", "h:1/x", "a b:1",
                                  "-h:1", "x" * 300 + ":1"])
def test_bad_cluster_values_are_one_line(text):
    with pytest.raises(ConfigError) as error:
        parse_cluster(text)
    assert "\n" not in str(error.value) and "--cluster" in str(error.value)


def test_a_cluster_without_ray_installed_is_one_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ExecutionError, match=r"svmpc\[cluster\]"):
        executor_for("auto", 2)
    assert isinstance(executor_for(None, 2), LocalExecutor)


def test_run_batch_picks_the_executor_keeps_the_record_and_times_the_run(tmp_path):
    from svmpc.execution import RecordSettings
    from svmpc.execution.batch_run import pick_executor, run_batch

    jobs = [3, 1, 4]
    context = {"offset": 0.0, "calls": 0}
    batch = JobBatch(square_job, SquareWorkload(0.0), "squares", local_context=context)
    notes: list[str] = []
    assert pick_executor(None, 8, 2).workers == 2 and pick_executor(None, 0, 5).workers == 1
    assert pick_executor(LocalExecutor(2), 1, 5).workers == 2
    assert pick_executor(LocalExecutor(2), 4, 5, in_process=True, log=notes.append).workers == 1
    assert notes == ["note: a scenario built in code runs in this process"]
    record = RecordSettings(tmp_path / "jobs.jsonl")
    run = run_batch(batch, jobs, record=record, description={"run": "a"}, progress=False, log=notes.append)
    assert run.results == [9.0, 1.0, 16.0] and run.wall >= 0.0 and "process" in run.where
    again = run_batch(batch, jobs, record=RecordSettings(tmp_path / "jobs.jsonl", resume=True),
                      description={"run": "a"}, progress=False, log=notes.append)
    assert again.results == run.results and context["calls"] == 3  # every job came back from the record
    with pytest.raises(ValueError, match="needs the run's description"):
        run_batch(batch, jobs, record=record, progress=False)


def test_a_record_written_by_other_code_is_not_resumed(tmp_path, monkeypatch):
    """The record's fingerprint names the code: ``--resume`` after an edit or an upgrade is refused in one
    line, the record kept as it was."""
    from svmpc.errors import ArtifactError
    from svmpc.execution import RecordSettings, job_record
    from svmpc.execution.batch_run import run_batch

    jobs = [3, 1, 4]
    batch = JobBatch(square_job, SquareWorkload(0.0), "squares", local_context={"offset": 0.0, "calls": 0})
    path = tmp_path / "jobs.jsonl"
    run_batch(batch, jobs, record=RecordSettings(path), description={"run": "a"}, progress=False)
    assert len(job_record.code_digest()) == 64
    before = path.read_bytes()
    monkeypatch.setattr(job_record, "code_digest", lambda: "0" * 64)  # as if svmpc's sources had changed
    with pytest.raises(ArtifactError, match="svmpc code"):
        run_batch(batch, jobs, record=RecordSettings(path, resume=True), description={"run": "a"}, progress=False)
    assert path.read_bytes() == before
