"""``svmpc run --scenario F`` (planar and arm files) with ``--command ... --planner-url URL --model NAME``.

Bad options are one line and exit 2 (in-process, before any computation); the arm command runs
on a stub model server in-process; the generic-scenario command end to end (a subprocess that
computes a tiny value function) is slow.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from svmpc.tasks.stub_chat_server import Behaviour, StubChatServer
from shipped_files import REPO_ROOT

REPO = REPO_ROOT
EXAMPLE = REPO / "examples" / "dubins4d.toml"
KUKA = str(REPO / "svmpc" / "config" / "scenarios" / "kuka_paper.toml")
KEY = "sk-paths-test-0b7e"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    text = EXAMPLE.read_text().replace("shape = [31, 31, 24, 11]", "shape = [17, 17, 12, 6]")
    path = tmp_path_factory.mktemp("scenario") / "tiny.toml"
    path.write_text(text)
    return path


URL = "http://127.0.0.1:9/v1"
BAD = [
    (["run", "--scenario", KUKA, "--command", "go to the shelf"], "needs --planner-url URL --model NAME"),
    (["run", "--scenario", KUKA, "--command", "go", "--planner-url", URL, "--model", "m", "--goal", "shelf"],
     "give one of --goal, --task or --command"),
    (["run", "--scenario", KUKA, "--planner-url", URL, "--model", "m"], "--planner-url needs --command TEXT"),
    (["run", "--scenario", KUKA, "--command", "go", "--planner-url", URL], "--planner-url needs --model NAME"),
    (["run", "--scenario", KUKA, "--command", "go", "--planner-url", URL, "--model", "m", "--timeout", "1e9"],
     "--timeout must be in"),
    (["run", "--scenario", KUKA, "--command", "go", "--planner-url", URL, "--model", "m", "--planner-timeout", "0"],
     "--planner-timeout must be in (0, 600] s"),
    (["run", "--scenario", KUKA, "--model", "m"], "--model and --api-key-env need --planner-url"),
    (["run", "--scenario", KUKA, "--timeout", "3"], "--timeout needs --goal, --task or --command"),
    (["run", "--scenario", "TINY", "--command", "go", "--planner-url", "ftp://h/v1", "--model", "m"],
     "--planner-url must be an http:// or https:// URL"),
    (["run", "--scenario", "TINY", "--api-key-env", "K"], "--model and --api-key-env need --planner-url"),
    (["run", "--scenario", "TINY", "--planner-url", URL, "--model", "m"], "--planner-url needs --command TEXT"),
    (["run", "--scenario", "TINY", "--command", "go", "--planner-url", URL, "--model", "m", "--api-key-env",
      "SVMPC_TEST_NO_SUCH_KEY"], "environment variable SVMPC_TEST_NO_SUCH_KEY is not set"),
    (["run", "--scenario", "TINY", "--command", "go", "--task", "t.json", "--planner-url", URL, "--model", "m"],
     "give either --task or --command"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[f"{Path(a[2]).stem}: {m}" for a, m in BAD])
def test_bad_planner_options_are_one_line_and_exit_2(args, message, tiny, tmp_path, svmpc_main):
    args = [str(tiny) if a == "TINY" else a for a in args] + ["--out", str(tmp_path / "out")]
    code, _, err = svmpc_main(args, tmp_path)
    assert code == 2, err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_arm_command_through_a_stub_model_server(tmp_path, monkeypatch, svmpc_main):
    monkeypatch.setenv("SVMPC_TEST_KEY", KEY)
    reply = '```json\n{"goal": "shelf", "waypoints": ["tray"]}\n```'
    with StubChatServer([Behaviour(content=reply, delay=0.2)]) as server:
        code, out, err = svmpc_main(
            ["run", "--scenario", KUKA, "--command", "go to the tray, then the shelf", "--planner-url",
             server.base_url, "--model", "stub", "--api-key-env", "SVMPC_TEST_KEY", "--timeout", "0.3",
             "--out", str(tmp_path / "out")], tmp_path)
    assert code == 0, err
    assert "sv-mpc-braking: planner: request 0 accepted after" in out and "baseline: planner: request 0" in out
    text = (tmp_path / "out" / "task_rollout.json").read_text()
    assert KEY not in text and KEY not in out and KEY not in err
    result = json.loads(text)
    assert result["planner"]["api_key_set"] is True and result["planner"]["api_key_env"] == "SVMPC_TEST_KEY"
    svmpc = result["methods"]["sv-mpc-braking"]
    request = svmpc["planner_requests"][0]
    assert request["status"] == "accepted" and request["latency_s"] >= 0.2
    assert request["task"]["goal"] == "shelf" and request["task"]["waypoints"] == ["tray"]
    assert not svmpc["failed"] and svmpc["task_applied_step"] == request["settled_step"]
    prompt = server.received[0]["body"]["messages"][1]["content"]
    assert "shelf: [0.42, 0.52, 0.55]" in prompt and "radius 0.15 m" in prompt


def test_arm_command_with_only_bad_replies_is_refused_after_writing_results(tmp_path, svmpc_main):
    with StubChatServer([Behaviour(content='{"goal": [0.52, 0.0, 0.5]}')]) as server:  # inside the cylinder
        code, out, err = svmpc_main(
            ["run", "--scenario", KUKA, "--command", "go into the post", "--planner-url", server.base_url,
             "--model", "stub", "--value", "none", "--out", str(tmp_path / "out")], tmp_path)
    assert code == 2 and "refused: the planner gave no valid task" in err and "inside the obstacle" in err
    assert len(err.strip().splitlines()) == 1
    result = json.loads((tmp_path / "out" / "task_rollout.json").read_text())
    assert list(result["methods"]) == ["baseline"] and result["methods"]["baseline"]["planner_rejected"] == 1


@pytest.mark.slow
def test_generic_scenario_command_through_a_stub_model_server(tmp_path, tiny):
    reply = '{"goal": "west_gate"}'
    with StubChatServer([Behaviour(content=reply, delay=0.2)]) as server:
        done = subprocess.run(
            [sys.executable, "-c", "from svmpc.cli import main; main()", "run", "--scenario", str(tiny),
             "--command", "go to the west gate", "--planner-url", server.base_url, "--model", "stub",
             "--api-key-env", "SVMPC_TEST_KEY", "--timeout", "10", "--cache", str(tmp_path / "cache"),
             "--out", str(tmp_path / "out")],
            cwd=tmp_path, capture_output=True, text=True, timeout=600, env={**os.environ, "SVMPC_TEST_KEY": KEY})
    assert done.returncode == 0, done.stderr
    assert "SV-MPC (20): planner: request 0 accepted after" in done.stdout
    text = (tmp_path / "out" / "task_rollout.json").read_text()
    assert KEY not in text and KEY not in done.stdout and KEY not in done.stderr
    result = json.loads(text)
    assert result["scenario"]["name"] == "dubins-mixed" and result["planner"]["api_key_set"] is True
    method = result["methods"]["SV-MPC (20)"]
    assert method["planner_requests"][0]["status"] == "accepted" and not method["failed"]
    prompt = server.received[0]["body"]["messages"][1]["content"]
    assert "- dock: [4, 0]" in prompt and "- west_gate: [-4, 0]" in prompt and "How to answer" in prompt


def test_generic_prompt_section_names_the_landmarks_inside_an_obstacle(tiny):
    from svmpc.scenarios import load_scenario
    from svmpc.studies.planner_rollouts import landmarks_in_failure
    from svmpc.tasks.planner_prompts import MAX_SECTION_CHARS, scenario_prompt_section

    dead_end = load_scenario(REPO / "svmpc" / "config" / "scenarios" / "dubins_dead_end.toml")
    assert landmarks_in_failure(dead_end, dead_end.landmark_positions()) == ("east_wall",)
    mixed = load_scenario(tiny)
    landmarks = {**mixed.landmark_positions(), "in_disc": (-2.5, -1.5), "outside": (9.0, 0.0)}
    blocked = landmarks_in_failure(mixed, landmarks)
    assert blocked == ("in_disc", "outside")  # the arena's walls are part of the failure set
    section = scenario_prompt_section("not-shipped", landmarks, blocked, "The robot (a dubins4d)")
    assert "- in_disc: blocked (inside an obstacle" in section and "- dock\n" in section
    assert len(section) < MAX_SECTION_CHARS
    assert section.startswith("The robot (a dubins4d) drives") and '"go to the dock" -> {"goal": "dock"}' in section


def test_the_dry_run_server_answers_every_request_with_its_reply():
    from svmpc.tasks.chat_completions_client import ChatCompletionsClient

    server = subprocess.Popen([sys.executable, "-m", "svmpc.tasks.stub_chat_server", "--reply", '{"goal": "shelf"}',
                               "--port", "0"], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        line = server.stdout.readline()
        url = line.split(" at ")[1].split()[0]
        client = ChatCompletionsClient(url, "stub", timeout=5.0)
        assert client("a") == client("b") == '{"goal": "shelf"}'
    finally:
        server.terminate()
        server.wait(timeout=10)
