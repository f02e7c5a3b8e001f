"""``svmpc compare``: end to end on a tiny grid scenario (and the paper's arm file, slow), and bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from shipped_files import REPO_ROOT, tiny_gusts_text
from cli_runner import svmpc_in_process

GUSTS = REPO_ROOT / "examples" / "dubins4d_gusts.toml"



def _check_outputs(out: Path, bounds: set[float], controllers: set[str], trials: int) -> dict:
    results = json.loads((out / "results.json").read_text())
    assert {(r["disturbance_bound"], r["controller"]) for r in results["table"]} == {
        (b, c) for b in bounds for c in controllers}
    for row in results["table"]:
        assert row["trials"] == trials and 0.0 <= row["success_rate"] <= 1.0
        assert row["solve_ms"]["median"] > 0.0 and row["smoothness"] >= 0.0
        assert (row["paired_vs_svmpc"] is None) == (row["controller"] == "sv-mpc") or row["failures"]
    assert len(results["initial_states"]) == trials
    assert {t["trial"] for t in results["trials"]} == set(range(trials))
    assert "| B | controller | success | referee: collisions / min clearance |" in (out / "table.md").read_text()
    assert (out / "compare.png").stat().st_size > 0
    return results


def test_compare_end_to_end_on_a_tiny_grid_scenario(tmp_path):
    (tmp_path / "gusts.toml").write_text(tiny_gusts_text())
    done = svmpc_in_process("compare", "--scenario", "gusts.toml", "--trials", "2", "--disturbance", "0,1", "--mismatch", "1",
                  "--controllers", "sv-mpc,baseline,lr-filter,cbf-filter-task", "--alpha", "3", "--workers", "1",
                  "--seed", "4", "--out", "out", "--no-certify", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = _check_outputs(tmp_path / "out", {0.0, 1.0}, {"sv-mpc", "baseline", "lr-filter", "cbf-filter-task"}, 2)
    for row in results["table"]:  # the referee judged every rollout (l along the continuous path), and sees more
        assert row["referee_failures"] >= row["failures"] and row["referee_min_clearance"] is not None
    assert results["config"]["seed"] == 4 and results["config"]["alpha"] == 3.0
    assert results["config"]["mismatch"] == 1.0 and "0.9 x the model's control box" in results["mismatch_text"]
    assert results["disturbance_unit"] == {"theta": 0.5, "v": 1.0}


@pytest.mark.slow
def test_compare_end_to_end_on_the_arm(tmp_path):
    kuka = REPO_ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"
    done = svmpc_in_process("compare", "--scenario", str(kuka), "--trials", "2", "--disturbance", "0,2", "--mismatch", "2", "--workers", "1",
                  "--out", "arm", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = _check_outputs(tmp_path / "arm", {0.0, 2.0}, {"sv-mpc", "baseline", "lr-filter", "cbf-filter"}, 2)
    assert "masses and inertias x 1.2" in results["mismatch_text"]


@pytest.mark.parametrize("args, fragment", [
    (("--controllers", "sv-mpc,pid"), "--controllers"),
    (("--disturbance", "0,-1"), "--disturbance"),
    (("--disturbance", "0,nan"), "--disturbance"),
    (("--disturbance", "inf"), "--disturbance"),
    (("--alpha", "0"), "--alpha"),
    (("--alpha", "-2"), "--alpha"),
    (("--mismatch", "nan"), "--mismatch"),
])
def test_compare_bad_input_is_one_line(tmp_path, monkeypatch, capsys, args, fragment):
    (tmp_path / "gusts.toml").write_text(tiny_gusts_text())
    status, stderr = _main_in_process(["compare", "--scenario", "gusts.toml", *args, "--out", "out"], tmp_path,
                                      monkeypatch, capsys)
    assert status == 2, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and fragment in lines[0], lines
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()  # refused before any work


def test_compare_needs_a_disturbance_table_for_nonzero_bounds(tmp_path, monkeypatch, capsys):
    (tmp_path / "calm.toml").write_text(tiny_gusts_text(**{"theta = 0.5": "theta = 0.0", "v = 1.0": "v = 0.0"}))
    status, stderr = _main_in_process(["compare", "--scenario", "calm.toml", "--disturbance", "0,1"], tmp_path,
                                      monkeypatch, capsys)
    assert status == 2 and "unit of --disturbance" in stderr


def _main_in_process(args: list[str], cwd: Path, monkeypatch, capsys) -> tuple[int, str]:
    """``svmpc ARGS`` in this process (the import cost paid once): exit status and stderr."""
    from svmpc.cli import main

    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["svmpc", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code, capsys.readouterr().err
