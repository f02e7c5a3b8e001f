"""The arm's language-model planner against a stub model server on loopback (no outside network).

SV-MPC (the braking value) runs on the paper's iiwa (the shipped arm file kuka.toml, built as any
arm) with the planner in the background from the study's first initial state (the arm moving fast
towards the cylinder): whatever the server does, no
exception escapes, every bad reply is one counted rejection, the arm never enters the
cylinder nor leaves a joint limit, the loop keeps stepping while the server is slow, and the
API key is in no result.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shipped_files import REPO_ROOT
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_planner_run import run_arm_live_task, run_arm_planner_rollouts
from svmpc.studies.arm_rollout import draw_start
from svmpc.studies.arm_task_run import arm_workspace
from svmpc.tasks.arm_language_model_planner import ArmLanguageModelPlanner
from svmpc.tasks.arm_task_spec import arm_task_schema
from svmpc.tasks.background_planner import BackgroundPlanner
from svmpc.tasks.chat_completions_client import ChatCompletionsClient
from svmpc.tasks.stub_chat_server import DROP, OVERSIZE, STATUS, Behaviour, StubChatServer, closed_port_url

KEY = "sk-arm-test-77a1e"
KUKA = REPO_ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml"


@pytest.fixture(scope="module")
def arm():
    scenario = load_arm_scenario(KUKA)
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    return scenario, robot, braking, draw_start(scenario, robot, braking)


def _client(url: str, scenario, timeout: float = 0.25) -> ChatCompletionsClient:
    return ChatCompletionsClient(url, "stub-model", api_key=KEY, timeout=timeout, backoff=0.01,
                                 schema=arm_task_schema(tuple(scenario.place_positions())))


def _live(arm, script, deadline=3.0, client_timeout=2.0, timeout=0.3):  # generous: CI machines are busy
    scenario, robot, braking, x0 = arm

    def run(url):
        planner = ArmLanguageModelPlanner(_client(url, scenario, client_timeout), scenario.place_positions(),
                                          arm_workspace(scenario, robot))
        return run_arm_live_task("sv-mpc-braking", scenario, robot, braking, arm_settings(scenario),
                                 BackgroundPlanner(planner, deadline), "go to the shelf", x0, timeout,
                                 realtime=False)

    if script is None:
        return run(closed_port_url()), None
    with StubChatServer(script) as server:
        return run(server.base_url), server


GOOD = '{"goal": "shelf"}'
CASES = {
    "correct": ([Behaviour(content=GOOD)], 1, {}),
    "code_fence": ([Behaviour(content=f"```json\n{GOOD}\n```")], 1, {}),
    "coordinates_and_waypoint": ([Behaviour(content='{"goal": [0.42, 0.5, 0.6], "waypoints": ["tray"]}')], 1, {}),
    "prose": ([Behaviour(content=f"Here you go: {GOOD}")], 0, {}),
    "goal_in_the_cylinder": ([Behaviour(content='{"goal": [0.52, 0.0, 0.5]}')], 0, {}),
    "goal_out_of_reach": ([Behaviour(content='{"goal": [2.0, 0.0, 0.5]}')], 0, {}),
    "extreme_weights": ([Behaviour(content='{"goal": "shelf", "weights": {"terminal": 100000, "stop": 0}}')], 0, {}),
    "nan": ([Behaviour(content='{"goal": [NaN, 0.5, 0.5]}')], 0, {}),
    "oversize": ([Behaviour(OVERSIZE)], 0, {}),
    "429_then_success": ([Behaviour(STATUS, status=429, retry_after="0.05"), Behaviour(content=GOOD)], 1, {}),
    "500": ([Behaviour(STATUS, status=500)], 0, {}),
    "reply_after_the_timeout": ([Behaviour(content=GOOD, delay=0.6)], 0, {"client_timeout": 5.0, "deadline": 0.3}),
    "dropped_connection": ([Behaviour(DROP)], 0, {}),
    "server_down": (None, 0, {}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_svmpc_arm_stays_safe_and_counts_every_bad_reply(case, arm):
    script, accepted, options = CASES[case]
    run, _ = _live(arm, script, **options)
    assert run.result.success and not run.result.collided and run.result.min_distance >= 0.0
    assert len(run.requests) == 1
    request = run.requests[0]
    assert run.extras["accepted"] == accepted and run.extras["rejected"] == 1 - accepted
    assert request["status"] == ("accepted" if accepted else "rejected")
    assert (request["reason"] is None) == bool(accepted) and request["latency_s"] is not None
    if accepted:
        assert run.outcome.status in ("arrived", "timed out")
        assert run.extras["task_applied_step"] == request["settled_step"] >= 1
        assert run.extras["task"] == request["task"]
    else:
        assert run.outcome.status == "no task" and run.extras["task"]["label"].startswith("hold")
    assert KEY not in json.dumps({"requests": run.requests, "outcome": run.outcome.to_dict(),
                                  "extras": run.extras}, default=str)


def test_a_slow_server_does_not_slow_the_arm_loop(arm):
    delay = 1.0
    run, server = _live(arm, [Behaviour(content=GOOD, delay=delay)], deadline=3.0, client_timeout=5.0, timeout=0.3)
    assert run.requests[0]["status"] == "accepted" and run.requests[0]["latency_s"] >= delay
    walls = np.array(run.step_wall_s)
    applied = run.extras["task_applied_step"]
    waiting, after = walls[1: applied - 1], walls[applied:]  # the first interval holds the MPC's cold start
    stats = (f"{len(waiting)} steps waiting: median {np.median(waiting):.4f} s, max {waiting.max():.4f} s; "
             f"after: median {np.median(after):.4f} s")
    assert len(waiting) >= 10, stats  # the arm kept being controlled while the server thought
    assert waiting.max() < 0.5 * delay, stats  # no step waited for the server
    assert np.median(waiting) < 2.0 * np.median(after), stats  # as fast as once the reply is in (same run)
    assert run.result.success
    assert server.received[0]["headers"]["Authorization"] == f"Bearer {KEY}"
    assert server.received[0]["body"]["response_format"]["json_schema"]["schema"]["properties"]["goal"]


def test_the_baseline_gets_the_same_replies_replayed(arm):
    scenario, robot, braking, x0 = arm
    script = [Behaviour(content="prose, no task"), Behaviour(content=GOOD)]
    with StubChatServer(script) as server:
        runs = run_arm_planner_rollouts(scenario, robot, {"sv-mpc-braking": braking, "baseline": None},
                                        arm_settings(scenario), _client(server.base_url, scenario, 2.0),
                                        "go to the shelf", x0, 3.0, 0.2, realtime=False)  # generous: busy CI
    assert len(server.received) == 1  # asked once: the baseline's reply is the recorded one
    assert [run.requests[0]["status"] for run in runs.values()] == ["rejected", "rejected"]
    assert all(run.outcome.status == "no task" for run in runs.values())
    assert runs["sv-mpc-braking"].result.success
