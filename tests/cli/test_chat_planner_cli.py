"""``svmpc dubins --command ... --planner-url URL --model NAME``: bad options, and a run on a stub server."""

import json

import pytest

from svmpc.tasks.stub_chat_server import Behaviour, StubChatServer
from shipped_files import REPO_ROOT
from cli_runner import svmpc_in_process

REPO = REPO_ROOT


@pytest.mark.parametrize("extra, message", [
    (["--planner-url", "ftp://127.0.0.1/v1", "--model", "m"], "--planner-url must be an http:// or https:// URL"),
    (["--planner-url", "http://127.0.0.1:9/v1", "--model", "m", "--planner-timeout", "-1"],
     "--planner-timeout must be in (0, 600] s"),
    (["--planner-url", "http://127.0.0.1:9/v1", "--model", "m", "--api-key-env", "SVMPC_TEST_NO_SUCH_KEY"],
     "environment variable SVMPC_TEST_NO_SUCH_KEY is not set"),
    (["--model", "m"], "--model and --api-key-env need --planner-url"),
])
def test_bad_planner_options_are_one_line_and_exit_2(tmp_path, extra, message):
    done = svmpc_in_process("run", "dubins", "--command", "go to the dock", *extra, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_issue_command_through_a_stub_model_server(tmp_path):
    key = "sk-cli-test-51d2"
    reply = '```json\n{"goal": "north_bay", "waypoints": ["dock"]}\n```'
    with StubChatServer([Behaviour(content=reply, delay=0.3)]) as server:
        done = svmpc_in_process("run", "dubins", "--command", "go to the dock, then the north bay", "--planner-url", server.base_url,
                      "--model", "stub", "--api-key-env", "SVMPC_TEST_KEY", "--timeout", "15",
                      "--cache", str(REPO / "cache"), "--out", str(tmp_path / "out"), cwd=tmp_path,
                      env={"SVMPC_TEST_KEY": key})
    assert done.returncode == 0, done.stderr
    assert "SV-MPC (20): planner: request 0 accepted after" in done.stdout
    assert "SV-MPC (20): arrived" in done.stdout
    text = (tmp_path / "out" / "task_rollout.json").read_text()
    assert key not in text and key not in done.stdout and key not in done.stderr
    result = json.loads(text)
    request = result["methods"]["SV-MPC (20)"]["planner_requests"][0]
    assert request["status"] == "accepted" and request["latency_s"] >= 0.3
    assert result["planner"]["api_key_set"] is True and not result["methods"]["SV-MPC (20)"]["failed"]
