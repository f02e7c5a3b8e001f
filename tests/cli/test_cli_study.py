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
    assert "the value carries no certificate: certifying it first" in done.stdout  # a fresh value is checked first
    results = json.loads((out / "results.json").read_text())
    assert results["initial_states_from"].startswith("the certified set {V >= ")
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
    assert "reusing cache" in again.stdout and "certifying" not in again.stdout  # the certificate was kept


@pytest.mark.parametrize(
    "args, message",
    [
        (["study", "--scenario", "/no/such/file.toml"], "scenario file not found"),
        (["dubins", "--trials", "0"], "--trials must be an integer in [1,"),
        (["dubins", "--horizons", "ten"], "--horizons"),
        # found by a bad-input sweep: each was a traceback, a silent default or a silent wrong answer
        (["stress", "dubins", "--families", ","], "--families names no family"),
        (["value", "dubins", "--learned", "--minutes", "inf"], "--minutes"),
        (["value", "dubins", "--learned", "--time-horizon", "inf"], "--time-horizon"),
        (["run", "dubins", "--start=0,0,0,50"], "state v = 50 is outside its range"),
        (["verify", "dubins", "--eps", "1e-8"], "need N = 2,963,102,112 states a draw, more than 100,000"),
        (["verify", "dubins", "--beta", "1e-320"], "need N = 147,566 states a draw"),
        (["verify", "kuka-paper", "--volume-samples", "100000000000"], "--volume-samples"),  # was 8.7 TiB
        (["value", "kuka-paper", "--learned", "--minutes", "inf"], "--minutes"),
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


def test_a_value_that_no_level_certifies_is_refused_with_the_way_out(monkeypatch, coarse_dubins_value):
    """ensure_certified (study, stress, compare, sweep): certify an uncertified grid value, and when no
    level certifies, say that --no-certify runs uncertified; a certified or non-grid value is left alone."""
    import types

    from svmpc.cli import verify_commands
    from svmpc.errors import ConvergenceError
    from svmpc.safety import grid_certificate

    calls = []

    def no_level(*args, **kwargs):
        calls.append(args)
        raise ConvergenceError("no level certified: every level tried (0, 0.1) had failures under the safe policy")

    monkeypatch.setattr(verify_commands, "_certify_scenario", no_level)
    loaded = types.SimpleNamespace(source="s.toml")
    verify_commands.ensure_certified(loaded, types.SimpleNamespace(metadata={}), Path("v.npz"))  # not a grid value
    assert calls == []
    assert grid_certificate.certificate_of(coarse_dubins_value) is None
    with pytest.raises(ConvergenceError, match=r"no level certified.*; or run with --no-certify"):
        verify_commands.ensure_certified(loaded, coarse_dubins_value, Path("v.npz"))
    assert len(calls) == 1
    monkeypatch.setattr(grid_certificate, "certificate_of", lambda vf: object())  # certified already
    verify_commands.ensure_certified(loaded, coarse_dubins_value, Path("v.npz"))
    assert len(calls) == 1
