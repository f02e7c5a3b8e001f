"""End-to-end: ``svmpc value`` and ``svmpc study`` on the paper's car (coarse), and their errors."""

import json
from pathlib import Path

import numpy as np
import pytest

from shipped_files import coarse_scenario_file
from svmpc.scenarios.shipped import shipped_path
from cli_runner import svmpc_in_process


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory) -> Path:
    return coarse_scenario_file(tmp_path_factory.mktemp("scenario"), shape=(21, 21, 20, 10))


def test_value_then_study_smoke_run(tmp_path, tiny_scenario):
    out_value = tmp_path / "v.npz"
    done = svmpc_in_process("value", "--scenario", str(tiny_scenario), "--out", str(out_value), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "converged" in done.stdout and out_value.exists()

    out = tmp_path / "run"
    done = svmpc_in_process("study", "--scenario", str(tiny_scenario), "--trials", "2", "--horizons", "10",
                  "--workers", "2", "--out", str(out), "--cache", str(tmp_path / "cache"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert [row["method"] for row in results["table"]] == ["SV-MPC (10)", "Baseline (10)"]
    assert len(results["trials"]) == 4
    assert (out / "table.md").read_text().startswith("Study: 2 initial states")
    assert (out / "rollouts.png").stat().st_size > 10_000
    # Same initial states for every method, all in the safe set of the tiny grid.
    states = np.array(results["initial_states"])
    assert states.shape == (2, 4)

    # A second run reuses the cached value function.
    again = svmpc_in_process("study", "--scenario", str(tiny_scenario), "--trials", "1", "--horizons", "10",
                   "--workers", "1", "--out", str(out), "--cache", str(tmp_path / "cache"), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "reusing cache" in again.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["study", "--scenario", "/no/such/file.toml"], "scenario file not found"),
        (["dubins", "--trials", "0"], "--trials must be an integer in [1,"),
        (["dubins", "--horizons", "ten"], "--horizons"),
    ],
)
def test_bad_input_gives_one_line_error(tmp_path, args, message):
    done = svmpc_in_process(*args, cwd=tmp_path)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_malformed_scenario_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(shipped_path("dubins").read_text().replace("radius = 1.0", "radius = -2"))
    done = svmpc_in_process("value", "--scenario", str(bad), cwd=tmp_path)
    assert done.returncode == 2 and "must be > 0" in done.stderr and "Traceback" not in done.stderr
