"""Command-line options, output paths, worker counts and signals under hostile use (issue 18).

Case 5 (``--out`` checked before computing), case 7 (``--trials``, ``--seed``, ``--horizons``),
case 8 (``--workers`` capped) and case 9 (SIGTERM/SIGINT during an artifact write).  Every
refusal is one line on stderr with exit status 2, before anything is computed.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from svmpc.cli import main
from svmpc.cli.option_values import parse_horizons
from svmpc.config import limits
from svmpc.errors import ConfigError
from shipped_files import REPO_ROOT

REPO = REPO_ROOT


def _run(monkeypatch, capsys, *args):
    monkeypatch.setattr(sys, "argv", ["svmpc", *map(str, args)])
    with pytest.raises(SystemExit) as info:
        main()
    out, err = capsys.readouterr()
    return info.value.code, out, err


def _refused(monkeypatch, capsys, *args, fragment=""):
    code, out, err = _run(monkeypatch, capsys, *args)
    assert code == 2, (out, err)
    assert err.startswith("svmpc: error:") and err.count("\n") == 1 and fragment in err, err
    return err


@pytest.fixture()
def no_computation(monkeypatch):
    """Any value solve or study run fails the test: refusals must come first."""
    from svmpc.safety import scenario_value

    def forbidden(*args, **kwargs):
        raise AssertionError("computed before the refusal")

    for module, name in ((scenario_value, "compute_value"), (scenario_value, "resolve_value")):
        monkeypatch.setattr(module, name, forbidden)


# ---------------------------------------------------------------- case 5: --out
def test_out_to_an_existing_directory_is_refused_before_computing(monkeypatch, capsys, tmp_path, no_computation):
    _refused(monkeypatch, capsys, "value", "dubins", "--out", tmp_path, fragment="is a directory")


def test_out_under_a_file_is_refused_before_computing(monkeypatch, capsys, tmp_path, no_computation):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _refused(monkeypatch, capsys, "value", "dubins", "--out", blocker / "v.npz", fragment="not a directory")
    _refused(monkeypatch, capsys, "value", "--scenario", REPO / "examples/unicycle3d.toml", "--out",
             blocker / "sub" / "v.npz", fragment="not a directory")
    _refused(monkeypatch, capsys, "study", "--scenario", REPO / "examples/unicycle3d.toml", "--out", blocker,
             fragment="not a directory")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_out_in_a_read_only_directory_is_refused_before_computing(monkeypatch, capsys, tmp_path, no_computation):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        _refused(monkeypatch, capsys, "value", "dubins", "--out", folder / "v.npz", fragment="cannot write")
    finally:
        folder.chmod(0o755)


def test_unwritable_folder_is_reported_in_one_line(monkeypatch, tmp_path):
    """The probe that finds a read-only folder (or file system), simulated for root."""
    import tempfile

    from svmpc.cli import output_paths

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(ConfigError, match="cannot write in .*Permission denied"):
        output_paths.check_output_file(tmp_path / "v.npz")


def test_a_writable_out_path_passes_and_leaves_no_probe(tmp_path):
    from svmpc.cli.output_paths import check_output_dir, check_output_file

    check_output_file(tmp_path / "new" / "deeper" / "v.npz")
    check_output_dir(tmp_path / "runs")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- case 7: --trials, --seed, --horizons
@pytest.mark.parametrize("args, fragment", [
    (["dubins", "--trials", "1000000000"], f"{limits.MAX_TRIALS:,}"),
    (["dubins", "--trials", "0"], "--trials"),
    (["dubins", "--trials", "1e30"], "--trials"),
    (["dubins", "--seed", "-1"], "--seed"),
    (["dubins", "--seed", str(2**64)], "--seed"),
    (["dubins", "--horizons", "10,,20"], "empty item"),
    (["dubins", "--horizons", "10,10"], "duplicate"),
    (["dubins", "--horizons", "99999999999999999999"], "not an integer in"),
    (["dubins", "--horizons", "1"], "--horizons"),
    (["study", "--scenario", REPO / "examples/unicycle3d.toml", "--horizons", "10,,20"], "empty item"),
    (["study", "--scenario", REPO / "examples/unicycle3d.toml", "--trials", "1000000000"], "--trials"),
    (["stress", "--scenario", REPO / "examples/unicycle3d.toml", "--seed", "-1"], "--seed"),
    (["stress", "dubins", "--trials", "1000000000"], "--trials"),
    (["stress", "dubins", "--horizon", "99999999"], "--horizon"),
    (["run", "--scenario", REPO / "examples/unicycle3d.toml", "--steps", "100000000"], "--steps"),
    (["bench", "mpc", "--horizons", "10,10"], "duplicate"),
    (["run", "dubins", "--command", "go to the dock", "--horizon", "5000"], "--horizon"),
    (["kuka", "--trials", "1000000000"], "--trials"),
    (["dubins", "--workers", "-3"], "--workers"),
])
def test_bad_option_values_are_one_line_before_any_work(monkeypatch, capsys, no_computation, args, fragment):
    _refused(monkeypatch, capsys, *args, fragment=fragment)


def test_one_horizon_parser_for_every_command():
    from svmpc.cli import bench_commands, scenario_commands

    assert not hasattr(bench_commands, "_parse_horizons") and not hasattr(scenario_commands, "_parse_horizons")
    assert parse_horizons("10, 20,40") == (10, 20, 40)
    for text in ("", "10,", ",10", "10,,20", "10,10", "ten", "1e3", "-5", str(limits.MAX_HORIZON + 1)):
        with pytest.raises(ConfigError):
            parse_horizons(text)


# ---------------------------------------------------------------- case 8: --workers
def test_workers_are_capped_at_the_jobs_and_cores_with_a_note():
    notes = []
    cores = os.cpu_count() or 1
    assert limits.resolve_workers(4, 2, notes.append) == min(2, cores)
    assert len(notes) == 1 and "capped at" in notes[0] and "\n" not in notes[0]
    notes.clear()
    assert limits.resolve_workers(10_000, 10**6, notes.append) == cores and "cores" in notes[0]
    notes.clear()
    assert limits.resolve_workers(0, 10**6, notes.append) == cores and notes == []  # 0: one per core
    assert limits.resolve_workers(1, 10, notes.append) == 1 and notes == []
    with pytest.raises(ConfigError):
        limits.resolve_workers(-1, 10, notes.append)


def test_study_command_caps_workers_at_its_jobs(monkeypatch, capsys, tmp_path):
    from svmpc.safety import scenario_value

    def stop(*args, **kwargs):
        raise ConfigError("stopped before the value")

    monkeypatch.setattr(scenario_value, "resolve_value", stop)
    code, out, err = _run(monkeypatch, capsys, "study", "--scenario", REPO / "examples/unicycle3d.toml",
                          "--trials", "1", "--horizons", "10", "--workers", "4", "--out", tmp_path / "o")
    assert code == 2 and "stopped before the value" in err
    expected = min(2, os.cpu_count() or 1)
    assert f"--workers 4 capped at {expected}" in out and f"{expected} workers" in out


# ---------------------------------------------------------------- case 9: signals during an artifact write
SLOW_WRITE = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from svmpc.atomic_files import write_atomically
    from svmpc.cli.app import app

    @app.command("slow-write")
    def slow_write(path: Path) -> None:
        def write(temporary):
            with open(temporary, "w") as handle:
                handle.write("half of an artifact")
            print("writing", flush=True)
            time.sleep(60)
        write_atomically(path, write)

    from svmpc.cli import main
    main()
""")


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_a_write_removes_the_temporary_and_says_interrupted(tmp_path, signum, status):
    script = tmp_path / "slow.py"
    script.write_text(SLOW_WRITE)
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    process = subprocess.Popen([sys.executable, str(script), "slow-write", str(out / "v.npz")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert process.stdout.readline().strip() == "writing"
        assert len(list(out.iterdir())) == 1  # the temporary file exists now
        process.send_signal(signum)
        _, err = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == status
    assert err == f"svmpc: interrupted ({signal.Signals(signum).name})\n"
    assert list(out.iterdir()) == []


def test_temporaries_of_dead_writers_are_swept(tmp_path):
    from svmpc.atomic_files import TEMPORARY_MARK, write_text_atomic

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".r.json{TEMPORARY_MARK}{dead.pid}-abc.tmp"
    stale.write_text("half")
    live = tmp_path / f".r.json{TEMPORARY_MARK}{os.getpid()}-xyz.tmp"  # a write in progress: kept
    live.write_text("half")
    foreign = tmp_path / ".r.json.other.tmp"  # not of our naming: kept
    foreign.write_text("x")
    time.sleep(0)
    write_text_atomic(tmp_path / "r.json", "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, foreign.name, "r.json"])


@pytest.mark.parametrize("args", [
    ["value", "kuka", "--learned", "--out", "OUT"],
    ["value", "dubins", "--learned", "--out", "OUT"],
    ["value", "--scenario", str(REPO / "examples" / "unicycle3d.toml"), "--learned", "--out", "OUT"],
])
def test_learned_training_checks_its_output_before_training(tmp_path, args):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder belongs")
    target = str(blocker / "sub") if args[-1] == "OUT" else str(blocker / "field.npz")
    done = subprocess.run([sys.executable, "-c", "from svmpc.cli import main; main()", *args[:-1], target],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "--out" in lines[0]
