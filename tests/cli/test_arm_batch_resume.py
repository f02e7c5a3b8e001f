"""``--cluster`` and ``--resume`` on ``svmpc compare|stress|sweep --scenario ARM``: a run interrupted, then
resumed, writes the results of an uninterrupted one; a ``--resume`` of a finished run reruns nothing and
writes the same results; a record of another run is refused in one line (exit 2) and left as it was; a
malformed ``--cluster`` is one line and writes nothing; a run interrupted here and resumed on a local Ray
cluster equals the uninterrupted one (slow)."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest
from shipped_files import REPO_ROOT

from interrupted_executor import InterruptedExecutor

UR5 = REPO_ROOT / "examples" / "arms" / "ur5_shelf.toml"
COMMON = ["--scenario", str(UR5), "--trials", "1", "--steps", "3", "--workers", "1"]
VERBS = {  # the verb's tiny run, its CLI module, its rollouts, how many finish before the interruption
    "compare": (["compare", "--disturbance", "0,1", "--controllers", "sv-mpc,baseline"], "compare_commands", 4, 2),
    "stress": (["stress", "--families", "goal_in_obstacle"], "stress_commands", 2, 1),
    "sweep": (["sweep", "--grid", "horizon=10 margin=0,0.01"], "sweep_commands", 3, 1),
}
MEASURED = {"wall_time_s", "wall_s", "solve_ms", "solve_ms_median", "solve_ms_p95"}  # clock readings


def _args(verb: str, out: str, *extra: str) -> list[str]:
    return [*VERBS[verb][0], *COMMON, "--out", out, *extra]


def _results(folder: Path, measured: bool = False) -> dict:
    """results.json, without the clock readings unless ``measured``."""
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if measured or k not in MEASURED}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(json.loads((folder / "results.json").read_text()))


def _one_line(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.strip()]


_WHOLE: dict[str, Path] = {}


@pytest.fixture
def whole(tmp_path_factory, svmpc_main):
    """``whole(verb)``: the folder of the verb's uninterrupted tiny run (run once per session)."""
    def run(verb: str) -> Path:
        if verb not in _WHOLE:
            folder = tmp_path_factory.mktemp(f"whole-{verb}")
            status, _, err = svmpc_main(_args(verb, "out"), folder)
            assert status == 0, err
            _WHOLE[verb] = folder / "out"
        return _WHOLE[verb]

    return run


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_an_interrupted_arm_run_resumed_equals_the_uninterrupted_one(verb, tmp_path, svmpc_main, monkeypatch,
                                                                     whole):
    _, module, rollouts, finished = VERBS[verb]
    reference = whole(verb)
    assert len((reference / "jobs.jsonl").read_text().splitlines()) == 1 + rollouts

    commands = importlib.import_module(f"svmpc.cli.{module}")
    with monkeypatch.context() as patch:
        patch.setattr(commands, "batch_executor", lambda cluster, workers: InterruptedExecutor(finished))
        status, _, err = svmpc_main(_args(verb, "out"), tmp_path)
    assert status == 130, err  # as after Ctrl-C
    record = tmp_path / "out" / "jobs.jsonl"
    assert len(record.read_text().splitlines()) == 1 + finished  # the header and the finished rollouts
    assert not (tmp_path / "out" / "results.json").exists()

    status, out, err = svmpc_main(_args(verb, "out", "--resume"), tmp_path)
    assert status == 0, err
    assert f"{finished} of {rollouts} rollouts already done (jobs.jsonl): skipped" in out + err
    assert _results(tmp_path / "out") == _results(reference)
    resumed, written = _results(tmp_path / "out", measured=True), record.read_bytes()
    assert len(written.splitlines()) == 1 + rollouts

    status, out, err = svmpc_main(_args(verb, "out", "--resume"), tmp_path)  # a finished run: nothing reruns
    assert status == 0, err
    assert f"{rollouts} of {rollouts} rollouts already done (jobs.jsonl): skipped" in out + err
    assert record.read_bytes() == written
    again = _results(tmp_path / "out", measured=True)
    resumed.pop("wall_time_s"), again.pop("wall_time_s")
    assert again == resumed  # every rollout read back from the record, its solve times included


@pytest.mark.parametrize("verb, other", [
    ("compare", ["--seed", "1"]),  # other options
    ("stress", ["--scenario", str(REPO_ROOT / "examples" / "arms" / "panda_table.toml")]),  # another arm
    ("sweep", ["--grid", "horizon=10 margin=0,0.02"]),  # another grid, as many rollouts
])
def test_a_record_of_another_run_is_refused_in_one_line_and_kept(verb, other, tmp_path, svmpc_main, whole):
    record = tmp_path / "out" / "jobs.jsonl"
    record.parent.mkdir()
    record.write_bytes((whole(verb) / "jobs.jsonl").read_bytes())
    before = record.read_bytes()
    status, _, err = svmpc_main(_args(verb, "out", *other, "--resume"), tmp_path)
    lines = _one_line(err)
    assert status == 2 and len(lines) == 1 and "records another run" in lines[0], lines
    assert record.read_bytes() == before and not (tmp_path / "out" / "results.json").exists()


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_a_malformed_cluster_address_is_one_line(verb, tmp_path, svmpc_main):
    status, _, err = svmpc_main(_args(verb, "out", "--cluster", "no-port"), tmp_path)
    lines = _one_line(err)
    assert status == 2 and len(lines) == 1 and "--cluster" in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("verb", sorted(VERBS))
def test_an_arm_run_interrupted_here_and_resumed_on_ray_equals_the_uninterrupted_one(verb, tmp_path, svmpc_main,
                                                                                     monkeypatch, whole):
    pytest.importorskip("ray")
    _, module, rollouts, finished = VERBS[verb]
    commands = importlib.import_module(f"svmpc.cli.{module}")
    with monkeypatch.context() as patch:
        patch.setattr(commands, "batch_executor", lambda cluster, workers: InterruptedExecutor(finished))
        status, _, err = svmpc_main(_args(verb, "out"), tmp_path)
    assert status == 130, err
    status, out, err = svmpc_main(_args(verb, "out", "--cluster", "auto", "--resume"), tmp_path)
    assert status == 0, err
    assert f"{finished} of {rollouts} rollouts already done (jobs.jsonl): skipped" in out + err
    assert _results(tmp_path / "out") == _results(whole(verb))
