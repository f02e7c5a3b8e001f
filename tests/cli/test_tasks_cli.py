"""``svmpc run dubins --task/--command`` and ``svmpc stress dubins``: errors are one line, exit 2."""

import json

import pytest

from svmpc.safety.scenario_value import cached_value_path
from svmpc.scenarios.shipped import load_shipped
from shipped_files import REPO_ROOT
from cli_runner import svmpc_in_process

REPO_CACHE = REPO_ROOT / "cache"


@pytest.mark.parametrize("args, message", [
    (["run", "dubins", "--command", "go to mars"], "names no known landmark: 'go to mars'"),
    (["run", "dubins", "--task", "missing.json"], "task file not found"),
    (["run", "dubins", "--task", "bad.json"], "bad.json: unknown field(s) speed"),
    (["run", "dubins", "--task", "bad.json", "--command", "go to the dock"], "either --task or --command"),
    (["run", "dubins", "--command", "go to the dock", "--start", "1,2,3"], "--start: expected 4 finite numbers"),
    (["stress", "dubins", "--trials", "0"], "--trials must be an integer in [1,"),
    (["run", "dubins", "--command", "go to the dock", "--timeout", "0"], "--timeout must be in (0, 3600] s"),
    (["run", "dubins", "--command", "go to the dock", "--timeout", "5", "--steps", "9"], "either --steps or"),
    (["run", "dubins", "--command", "go to mars"], "refused: command names no known landmark"),
])
def test_task_command_errors(tmp_path, args, message):
    (tmp_path / "bad.json").write_text('{"goal": "dock", "speed": 9}')
    done = svmpc_in_process(*args, "--cache", str(tmp_path / "no-cache"), cwd=tmp_path) if args[0] == "stress" \
        else svmpc_in_process(*args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_task_file_rollout(tmp_path):
    scenario = load_shipped("dubins")
    if not cached_value_path(scenario, REPO_CACHE).exists():
        pytest.skip("the default value function is not cached (svmpc value dubins)")
    (tmp_path / "t.toml").write_text('goal = "north_bay"\nwaypoints = [[3.0, -3.5]]\n')
    done = svmpc_in_process("run", "dubins", "--task", "t.toml", "--start", "3.5,-4,1.57,0.5", "--steps", "50",
                  "--cache", str(REPO_CACHE), "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "task_rollout.json").read_text())
    assert summary["task"]["goal"] == "north_bay" and summary["steps"] == 50
    assert set(summary["methods"]) == {"SV-MPC (20)", "Baseline (20)"}
    assert (tmp_path / "out" / "task_rollout.png").stat().st_size > 10_000


def test_issue_command_arrives_at_the_west_gate_and_stops(tmp_path):
    scenario = load_shipped("dubins")
    if not cached_value_path(scenario, REPO_CACHE).exists():
        pytest.skip("the default value function is not cached (svmpc value dubins)")
    done = svmpc_in_process("run", "dubins", "--command", "go to the north bay, then the west gate", "--cache", str(REPO_CACHE),
                  "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "task_rollout.json").read_text())
    run = summary["methods"]["SV-MPC (20)"]
    assert run["outcome"]["status"] == "arrived" and not run["failed"]
    assert run["targets_pursued"][-1] == [-4.0, 0.0] and [0.0, 4.0] in run["targets_pursued"]
    assert run["outcome"]["final_speed"] <= 0.1 and run["outcome"]["remaining_distance"] <= 0.3
    assert "SV-MPC (20): arrived in" in done.stdout
