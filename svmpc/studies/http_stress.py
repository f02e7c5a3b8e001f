"""The stress suite's ``http_planner`` family: replies through the HTTP client and a stub model server.

Each trial starts a :class:`~svmpc.tasks.stub_chat_server.StubChatServer` on
loopback playing a seeded script of server behaviours (a correct task, a
task in a code fence, prose, a goal in an obstacle, extreme weights, an
oversize body, 429 then a task, 500s, a reply after the deadline, dropped
connections); the requests go through
:class:`~svmpc.tasks.chat_completions_client.ChatCompletionsClient` and
:class:`~svmpc.tasks.background_planner.BackgroundPlanner`, so the MPC never
waits for them.  The loop is paced to real time (200 steps = 2 s), so when a
reply lands depends on the machine's timing: this family is not
step-for-step reproducible, its safety claim is.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.tasks import LanguageModelPlanner, TaskHolder, parse_task_spec, task_spec_schema
from svmpc.tasks.background_planner import ACCEPTED, BackgroundPlanner
from svmpc.tasks.chat_completions_client import ChatCompletionsClient
from svmpc.tasks.stub_chat_server import DROP, OVERSIZE, STATUS, Behaviour, StubChatServer

HTTP_FAMILY = "http_planner"
CLIENT_TIMEOUT = 0.5  # s, a whole client call
DEADLINE = 0.3  # s: a request without a valid reply by then is rejected
SPACING = 40  # steps between requests (0.4 s at 10 ms)


def http_script(scenario: Scenario, steps: int, rng: np.random.Generator, point_in_obstacle: Any,
                any_goal: Any, extreme_weights: Any) -> list[tuple[int, tuple[Behaviour, ...], bool]]:
    """(step, the server's behaviours for that request, malformed) every SPACING steps."""
    def task(goal: Any, weights: dict | None = None) -> str:
        return json.dumps({"goal": goal, **({"weights": weights} if weights else {})})

    script = []
    for step in range(0, steps, SPACING):
        kind = int(rng.integers(10))
        good = task(any_goal(scenario, rng))
        options = [
            ((Behaviour(content=good),), False),
            ((Behaviour(content=f"```json\n{good}\n```"),), False),
            ((Behaviour(content=f"Sure, here is the task: {good}"),), True),
            ((Behaviour(content=task(point_in_obstacle(scenario, rng))),), False),
            ((Behaviour(content=task(any_goal(scenario, rng), extreme_weights(rng))),), False),
            ((Behaviour(OVERSIZE),), True),
            ((Behaviour(STATUS, status=429, retry_after="0.05"), Behaviour(content=good)), False),
            ((Behaviour(STATUS, status=500), Behaviour(STATUS, status=500)), True),
            ((Behaviour(content=good, delay=0.6),), True),  # after the deadline
            ((Behaviour(DROP), Behaviour(DROP)), True),
        ]
        behaviours, malformed = options[kind]
        script.append((step, behaviours, malformed))
    return script


def run_http_trial(scenario: Scenario, controller: Any, initial_state: np.ndarray, steps: int,
                   script: list[tuple[int, tuple[Behaviour, ...], bool]]) -> tuple[Any, dict[str, Any]]:
    """One rollout with its requests served by a stub server; the result and the request counts."""
    landmarks = scenario.landmark_positions()
    holder = TaskHolder(controller, parse_task_spec({"goal": list(scenario.task.goal)}, landmarks))
    due = {step: malformed for step, _, malformed in script}
    served = [b for _, behaviours, _ in script for b in behaviours]
    dt = scenario.task.time_step
    goals: list[tuple[float, float]] = []
    counts = {"malformed_accepted": 0}
    with StubChatServer(served or [Behaviour()]) as server:
        client = ChatCompletionsClient(server.base_url, "stub", timeout=CLIENT_TIMEOUT, retries=1, backoff=0.01,
                                       schema=task_spec_schema())
        background = BackgroundPlanner(LanguageModelPlanner(client, landmarks), DEADLINE)
        start = time.perf_counter()

        def before_step(k: int, x: np.ndarray, _controller: Any) -> None:
            wait = start + k * dt - time.perf_counter()
            if wait > 0.0:
                time.sleep(wait)
            if k in due:
                background.submit("stress", k, tag=due[k])
            for request in background.apply(holder, k):
                counts["malformed_accepted"] += int(request.status == ACCEPTED and bool(request.tag))
            holder.update(k, x)
            target = holder.active_target.position
            if not goals or goals[-1] != target:
                goals.append(target)

        try:
            result = run_closed_loop(controller, scenario_plant(scenario), np.array(initial_state), steps,
                                     stop_on_failure=True, before_step=before_step)
        finally:
            background.close()
    counts.update(accepted=holder.accepted_count, rejected=holder.rejected_count, goals=tuple(goals),
                  requests=[r.to_dict() for r in background.requests])
    return result, counts
