"""``--value FILE``: the commands use a value file by its path, never computing or caching one."""

import json
import sys
from pathlib import Path

import pytest

from svmpc.cli import main
from shipped_files import coarse_scenario_file
from svmpc.errors import ArtifactError
from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.safety.value_artifact import save_value_function
from cli_runner import svmpc_in_process


@pytest.fixture(scope="module")
def tiny_value(tmp_path_factory) -> tuple[Path, Path]:
    """A tiny-grid scenario file and its value made with ``svmpc value --scenario F --out``."""
    folder = tmp_path_factory.mktemp("value-file")
    scenario = coarse_scenario_file(folder, shape=(21, 21, 20, 10))
    value = folder / "made-with-out.npz"
    done = svmpc_in_process("value", "--scenario", str(scenario), "--out", str(value), cwd=folder)
    assert done.returncode == 0, done.stderr
    return scenario, value


def _refused(args: tuple[str, ...], capsys, monkeypatch) -> str:
    """Run ``svmpc ARGS`` in this process (the refusals come before any heavy work); its stderr."""
    monkeypatch.setattr(sys, "argv", ["svmpc", *args])
    with pytest.raises(SystemExit) as exited:
        main()
    stderr = capsys.readouterr().err
    assert exited.value.code == 2, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1
    return stderr


@pytest.mark.slow  # heavy; test_cli_scenario::test_value_run_study checks the same by default
def test_study_uses_the_value_file_and_leaves_the_cache_alone(tmp_path, tiny_value):
    scenario, value = tiny_value
    cache, out = tmp_path / "cache", tmp_path / "run"
    done = svmpc_in_process("study", "--scenario", str(scenario), "--trials", "2", "--horizons", "10", "--workers", "2",
                  "--value", str(value), "--cache", str(cache), "--out", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "computing" not in done.stdout and "reusing cache" not in done.stdout
    assert f"value function: using {value}" in done.stdout
    assert not cache.exists() or not any(cache.iterdir())
    results = json.loads((out / "results.json").read_text())
    assert len(results["trials"]) == 4
    # Not the paper's scenario: no "Paper" column in table.md nor on the console.
    assert "Paper" not in (out / "table.md").read_text() and "Paper" not in done.stdout
    # Progress shows as plain lines in a log (stdout is a pipe here).
    assert "rollouts: 4/4 done in" in done.stdout


@pytest.mark.slow  # ~37 s: three commands end to end on one value file
def test_stress_bench_and_task_use_the_value_file(tmp_path, tiny_value):
    scenario, value = tiny_value
    cache = tmp_path / "cache"
    common = ("--scenario", str(scenario), "--value", str(value), "--cache", str(cache))
    runs = [
        ("stress", "--trials", "2", "--workers", "2", "--out", str(tmp_path / "stress"), *common),
        ("bench", "mpc", "--rollouts", "1", "--steps", "5", "--horizons", "10", *common),
        ("run", "--command", "go to the dock", "--steps", "5", "--out", str(tmp_path / "task"), *common),
    ]
    for args in runs:
        done = svmpc_in_process(*args, cwd=tmp_path)
        assert done.returncode == 0, (args, done.stderr)
        assert "computing" not in done.stdout and f"value function: using {value}" in done.stdout, args
    assert not cache.exists() or not any(cache.iterdir())
    assert (tmp_path / "stress" / "results.json").is_file() and (tmp_path / "task" / "task_rollout.json").is_file()


@pytest.mark.parametrize("command", [("study", "dubins", "--trials", "2", "--horizons", "10"), ("stress", "dubins"),
                                     ("bench", "mpc"), ("run", "dubins", "--command", "go to the dock")])
def test_value_of_another_scenario_is_refused(tmp_path, tiny_value, command, capsys, monkeypatch):
    _, value = tiny_value  # the tiny grid's value, against the shipped default scenario
    stderr = _refused((*command, "--value", str(value), "--cache", str(tmp_path / "cache")), capsys, monkeypatch)
    assert "was made for another scenario" in stderr
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("command", [("dubins",), ("stress", "dubins"), ("bench", "mpc"),
                                     ("run", "dubins", "--command", "go to the dock")])
def test_missing_value_file_exits_2(tmp_path, command, capsys, monkeypatch):
    args = (*command, "--value", str(tmp_path / "missing.npz"), "--cache", str(tmp_path / "cache"))
    assert "value-function file not found" in _refused(args, capsys, monkeypatch)
    assert not (tmp_path / "cache").exists()


def test_resolve_value(tmp_path, coarse_dubins_scenario, coarse_dubins_value):
    path = save_value_function(coarse_dubins_value, tmp_path / "coarse.npz")
    logged: list[str] = []
    vf, used = resolve_value(coarse_dubins_scenario, path, tmp_path / "cache", log=logged.append)
    assert used == path and logged == [f"value function: using {path}"]
    assert vf.metadata["safety_hash"] == coarse_dubins_scenario.safety_hash()
    assert not (tmp_path / "cache").exists()
    with pytest.raises(ArtifactError, match="made for another scenario"):
        resolve_value(load_shipped("dubins"), path, tmp_path / "cache", log=logged.append)
    with pytest.raises(ArtifactError, match="not found"):
        resolve_value(coarse_dubins_scenario, tmp_path / "none.npz", tmp_path / "cache", log=logged.append)
