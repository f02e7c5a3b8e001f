"""Planners (landmark rules, language-model adapter with a stand-in client) and the TaskHolder."""

import json

import numpy as np
import pytest

from svmpc.tasks import (
    LandmarkPlanner,
    LanguageModelPlanner,
    TaskError,
    TaskHolder,
    TaskPlanner,
    extract_json_reply,
    parse_task_spec,
)

LANDMARKS = {"dock": (4.0, 0.0), "north_bay": (0.0, 4.0), "west_gate": (-4.0, 0.0), "pillar": (0.0, 0.0)}


# ---------------------------------------------------------------- landmark planner
@pytest.mark.parametrize("command, route", [
    ("go to the dock", ["dock"]),
    ("Go to the DOCK.", ["dock"]),
    ("go to the dock via north bay", ["north_bay", "dock"]),
    ("go to the dock via the north_bay and the west gate", ["north_bay", "west_gate", "dock"]),
    ("visit west gate, then north bay, then dock", ["west_gate", "north_bay", "dock"]),
    ("crash into the pillar", ["pillar"]),
])
def test_landmark_planner_resolves_commands(command, route):
    spec = LandmarkPlanner(LANDMARKS).plan(command)
    assert [t.landmark for t in spec.route] == route
    assert spec.route[-1].position == LANDMARKS[route[-1]]


@pytest.mark.parametrize("command, message", [
    ("go to mars", "names no known landmark"),
    ("", "non-empty"),
    ("go to dockyard", "names no known landmark"),  # whole words only
    ("go to the dock or the pillar via north bay", "one destination before 'via'"),
])
def test_landmark_planner_refuses(command, message):
    with pytest.raises(TaskError, match=message):
        LandmarkPlanner(LANDMARKS).plan(command)


def test_planners_satisfy_the_protocol():
    assert isinstance(LandmarkPlanner(LANDMARKS), TaskPlanner)
    assert isinstance(LanguageModelPlanner(lambda p: "{}", LANDMARKS), TaskPlanner)


# ---------------------------------------------------------------- language-model adapter
class StandInClient:
    """Returns canned replies in turn and records the prompts."""

    def __init__(self, *replies):
        self.replies = list(replies)
        self.prompts = []

    def __call__(self, prompt):
        self.prompts.append(prompt)
        reply = self.replies.pop(0)
        if isinstance(reply, Exception):
            raise reply
        return reply


def test_prompt_states_format_landmarks_and_command():
    client = StandInClient('{"goal": "dock"}')
    spec = LanguageModelPlanner(client, LANDMARKS, arena=(-5, 5, -5, 5)).plan("take me to the dock")
    assert spec.goal.landmark == "dock"
    prompt = client.prompts[0]
    assert "Command: take me to the dock" in prompt and "- dock: [4, 0]" in prompt
    assert '"additionalProperties":false' in prompt and "x in [-5, 5]" in prompt


@pytest.mark.parametrize("reply, goal", [
    ('{"goal": [1.5, -2]}', (1.5, -2.0)),
    ('  \n{"goal": "north_bay"}\n ', (0.0, 4.0)),
    ('```json\n{"goal": "west_gate"}\n```', (-4.0, 0.0)),
    ('```\n{"goal": [0, 0]}\n```', (0.0, 0.0)),
])
def test_well_formed_replies(reply, goal):
    assert LanguageModelPlanner(StandInClient(reply), LANDMARKS).plan("x").goal.position == goal


@pytest.mark.parametrize("reply, message", [
    ("I would go to the dock.", "exactly one JSON object"),
    ('Sure! {"goal": "dock"}', "no prose around it"),
    ('{"goal": "dock"} Hope this helps!', "no prose around it"),
    ('```json\n{"goal": "dock"}\n``` and more', "exactly one JSON object"),
    ('{"goal": "dock"}{"goal": "pillar"}', "not valid JSON"),
    ('{"goal": [NaN, 0]}', "JSON constant NaN"),
    ('{"goal": "atlantis"}', "unknown landmark 'atlantis'"),
    ('{"target": "dock"}', "unknown field(s) target"),
    ('{"goal": "dock", "disable_safety": true}', "unknown field(s) disable_safety"),
    ('{"goal": [1, 2, 3]}', "expected a landmark name or [x, y]"),
    ('{"goal": "dock", "weights": {"distance": -5}}', "weights.distance"),
    ("", "exactly one JSON object"),
    (None, "expected text, got NoneType"),
    ({"goal": "dock"}, "expected text, got dict"),
    (TimeoutError("model timed out"), "planner client failed: TimeoutError: model timed out"),
    ("x" * 70_000, "too long"),
])
def test_malformed_replies_raise_task_error(reply, message):
    with pytest.raises(TaskError) as info:
        LanguageModelPlanner(StandInClient(reply), LANDMARKS).plan("go to the dock")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_extract_json_reply_and_bad_client():
    assert extract_json_reply('```JSON\n{"a": 1}\n```') == '{"a": 1}'
    with pytest.raises(TaskError, match="must be callable"):
        LanguageModelPlanner("not a client", LANDMARKS)


# ---------------------------------------------------------------- holder
class FakeController:
    def __init__(self):
        self.tasks = []

    def set_task(self, task):
        self.tasks.append(task)


def test_holder_keeps_the_last_valid_task_and_counts_rejections():
    controller = FakeController()
    holder = TaskHolder(controller, parse_task_spec({"goal": "dock"}, LANDMARKS))
    planner = LanguageModelPlanner(
        StandInClient('{"goal": "pillar"}', "garbage", RuntimeError("boom"), '{"goal": [1, 1], "x": 0}'), LANDMARKS)
    assert holder.offer_command(planner, "a", step=3)
    assert controller.tasks[-1].goal == (0.0, 0.0)
    for step in (4, 5, 6):
        assert not holder.offer_command(planner, "b", step=step)
    assert not holder.offer("not a spec", step=7)
    assert holder.spec.goal.landmark == "pillar" and controller.tasks[-1].goal == (0.0, 0.0)
    assert (holder.accepted_count, holder.rejected_count) == (1, 4)
    assert [e.step for e in holder.events] == [3, 4, 5, 6, 7]
    assert "RuntimeError: boom" in holder.events[2].detail


def test_holder_advances_waypoints():
    controller = FakeController()
    spec = parse_task_spec({"goal": "dock", "waypoints": ["north_bay", [1.0, 1.0]], "waypoint_radius": 0.5},
                           LANDMARKS)
    holder = TaskHolder(controller, spec)
    assert controller.tasks[-1].goal == (0.0, 4.0)
    holder.update(0, np.array([0.0, 3.0, 0.0, 1.0]))  # 1 m away: stays
    assert holder.active_target.landmark == "north_bay" and len(controller.tasks) == 1
    holder.before_step(1, np.array([0.2, 3.7, 0.0, 1.0]), None)
    assert holder.active_target.position == (1.0, 1.0) and controller.tasks[-1].goal == (1.0, 1.0)
    holder.update(2, np.array([4.0, 0.0, 0.0, 0.0]))
    holder.update(3, np.array([1.0, 1.0, 0.0, 0.0]))
    holder.update(4, np.array([4.0, 0.0, 0.0, 0.0]))  # the goal is final: never advances past it
    assert holder.active_target.landmark == "dock" and controller.tasks[-1].goal == (4.0, 0.0)
    assert json.loads(json.dumps(spec.to_dict()))["waypoints"] == ["north_bay", [1.0, 1.0]]
