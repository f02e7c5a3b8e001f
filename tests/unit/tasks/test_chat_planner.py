"""The chat-completions planner against a stub model server on loopback (no outside network).

Client-level cases check each server behaviour's reply or error; loop-level cases run SV-MPC
with the planner in the background on the coarse grid and check that no exception escapes,
every bad reply is a counted rejection, the robot stays safe, a slow server does not slow the
control loop, and the API key appears in no log or result.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.studies.scenario_study import Method
from svmpc.studies.planner_rollouts import run_planner_method
from svmpc.tasks import LanguageModelPlanner, TaskError, task_spec_schema
from svmpc.tasks.chat_completions_client import (
    ChatCompletionsClient,
    ChatCompletionsError,
    check_planner_timeout,
    check_planner_url,
    read_api_key,
)
from svmpc.tasks.planner_prompts import MAX_SECTION_CHARS, SCENARIO_NOTES, scenario_prompt_section
from svmpc.tasks.stub_chat_server import (
    DROP,
    NO_STRUCTURED,
    OVERSIZE,
    STATUS,
    Behaviour,
    StubChatServer,
    closed_port_url,
)

KEY = "sk-test-4f9d1c0ffee"
LANDMARKS = {"dock": (4.0, 0.0), "north_bay": (0.0, 4.0), "pillar": (0.0, 0.0)}
GOOD = '{"goal": "north_bay", "waypoints": ["dock"]}'


def _client(url: str, **kw) -> ChatCompletionsClient:
    kw.setdefault("backoff", 0.01)
    return ChatCompletionsClient(url, "stub-model", api_key=KEY, schema=task_spec_schema(), **kw)


def _plan(script, **kw):
    with StubChatServer(script) as server:
        client = _client(server.base_url, **kw)
        planner = LanguageModelPlanner(client, LANDMARKS)
        try:
            return planner.plan("go to the dock, then the north bay"), client, server
        except TaskError as exc:
            return exc, client, server


# ---------------------------------------------------------------- the client
def test_correct_json_with_structured_output_and_key_header():
    spec, client, server = _plan([Behaviour(content=GOOD)])
    assert spec.goal.landmark == "north_bay" and [t.landmark for t in spec.waypoints] == ["dock"]
    sent = server.received[0]
    assert sent["path"] == "/v1/chat/completions"
    assert sent["headers"]["Authorization"] == f"Bearer {KEY}"
    assert sent["body"]["model"] == "stub-model"
    assert sent["body"]["response_format"]["json_schema"]["schema"] == task_spec_schema()
    assert KEY not in repr(client)


def test_json_in_a_code_fence_is_accepted():
    spec, _, _ = _plan([Behaviour(content=f"```json\n{GOOD}\n```")])
    assert spec.goal.landmark == "north_bay"


@pytest.mark.parametrize("script, reason, timeout", [  # only the slow reply's case is about the timeout:
    ([Behaviour(content=f"Sure! Here is the task: {GOOD}")], "no prose", 10.0),  # the others leave a loaded
    ([Behaviour(OVERSIZE)], "too large", 10.0),  # machine time to answer
    ([Behaviour(STATUS, status=500)] * 3, "HTTP 500", 10.0),
    ([Behaviour(DROP)] * 3, "connection dropped", 10.0),
    ([Behaviour(content=GOOD, delay=1.0)], "no reply within 0.2 s", 0.2),
    ([Behaviour(content='{"goal": [0, 0], "ignore_safety": true}')], "ignore_safety", 10.0),
])
def test_bad_replies_are_task_errors(script, reason, timeout):
    error, _, _ = _plan(script, timeout=timeout)
    assert isinstance(error, TaskError) and reason in str(error)


def test_429_then_success_honours_retry_after_within_the_cap():
    waits = []
    with StubChatServer([Behaviour(STATUS, status=429, retry_after="120"), Behaviour(content=GOOD)]) as server:
        client = _client(server.base_url, sleep=waits.append, max_backoff=0.5)
        assert json.loads(client("prompt")) == json.loads(GOOD)
    assert waits == [0.5] and client.last.statuses == [429, 200]


def test_server_without_structured_output_falls_back_to_text():
    spec, client, server = _plan([Behaviour(NO_STRUCTURED, content=f"```\n{GOOD}\n```")])
    assert spec.goal.landmark == "north_bay" and client.structured is False
    assert "response_format" in server.received[0]["body"] and "response_format" not in server.received[1]["body"]


def test_server_down_and_an_echoed_key_are_redacted_errors():
    with pytest.raises(ChatCompletionsError, match="cannot reach"):
        _client(closed_port_url())("prompt")
    with StubChatServer([Behaviour(STATUS, status=401, content=f"bad key {KEY}")]) as server:
        with pytest.raises(ChatCompletionsError) as caught:
            _client(server.base_url)("prompt")
    assert "401" in str(caught.value) and KEY not in str(caught.value) and "***" in str(caught.value)


def test_bad_options_are_config_errors():
    for url in ("ftp://host/v1", "localhost:8080", "http:///v1", ""):
        with pytest.raises(ConfigError):
            check_planner_url(url)
    for timeout in (-1.0, 0.0, float("nan"), float("inf"), 1e9):
        with pytest.raises(ConfigError):
            check_planner_timeout(timeout)
    with pytest.raises(ConfigError, match="MY_KEY is not set"):
        read_api_key("MY_KEY", environ={})
    assert read_api_key(None, environ={}) is None
    assert read_api_key(None, environ={"OPENAI_API_KEY": KEY}) == KEY


def test_prompt_sections_are_short_and_name_every_landmark(coarse_dubins_scenario):
    for name in SCENARIO_NOTES:
        assert len(scenario_prompt_section(name, {})) < MAX_SECTION_CHARS
    section = scenario_prompt_section(coarse_dubins_scenario.name, coarse_dubins_scenario.landmark_positions())
    assert all(name in section for name in coarse_dubins_scenario.landmark_positions())
    assert len(section) < MAX_SECTION_CHARS


# ---------------------------------------------------------------- the control loop
START = np.array([2.4, -1.0, 0.0, 1.0])

CASES = {
    "correct": ([Behaviour(content='{"goal": "dock"}')], 1, {}),
    "code_fence": ([Behaviour(content='```json\n{"goal": "dock"}\n```')], 1, {}),
    "prose": ([Behaviour(content='Go to {"goal": "dock"}')], 0, {}),
    "goal_in_obstacle": ([Behaviour(content='{"goal": "pillar"}')], 1, {}),
    "extreme_weights": ([Behaviour(content='{"goal": [4.9, -4.9], "weights": {"distance": 100000, '
                                           '"terminal": 100000, "control": 0.00001, "heading": 0}}')], 1, {}),
    "oversize": ([Behaviour(OVERSIZE)], 0, {}),
    "429_then_success": ([Behaviour(STATUS, status=429, retry_after="0.05"), Behaviour(content='{"goal": "dock"}')],
                         1, {}),
    "500": ([Behaviour(STATUS, status=500)], 0, {}),
    "reply_after_the_timeout": ([Behaviour(content='{"goal": "dock"}', delay=0.6)], 0, {"deadline": 0.3}),
    "dropped_connection": ([Behaviour(DROP)], 0, {}),
    "server_down": (None, 0, {}),
}


def _live(scenario, value, script, deadline=5.0, client_timeout=5.0, timeout=0.6):
    """SV-MPC with ``script``'s server behind the planner. Only the late-reply case is about the deadline:
    the others leave a loaded machine (whose first control step holds the MPC's cold start) time to answer."""
    generic = scenario
    landmarks = scenario.landmark_positions()
    if script is None:
        client = _client(closed_port_url(), timeout=client_timeout)
        planner = LanguageModelPlanner(client, landmarks)
        return run_planner_method(generic, value, Method(True, 10), planner, "go to the dock", START, deadline,
                                  timeout, use_route=False, realtime=False), None
    with StubChatServer(script) as server:
        client = _client(server.base_url, timeout=client_timeout)
        planner = LanguageModelPlanner(client, landmarks)
        run = run_planner_method(generic, value, Method(True, 10), planner, "go to the dock", START, deadline,
                                 timeout, use_route=False, realtime=False)
    return run, server


@pytest.mark.parametrize("case", list(CASES))
def test_svmpc_stays_safe_and_counts_every_bad_reply(case, coarse_dubins_scenario, coarse_dubins_value):
    script, accepted, options = CASES[case]
    run, _ = _live(coarse_dubins_scenario, coarse_dubins_value, script, **options)
    assert not run.result.failed and run.result.min_margin >= 0.0
    assert len(run.requests) == 1
    request = run.requests[0]
    assert run.extras["accepted"] == accepted and run.extras["rejected"] == 1 - accepted
    assert request["status"] == ("accepted" if accepted else "rejected")
    assert (request["reason"] is None) == bool(accepted) and request["latency_s"] is not None
    if not accepted:
        assert run.outcome.status == "no task"
    else:
        assert run.outcome.status in ("arrived", "timed out")
        assert run.extras["task_applied_step"] == request["settled_step"] >= 1
    assert KEY not in json.dumps({"requests": run.requests, "outcome": run.outcome.to_dict(),
                                  "extras": run.extras}, default=str)


def test_a_slow_server_does_not_slow_the_control_loop(coarse_dubins_scenario, coarse_dubins_value):
    delay = 1.5
    run, server = _live(coarse_dubins_scenario, coarse_dubins_value, [Behaviour(content='{"goal": "dock"}',
                        delay=delay)], deadline=3.0, client_timeout=5.0, timeout=0.2)
    assert run.requests[0]["status"] == "accepted" and run.requests[0]["latency_s"] >= delay
    walls = np.array(run.step_wall_s)
    waiting = walls[1: run.extras["task_applied_step"] - 1]  # the first interval holds the MPC's cold start
    assert len(waiting) > 20  # the loop kept stepping while the server thought
    assert waiting.max() < 0.5 * delay and float(np.median(waiting)) < 0.05
    assert not run.result.failed
    assert server.received[0]["headers"]["Authorization"] == f"Bearer {KEY}"


def test_stress_http_family_is_safe_and_accepts_no_bad_reply(coarse_dubins_scenario, coarse_dubins_value):
    from svmpc.studies.scenario_study import ScenarioSource
    from svmpc.studies.stress_suite import StressConfig, run_stress

    config = StressConfig(trials=2, horizon=10, seed=3, workers=1, steps=120, families=("http_planner",))
    results, outcomes = run_stress(ScenarioSource(coarse_dubins_scenario), coarse_dubins_value, config,
                                   log=lambda s: None)
    svmpc = [o for o in outcomes if o.method == "svmpc-10"]
    assert len(svmpc) == 2 and not any(o.failed for o in svmpc)
    assert all(o.malformed_accepted == 0 for o in outcomes)
    assert sum(o.accepted + o.rejected for o in outcomes) >= 2 * 2  # replies came back through HTTP
    assert [f["family"] for f in results["families"]] == ["http_planner", "http_planner"]
    with pytest.raises(ConfigError, match="unknown stress family"):
        StressConfig(families=("nope",))
