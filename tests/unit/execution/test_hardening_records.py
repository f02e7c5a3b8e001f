"""Job records (OUT/jobs.jsonl, ``--resume``) under hostile use (issue 33, items 1, 4 and 5).

A record belongs to one run: every line carries the run's fingerprint, the job's SHA-256 and a
checksum, and is checked against the job it claims; one process holds the record (flock) while
its run lasts; a record is bounded and streamed.  The record layer is tested with small fake
jobs of the scenario study's shape, then the ``study`` command once end to end.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from svmpc.config import limits
from svmpc.errors import ArtifactError, ExecutionError
from svmpc.execution import JobBatch, LocalExecutor, RecordSettings
from svmpc.execution import job_record
from svmpc.studies.scenario_study import Method, TrialOutcome, check_trial
from shipped_files import REPO_ROOT

REPO = REPO_ROOT
METHODS = [Method(True, 5), Method(False, 5)]
STARTS = np.array([[0.5, -1.0, 0.25], [1.5, 2.0, -0.75]])
JOBS = [(trial, method, STARTS[trial]) for method in METHODS for trial in range(2)]
RUN = {"study": "fake", "seed": 0}


def fake_trial(context: dict, job) -> TrialOutcome:
    """A rollout of ``job`` without a controller: 3 steps away from the initial state."""
    trial, method, start = job
    context["calls"] += 1
    states = start + np.arange(4.0)[:, None] * 0.1 * (trial + 1)
    return TrialOutcome(trial=trial, method=method.key, failed=False, failure_step=None, min_margin=0.5 + trial,
                        cost=1.0 + trial, fallback_steps=0, rejected_plan=False, solve_times=np.full(3, 1e-3),
                        qp_iterations=np.arange(3), states=states)


class _NoWorkload:
    def build(self):
        raise AssertionError("the fake batch runs in this process")


def _batch(context: dict | None = None) -> JobBatch:
    return JobBatch(fake_trial, _NoWorkload(), "rollouts", local_context=context or {"calls": 0},
                    check=check_trial)


def _run(path: Path, resume: bool = False, description: dict = RUN, jobs=JOBS, log=None):
    """One run of the fake study on the record at ``path``: (results, calls made, log lines)."""
    context, lines = {"calls": 0}, []
    record = RecordSettings(path, resume).open(description, len(jobs))
    results = LocalExecutor(1).run(_batch(context), jobs, progress=False, log=log or lines.append, record=record)
    return results, context["calls"], lines


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _forge(entry: dict) -> str:
    """A job line as svmpc writes it, checksum included (a careful forger)."""
    body = json.dumps({k: v for k, v in entry.items() if k != "sha256"}, separators=(",", ":"))[:-1]
    return f'{body},"sha256":"{hashlib.sha256(body.encode()).hexdigest()}"}}'


def _edit(path: Path, number: int, change, forge: bool = True) -> None:
    """Apply ``change(entry)`` to line ``number`` (1 = the header) of the record."""
    lines = _lines(path)
    entry = json.loads(lines[number - 1])
    change(entry)
    lines[number - 1] = _forge(entry) if forge else json.dumps(entry, separators=(",", ":"))
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def finished(tmp_path) -> Path:
    """A finished record of the fake run (4 jobs)."""
    path = tmp_path / "out" / "jobs.jsonl"
    _run(path)
    return path


# ---------------------------------------------------------------- what a sound record does
def test_every_line_carries_the_run_the_job_and_a_checksum(finished):
    header, *lines = _lines(finished)
    fingerprint = json.loads(header)["fingerprint"]
    assert json.loads(header) == {"format": "svmpc-job-record/2", "fingerprint": fingerprint, "jobs": 4}
    assert len(lines) == 4
    for line in lines:
        entry = json.loads(line)
        assert set(entry) == {"fingerprint", "index", "job", "result", "sha256"}
        assert entry["fingerprint"] == fingerprint and entry["job"] == job_record.job_digest(JOBS[entry["index"]])
        assert _forge(entry) == line  # the checksum is the SHA-256 of the bytes before it


def test_resume_takes_every_recorded_job_and_gives_the_same_results(finished):
    whole, _, _ = _run(finished.parent / "other.jsonl")
    resumed, calls, log = _run(finished, resume=True)
    assert calls == 0 and "4 of 4 rollouts already done (jobs.jsonl): skipped" in log
    for a, b in zip(resumed, whole):
        assert a.trial == b.trial and a.method == b.method and np.array_equal(a.states, b.states)


def test_fresh_outcomes_pass_the_study_check():
    context = {"calls": 0}
    for job in JOBS:
        check_trial(job, fake_trial(context, job))


def test_a_torn_last_line_is_dropped_and_the_record_goes_on_cleanly(finished):
    lines = _lines(finished)
    finished.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])  # kill -9 mid-write
    resumed, calls, _ = _run(finished, resume=True)
    assert calls == 2  # the torn job and the one never written are rerun
    assert _lines(finished)[:3] == lines[:3] and len(_lines(finished)) == 5
    assert finished.read_text().endswith("\n")
    _, calls, _ = _run(finished, resume=True)
    assert calls == 0


def test_a_torn_header_is_an_empty_record(tmp_path):
    path = tmp_path / "jobs.jsonl"
    path.write_text('{"fingerprint": "ab')
    _, calls, _ = _run(path, resume=True)
    assert calls == 4


# ---------------------------------------------------------------- edited records are refused, never counted
def _relabel(entry):
    entry["result"]["fields"]["trial"] = 1 - entry["result"]["fields"]["trial"]


def _states_of_shape(shape):
    def change(entry):
        states = entry["result"]["fields"]["states"]
        states["shape"] = list(shape)
        states["data"] = __import__("base64").b64encode(np.zeros(shape).tobytes()).decode()
    return change


def _set_field(name, value):
    def change(entry):
        entry["result"]["fields"][name] = value
    return change


def _set(key, value):
    def change(entry):
        entry[key] = value
    return change


EDITS = [
    ("relabelled trial", _relabel, "its trial is"),
    ("another method", _set_field("method", "baseline-5"), "its method is"),
    ("states of the wrong width", _states_of_shape((4, 2)), "states of shape (4, 2)"),
    ("states flat", _states_of_shape((12,)), "states of shape (12,)"),
    ("states from elsewhere", _states_of_shape((4, 3)), "initial state"),
    ("failed: yes", _set_field("failed", "yes"), "field 'failed'"),
    ("failed: 1", _set_field("failed", 1), "field 'failed'"),
    ("trial: 0.0", _set_field("trial", 0.0), "field 'trial'"),
    ("cost: a string", _set_field("cost", "9.7"), "field 'cost'"),
    ("failure step without a failure", _set_field("failure_step", 2), "failure_step"),
    ("solve times of a list", _set_field("solve_times", [0.1, 0.2, 0.3]), "field 'solve_times'"),
    ("a missing field", lambda e: e["result"]["fields"].pop("cost"), "malformed job result"),
    ("an unknown class", _set("result", {"__dataclass__": "svmpc.errors:SvmpcError", "fields": {}}), "not a dataclass"),
    ("a bare number", _set("result", 1.0), "a float, not a TrialOutcome"),
    ("another job's index", _set("index", 3), "not a result of job 3"),
    ("an index out of range", _set("index", 4), "outside 0..3"),
    ("a bool index", _set("index", True), "outside 0..3"),
    ("another job digest", _set("job", "0" * 64), "not a result of job"),
    ("another run's fingerprint", _set("fingerprint", "f" * 64), "another run"),
    ("an extra key", _set("note", 1), "not a job line"),
]


@pytest.mark.parametrize("name, change, fragment", EDITS, ids=[e[0] for e in EDITS])
def test_an_edited_line_is_refused_in_one_line(finished, name, change, fragment):
    _edit(finished, 3, change)
    before = finished.read_bytes()
    with pytest.raises(ArtifactError) as info:
        _run(finished, resume=True)
    message = str(info.value)
    assert f"{finished}:3:" in message and fragment in message and "\n" not in message, message
    assert finished.read_bytes() == before  # a refused record is left as it was


def test_an_edit_without_a_new_checksum_is_caught_by_the_checksum(finished):
    _edit(finished, 2, _relabel, forge=False)
    with pytest.raises(ArtifactError, match="checksum"):
        _run(finished, resume=True)


@pytest.mark.parametrize("line, fragment", [
    ("not json at all", "not a job line"),
    ('{"index": 0, "result": 1.0}', "not a job line"),  # the format of svmpc-job-record/1
    ("[" * 5000 + "]" * 5000, "not a job line"),
])
def test_garbage_lines_are_refused(finished, line, fragment):
    lines = _lines(finished)
    finished.write_text("\n".join([*lines[:2], line, *lines[2:]]) + "\n")
    with pytest.raises(ArtifactError, match=fragment):
        _run(finished, resume=True)


def test_a_line_recorded_twice_is_refused(finished):
    lines = _lines(finished)
    finished.write_text("\n".join([*lines, lines[1]]) + "\n")
    with pytest.raises(ArtifactError, match="recorded twice"):
        _run(finished, resume=True)


def test_a_line_of_another_run_with_its_own_checksum_is_refused(finished):
    other = finished.parent / "seed1.jsonl"
    _run(other, description={**RUN, "seed": 1})
    lines = _lines(finished)
    finished.write_text("\n".join([*lines[:3], _lines(other)[4]]) + "\n")  # job 3 of the seed-1 run
    with pytest.raises(ArtifactError, match="another run"):
        _run(finished, resume=True)


@pytest.mark.parametrize("header, fragment", [
    ({"format": "svmpc-job-record/1", "fingerprint": "x", "jobs": 4}, "not an svmpc job record"),
    ({"format": "svmpc-job-record/2", "fingerprint": "x", "jobs": 4}, "another run"),
    ("[1, 2]", "not an svmpc job record"),
])
def test_a_header_of_another_run_or_format_is_refused(finished, header, fragment):
    lines = _lines(finished)
    lines[0] = header if isinstance(header, str) else json.dumps(header)
    finished.write_text("\n".join(lines) + "\n")
    with pytest.raises(ArtifactError, match=fragment):
        _run(finished, resume=True)


def test_a_header_for_another_job_count_is_refused(finished):
    with pytest.raises(ArtifactError, match="another run"):
        _run(finished, resume=True, jobs=JOBS[:3])


# ---------------------------------------------------------------- one writer at a time
HOLDER = textwrap.dedent("""
    import sys, time
    from svmpc.execution import RecordSettings
    record = RecordSettings(sys.argv[1]).open({"study": "fake", "seed": 0}, 4)
    print("holding", flush=True)
    time.sleep(60)
""")


@pytest.fixture
def holder(tmp_path):
    """Another process running a study on ``tmp_path/out`` (it holds out/jobs.jsonl)."""
    path = tmp_path / "out" / "jobs.jsonl"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    process = subprocess.Popen([sys.executable, "-c", HOLDER, str(path)], stdout=subprocess.PIPE, text=True, env=env)
    assert process.stdout.readline().strip() == "holding"
    yield process, path
    process.kill()
    process.wait()


def test_a_second_run_on_the_same_out_is_refused_naming_the_folder(holder):
    process, path = holder
    before = path.read_bytes()
    for resume in (False, True):
        with pytest.raises(ExecutionError) as info:
            RecordSettings(path, resume).open({"study": "fake", "seed": 1}, 4)  # the seed-1 run of the issue
        assert str(info.value).startswith(f"--out {path.parent}: another svmpc run") and "\n" not in str(info.value)
    assert path.read_bytes() == before  # nothing written under the holder's header
    process.kill()  # kill -9: the kernel releases the lock
    process.wait()
    _, calls, _ = _run(path)
    assert calls == 4


def test_the_record_is_held_for_the_run_and_released_after(tmp_path):
    path = tmp_path / "jobs.jsonl"
    record = RecordSettings(path).open(RUN, 4)
    with pytest.raises(ExecutionError, match="another svmpc run"):
        RecordSettings(path, resume=True).open(RUN, 4)
    LocalExecutor(1).run(_batch(), JOBS, progress=False, log=lambda _: None, record=record)
    assert record.closed
    with pytest.raises(ExecutionError, match="closed"):
        record.append(0, 1.0)
    RecordSettings(path, resume=True).open(RUN, 4).close()  # free again


def test_a_run_without_resume_starts_afresh_with_a_note(finished):
    _, calls, log = _run(finished, description={**RUN, "seed": 1})
    assert calls == 4 and any("starts afresh" in line for line in log)
    with pytest.raises(ArtifactError, match="another run"):  # the seed-0 command cannot take the seed-1 jobs
        _run(finished, resume=True)


def test_a_symlinked_record_is_refused_and_its_target_kept(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "jobs.jsonl").symlink_to(target)
    with pytest.raises(ExecutionError, match="not a regular file"):
        _run(tmp_path / "out" / "jobs.jsonl")
    assert target.read_text() == "keep me\n"


# ---------------------------------------------------------------- bounded and streamed
def test_the_limits_are_named_and_documented():
    table = (REPO / "docs" / "limits.md").read_text()
    for name in ("MAX_JOB_RECORD_BYTES", "MAX_JOB_RECORD_LINE_BYTES"):
        assert isinstance(getattr(limits, name), int) and f"`{name}`" in table


def test_an_oversized_record_is_refused_before_it_is_read(finished):
    with open(finished, "r+b") as handle:
        handle.truncate(limits.MAX_JOB_RECORD_BYTES + 1)  # sparse: no GiB written
    with pytest.raises(ArtifactError, match="MAX_JOB_RECORD_BYTES"):
        _run(finished, resume=True)


def test_an_overlong_line_is_refused_without_reading_it_whole(finished, monkeypatch):
    monkeypatch.setattr(job_record, "MAX_JOB_RECORD_LINE_BYTES", 2000)
    lines = _lines(finished)
    finished.write_text("\n".join([lines[0], "x" * 10_000, *lines[1:]]) + "\n")
    with pytest.raises(ArtifactError, match="MAX_JOB_RECORD_LINE_BYTES"):
        _run(finished, resume=True)


def test_a_full_record_stops_recording_and_the_run_goes_on(tmp_path, monkeypatch):
    path = tmp_path / "jobs.jsonl"
    _run(path)
    two_lines = sum(len(line) + 1 for line in _lines(path)[:3])
    monkeypatch.setattr(job_record, "MAX_JOB_RECORD_BYTES", two_lines)
    results, calls, log = _run(path)
    assert calls == 4 and len(results) == 4 and len(_lines(path)) == 3
    assert sum("is full" in line for line in log) == 1
    _, calls, _ = _run(path, resume=True)
    assert calls == 2  # the jobs the full record could not hold are rerun


# ---------------------------------------------------------------- the study command end to end
@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """A 13x13x8 unicycle scenario of 5 steps, its value cached."""
    folder = tmp_path_factory.mktemp("records")
    text = (REPO / "examples" / "unicycle3d.toml").read_text()
    for old, new in (("shape = [41, 41, 36]", "shape = [13, 13, 8]"), ("duration = 10.0", "duration = 0.05"),
                     ("max_time = 400.0", "max_time = 3.0"), ("tolerance = 1e-3", "tolerance = 0.5")):
        assert old in text
        text = text.replace(old, new)
    (folder / "tiny.toml").write_text(text)
    return folder


def _study(*extra):
    return ["study", "--scenario", "tiny.toml", "--trials", "1", "--horizons", "5", "--workers", "1",
            "--cache", "cache", "--out", "out", *extra]


def test_the_study_command_resumes_refuses_an_edit_and_a_second_run(tiny_study, svmpc_main):
    status, _, err = svmpc_main(_study(), tiny_study)
    assert status == 0, err
    record = tiny_study / "out" / "jobs.jsonl"
    first = json.loads((tiny_study / "out" / "results.json").read_text())
    status, out, err = svmpc_main(_study("--resume"), tiny_study)
    assert status == 0 and "2 of 2 rollouts already done (jobs.jsonl): skipped" in out + err
    again = json.loads((tiny_study / "out" / "results.json").read_text())
    first.pop("wall_time_s"), again.pop("wall_time_s")
    assert again == first
    _edit(record, 3, _relabel)
    status, out, err = svmpc_main(_study("--resume"), tiny_study)
    assert status == 2 and err.startswith("svmpc: error: out/jobs.jsonl:3: not a result of job 1") \
        and err.count("\n") == 1, err
    results_before = (tiny_study / "out" / "results.json").read_bytes()
    process = subprocess.Popen([sys.executable, "-c", HOLDER, str(record)], stdout=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        assert process.stdout.readline().strip() == "holding"
        status, out, err = svmpc_main(_study("--seed", "1"), tiny_study)
    finally:
        process.kill()
        process.wait()
    assert status == 2 and err == "svmpc: error: --out out: another svmpc run is writing there (its jobs.jsonl " \
        "is locked); wait for it to end or give another --out\n", err
    assert (tiny_study / "out" / "results.json").read_bytes() == results_before


def test_a_failed_write_leaves_no_partial_line_and_the_run_goes_on(tmp_path, monkeypatch):
    path = tmp_path / "jobs.jsonl"
    real_write, writes = os.write, []

    def disk_fills_on_the_third_line(descriptor, data):
        writes.append(len(data))
        if len(writes) == 4:  # the header, two lines, then half of the third and ENOSPC
            real_write(descriptor, data[: len(data) // 2])
            raise OSError(28, "No space left on device")
        return real_write(descriptor, data)

    monkeypatch.setattr(job_record.os, "write", disk_fills_on_the_third_line)
    results, calls, log = _run(path)
    assert calls == 4 and len(results) == 4 and sum("cannot be written" in line for line in log) == 1
    assert len(writes) == 4 and path.read_text().endswith("\n") and len(_lines(path)) == 3
    monkeypatch.setattr(job_record.os, "write", real_write)
    _, calls, _ = _run(path, resume=True)
    assert calls == 2
