"""End-to-end: 'svmpc value/run/study --scenario F' on a coarse generic scenario, and its bad input.

Every bad input is one line on stderr, exit status 2, and nothing written.
"""

import json
import subprocess
from pathlib import Path

import pytest
from shipped_files import REPO_ROOT
from cli_runner import svmpc_in_process

EXAMPLE = REPO_ROOT / "examples" / "dubins4d.toml"


def _variant(folder: Path, name: str, **replacements: str) -> Path:
    text = EXAMPLE.read_text()
    text = text.replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    text = text.replace("duration = 6.0", "duration = 0.3")
    for old, new in replacements.items():
        assert old in text, old
        text = text.replace(old, new)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return _variant(tmp_path_factory.mktemp("scenario"), "tiny")


@pytest.fixture(scope="module")
def tiny_value(tiny, tmp_path_factory) -> Path:
    """The tiny scenario's value, computed once for the tests that only use it."""
    folder = tmp_path_factory.mktemp("value")
    value = folder / "v.npz"
    done = svmpc_in_process("value", "--scenario", str(tiny), "--out", str(value), cwd=folder)
    assert done.returncode == 0, done.stderr
    return value


def _one_line_error(done: subprocess.CompletedProcess, fragment: str) -> None:
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("svmpc: error:") and fragment in lines[0], done.stderr
    assert "Traceback" not in done.stderr


def test_value_run_study(tmp_path, tiny):
    value = tmp_path / "v.npz"
    done = svmpc_in_process("value", "--scenario", str(tiny), "--out", str(value), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "converged" in done.stdout and value.exists()

    done = svmpc_in_process("run", "--scenario", str(tiny), "--value", str(value), "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    record = json.loads((tmp_path / "run" / "rollout.json").read_text())
    assert set(record["methods"]) == {"svmpc-20", "baseline-20"} and (tmp_path / "run" / "rollout.png").exists()

    out = tmp_path / "study"
    done = svmpc_in_process("study", "--no-certify", "--scenario", str(tiny), "--value", str(value), "--trials", "2", "--horizons", "10",
                  "--workers", "2", "--out", str(out), "--cache", str(tmp_path / "cache"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "computing" not in done.stdout and not (tmp_path / "cache").exists()
    results = json.loads((out / "results.json").read_text())
    assert [row["key"] for row in results["table"]] == ["svmpc-10", "baseline-10"]
    assert "Paper" not in (out / "table.md").read_text()
    assert (out / "rollouts.png").exists()
    assert "closed loop by the scenario approach" in (out / "table.md").read_text().lower()

    band = tmp_path / "band"
    done = svmpc_in_process("study", "--no-certify", "--scenario", str(tiny), "--value", str(value), "--trials", "2", "--horizons", "10",
                            "--workers", "1", "--starts", "band", "--out", str(band), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((band / "results.json").read_text())
    assert results["config"]["starts"] == "band" and "boundary band" in results["initial_states_from"]

    alone = tmp_path / "alone"  # --no-baseline: SV-MPC's rollouts only (a long run of the referee)
    done = svmpc_in_process("study", "--no-certify", "--scenario", str(tiny), "--value", str(value), "--trials", "2", "--horizons", "10",
                            "--workers", "1", "--no-baseline", "--out", str(alone), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((alone / "results.json").read_text())
    assert [row["key"] for row in results["table"]] == ["svmpc-10"] and results["config"]["baseline"] is False
    assert {t["method"] for t in results["trials"]} == {"svmpc-10"} and (alone / "rollouts.png").exists()


@pytest.mark.parametrize("replacement, fragment", [
    ({"radius = 0.9": "radius = -0.9"}, "radius"),
    ({'kind = "dubins4d"': 'kind = "hovercraft"'}, "unknown system"),
    ({"shape = [17, 17, 12, 6]": "shape = [17, 17, 12]"}, "value_grid.shape"),
    ({"shape = [17, 17, 12, 6]": "shape = [900, 900, 900, 900]"}, "use fewer nodes"),  # refused at parse time (node cap)
    ({"max_speed = 2.0": "max_speed = -2.0"}, "max_speed"),
    ({"goal = [4.0, 0.0]": "goal = [40.0, 0.0]"}, "goal"),
    ({"[arena]": "[arena]\nz_min = 0.0"}, "z_min"),
])
def test_bad_scenario_is_one_line_exit_2_nothing_written(tmp_path, replacement, fragment):
    bad = _variant(tmp_path, "bad", **replacement)
    out = tmp_path / "out.npz"
    done = svmpc_in_process("value", "--scenario", str(bad), "--out", str(out), cwd=tmp_path)
    _one_line_error(done, fragment)
    assert not out.exists() and not (tmp_path / "cache").exists()


def test_obstacle_covering_the_arena_is_refused(tmp_path):
    bad = _variant(tmp_path, "covered", **{"radius = 0.9": "radius = 20.0"})
    done = svmpc_in_process("value", "--scenario", str(bad), "--out", str(tmp_path / "v.npz"), cwd=tmp_path)
    _one_line_error(done, "whole grid")
    assert not (tmp_path / "v.npz").exists()


def test_value_of_another_scenario_and_bad_start(tmp_path, tiny, tiny_value):
    value = tiny_value
    other = _variant(tmp_path, "other", **{"radius = 0.9": "radius = 0.5"})
    _one_line_error(svmpc_in_process("run", "--scenario", str(other), "--value", str(value), cwd=tmp_path),
                    "another scenario")
    _one_line_error(svmpc_in_process("run", "--scenario", str(tiny), "--value", str(value), "--start", "0,0,nan,1",
                           cwd=tmp_path), "--start")
    _one_line_error(svmpc_in_process("run", "--scenario", str(tiny), "--value", str(tmp_path / "missing.npz"),
                           cwd=tmp_path), "not found")
    _one_line_error(svmpc_in_process("value", "--out", str(tmp_path / "x.npz"), cwd=tmp_path), "--scenario")


@pytest.mark.slow  # heavy; the stress engine runs by default in test_stress_dubins
def test_stress_and_soundness_on_a_scenario_file(tmp_path, tiny, tiny_value):
    value = tiny_value
    done = svmpc_in_process("stress", "--scenario", str(tiny), "--value", str(value), "--trials", "6", "--workers", "1",
                  "--out", str(tmp_path / "stress"), "--no-certify", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((tmp_path / "stress" / "results.json").read_text())
    assert results["study"] == "stress" and results["scenario"] == "dubins-mixed"
    assert {row["method"] for row in results["table"]} == {"SV-MPC (20)", "Baseline (20)"}
    assert sum(row["malformed_replies_accepted"] for row in results["table"]) == 0
    assert (tmp_path / "stress" / "stress.png").exists()
    done = svmpc_in_process("bench", "soundness", "--scenario", str(tiny), "--value", str(value), "--samples", "30",
                  "--duration", "0.5", "--levels", "0,0.2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("sampled states with V >=") == 2
    _one_line_error(svmpc_in_process("bench", "soundness", "--scenario", str(tiny), "--value", str(value), "--levels", "0,x",
                           cwd=tmp_path), "--levels")


def test_value_resolution_check_says_whether_the_zero_level_is_resolved(tmp_path, tiny):
    done = svmpc_in_process("value", "--scenario", str(tiny), "--out", str(tmp_path / "v.npz"), "--resolution-check",
                            cwd=tmp_path)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if "resolution check:" in line]
    assert len(lines) == 1 and "[9, 9, 6, 4]" in lines[0], (done.stdout, done.stderr)
    # the exit status follows the verdict: 0 resolved, 3 not (with a finer grid named)
    assert done.returncode == (0 if "is resolved" in lines[0] else 3), lines[0]
    if done.returncode == 3:
        assert "[33, 33, 24, 11]" in lines[0]
    assert (tmp_path / "v.npz").exists()  # the value itself is saved either way


def test_value_resolution_check_of_a_learned_value_is_refused(tmp_path, tiny):
    done = svmpc_in_process("value", "--scenario", str(tiny), "--learned", "--resolution-check", cwd=tmp_path)
    _one_line_error(done, "no grid")
