"""Adapter that lets any language-model client act as a :class:`TaskPlanner`.

svmpc ships no model and never touches the network: you pass a *client*, any
callable ``client(prompt: str) -> str`` (a wrapper around a local model, an
HTTP API, a test double...).  The adapter builds a prompt that states the task
format (the JSON Schema), the scenario's landmarks and arena, and the user's
command; the reply must be one JSON object, optionally inside a single
Markdown code fence (```json ... ```).  Anything else -- prose around the
JSON, two objects, NaN, unknown fields or landmarks, an exception or a
non-string from the client -- raises :class:`TaskError`, which the
:class:`~svmpc.tasks.task_holder.TaskHolder` counts as a rejection while the
last valid task stays in force.  The reply is untrusted: even a valid task
only changes the cost, never the safety constraints.
"""

from __future__ import annotations

import json
import re
from typing import Callable, Mapping, Protocol

from svmpc.tasks.schema import task_spec_schema
from svmpc.tasks.task_spec import MAX_TEXT_CHARS, TaskError, TaskSpec, parse_task_json

_FENCE = re.compile(r"\A```(?:json|JSON)?[ \t]*\n(?P<body>.*?)\n?```\Z", re.DOTALL)


class LanguageModelClient(Protocol):
    """A text-completion function: the prompt in, the model's reply out."""

    def __call__(self, prompt: str) -> str: ...


def extract_json_reply(reply: object) -> str:
    """The JSON text of a reply: the whole reply, or the body of one surrounding code fence."""
    if not isinstance(reply, str):
        raise TaskError(f"planner reply: expected text, got {type(reply).__name__}")
    if len(reply) > MAX_TEXT_CHARS:
        raise TaskError(f"planner reply: too long ({len(reply)} characters, at most {MAX_TEXT_CHARS})")
    text = reply.strip()
    fenced = _FENCE.match(text)
    if fenced:
        text = fenced.group("body").strip()
    if not text.startswith("{") or not text.endswith("}"):
        raise TaskError("planner reply: expected exactly one JSON object (no prose around it), "
                        f"got {' '.join(reply.split())[:60]!r}")
    return text


def ask_client(client: LanguageModelClient, command: str, prompt: Callable[[str], str]) -> str:
    """The JSON text of ``client``'s reply to ``prompt(command)``; any failure is a TaskError."""
    if not isinstance(command, str) or not command.strip():
        raise TaskError("command: expected a non-empty text")
    try:
        reply = client(prompt(command))
    except TaskError:
        raise
    except Exception as exc:  # noqa: BLE001 - a failing client is one more bad reply
        raise TaskError(f"planner client failed: {type(exc).__name__}: {' '.join(str(exc).split())[:120]}") \
            from None
    return extract_json_reply(reply)


class LanguageModelPlanner:
    """A planner backed by ``client``; replies are parsed strictly into a TaskSpec."""

    def __init__(
        self,
        client: LanguageModelClient,
        landmarks: Mapping[str, tuple[float, float]],
        arena: tuple[float, float, float, float] | None = None,
        notes: str = "",
    ):
        """``notes``: the scenario's prompt section (:func:`svmpc.tasks.planner_prompts.scenario_prompt_section`)."""
        if not callable(client):
            raise TaskError(f"language-model client must be callable, got {type(client).__name__}")
        self.client = client
        self.landmarks = dict(landmarks)
        self.arena = arena
        self.notes = str(notes)

    def prompt(self, command: str) -> str:
        """The full prompt sent to the client for ``command``."""
        places = "\n".join(f"- {name}: [{x:g}, {y:g}]" for name, (x, y) in sorted(self.landmarks.items()))
        arena = ""
        if self.arena is not None:
            x_min, x_max, y_min, y_max = self.arena
            arena = f"The arena is x in [{x_min:g}, {x_max:g}] m, y in [{y_min:g}, {y_max:g}] m.\n"
        return (
            "You set the task of a mobile robot. Safety is enforced separately; you only choose where to go.\n"
            f"{arena}Known landmarks (name: [x, y] in m):\n{places or '- none'}\n"
            f"{self.notes}"
            "Reply with exactly one JSON object that follows this JSON Schema, and nothing else:\n"
            f"{json.dumps(task_spec_schema(), separators=(',', ':'))}\n"
            f"Command: {command}\n"
        )

    def plan(self, command: str) -> TaskSpec:
        """Ask the client and parse its reply (TaskError on any problem)."""
        return parse_task_json(ask_client(self.client, command, self.prompt), self.landmarks, where="planner reply")
