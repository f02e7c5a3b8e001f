"""``svmpc value --devices N``, ``[value] devices`` and the two-process launch (jax.distributed, gloo).

The sharded runs are real subprocesses: the CLI must set XLA_FLAGS and start jax.distributed
before JAX starts, which this test process has long done.  The values are compared with the
one-device value of the same file, computed here.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_runner import svmpc_in_process
from shipped_files import REPO_ROOT

TINY = """name = "tiny-sharded"
[system]
kind = "dubins4d"
[arena]
x_min = -5.0
x_max = 5.0
y_min = -5.0
y_max = 5.0
[[obstacles]]
kind = "disc"
center = [0.5, 0.0]
radius = 1.2
[task]
goal = [4.0, 0.0]
duration = 1.0
time_step = 0.01
[value_grid]
shape = [8, 9, 8, 5]
max_time = 0.3
"""
LAUNCH = "import sys; sys.argv[0] = 'svmpc'; from svmpc.cli import main; main()"


def _svmpc(*args: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    environment = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    environment.update(PYTHONPATH=str(REPO_ROOT), JAX_PLATFORMS="cpu", **(env or {}))
    return subprocess.Popen([sys.executable, "-c", LAUNCH, *args], cwd=cwd, env=environment,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("devices") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def single_device(scenario) -> np.ndarray:
    from svmpc.safety.scenario_value import compute_value
    from svmpc.scenarios import load_scenario

    return compute_value(load_scenario(scenario), progress=False, allow_unconverged=True).values


def _values(path: Path) -> np.ndarray:
    with np.load(path) as data:
        return np.asarray(data["values"], dtype=np.float64)


def test_value_on_two_forced_cpu_devices_equals_one_device(scenario, single_device):
    out = scenario.parent / "two.npz"
    run = _svmpc("value", "--scenario", str(scenario), "--devices", "2", "--allow-unconverged", "--out", str(out),
                 cwd=scenario.parent)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 0, stderr
    assert "sharded over 2 devices" in stdout
    assert np.max(np.abs(_values(out) - single_device)) <= 1e-5


def test_two_processes_through_jax_distributed_equal_one_device(scenario, single_device):
    out = scenario.parent / "distributed.npz"
    coordinator = f"127.0.0.1:{_free_port()}"
    common = ("value", "--scenario", str(scenario), "--devices", "2", "--allow-unconverged", "--out", str(out))
    runs = [_svmpc(*common, cwd=scenario.parent, env={"SVMPC_COORDINATOR": coordinator,
                                                      "SVMPC_NUM_PROCESSES": "2", "SVMPC_PROCESS_ID": str(i)})
            for i in (0, 1)]
    answers = []
    try:
        answers = [run.communicate(timeout=150) for run in runs]
    finally:
        for run in runs:
            if run.poll() is None:
                run.kill()
    for run, (stdout, stderr) in zip(runs, answers):
        assert run.returncode == 0, stderr[-2000:]
    assert "sharded over 2 devices in 2 processes" in answers[0][0]
    assert "process 1 of 2: done" in answers[1][0]
    assert np.max(np.abs(_values(out) - single_device)) <= 1e-5


@pytest.mark.parametrize("args, message", [
    (("--devices", "3"), "3 devices do not divide the leading grid axis (px, 8 nodes)"),
    (("--devices", "0"), "--devices must be an integer in [1, 1,024]"),
    (("--num-processes", "2"), "needs --coordinator HOST:PORT"),
    (("--devices", "2", "--learned"), "--learned trains on one device"),
])
def test_bad_device_options_are_refused_in_one_line(scenario, args, message):
    done = svmpc_in_process("value", "--scenario", str(scenario), "--out", str(scenario.parent / "x.npz"), *args,
                            cwd=scenario.parent)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (scenario.parent / "x.npz").exists()


@pytest.mark.parametrize("table, message", [
    ("[value]\ndevices = 3\n", "value.devices: 3 devices do not divide the leading value_grid axis (8 nodes)"),
    ("[value]\ndevices = 0\n", "value.devices: must be >= 1"),
    ("[value]\ndevices = 2000\n", "value.devices: must be <= 1,024"),
    ("[value]\ndevices = true\n", "value.devices: expected an integer"),
    ("[value]\nnodes = 2\n", "nodes"),
])
def test_bad_value_tables_are_refused_in_one_line(tmp_path, table, message):
    path = tmp_path / "bad.toml"
    path.write_text(TINY + table)
    done = svmpc_in_process("value", "--scenario", str(path), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_a_value_table_leaves_the_safety_hash_and_the_record_of_other_files_alone(tmp_path):
    from svmpc.scenarios import load_scenario

    plain, sharded = tmp_path / "plain.toml", tmp_path / "sharded.toml"
    plain.write_text(TINY)
    sharded.write_text(TINY + "[value]\ndevices = 2\n")
    one, two = load_scenario(plain), load_scenario(sharded)
    assert one.safety_hash() == two.safety_hash() and two.value_solve.devices == 2
    assert "value" not in one.to_dict() and two.to_dict()["value"] == {"devices": 2}


def test_a_run_that_computes_a_missing_value_solves_it_on_the_devices_there_are(tmp_path):
    """Only ``svmpc value`` asks XLA for CPU devices before JAX starts: a run or a study that must compute a
    value whose file says ``[value] devices = 2`` solves it on this process's one device, and says so."""
    import jax

    from svmpc.safety.scenario_value import devices_here
    from svmpc.scenarios import load_scenario

    path = tmp_path / "sharded.toml"
    path.write_text(TINY + "[value]\ndevices = 2\n")
    said: list[str] = []
    assert len(jax.devices()) == 1  # the test process: no forced host devices
    assert devices_here(load_scenario(path), said.append) == 1
    assert len(said) == 1 and "[value] devices = 2, but JAX sees 1 device(s) here: solving on one" in said[0]
