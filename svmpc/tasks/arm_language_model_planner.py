"""A language-model planner for the arm: a command in, an :class:`~svmpc.tasks.arm_task_spec.ArmTaskSpec` out.

The arm counterpart of :class:`~svmpc.tasks.LanguageModelPlanner`: the
prompt states the arm, its named places with their coordinates, the
workspace (the reach sphere; the obstacle is described by the scenario's
section), the arm task's JSON Schema and the command; the reply is parsed
strictly (:func:`~svmpc.tasks.arm_task_spec.parse_arm_task_json`), so prose, a
target in the obstacle or out of reach, extreme weights or NaN are a
:class:`~svmpc.tasks.TaskError`: a counted rejection, the last valid task
staying in force.
"""

from __future__ import annotations

import json
from typing import Mapping, Sequence

from svmpc.tasks.arm_task_spec import ArmTaskSpec, ArmWorkspace, arm_task_schema, parse_arm_task_json
from svmpc.tasks.language_model_planner import LanguageModelClient, ask_client
from svmpc.tasks.task_spec import TaskError


class ArmLanguageModelPlanner:
    """A planner backed by ``client`` whose replies are parsed into arm tasks."""

    def __init__(self, client: LanguageModelClient, places: Mapping[str, Sequence[float]], workspace: ArmWorkspace,
                 notes: str = ""):
        """``notes``: the scenario's prompt section (:func:`svmpc.tasks.planner_prompts.arm_prompt_section`)."""
        if not callable(client):
            raise TaskError(f"language-model client must be callable, got {type(client).__name__}")
        self.client = client
        self.places = {name: tuple(float(c) for c in p) for name, p in places.items()}
        self.workspace = workspace
        self.notes = str(notes)

    def schema(self) -> dict:
        """The JSON Schema sent with the prompt (and as the client's structured output)."""
        return arm_task_schema(tuple(self.places))

    def prompt(self, command: str) -> str:
        """The full prompt sent to the client for ``command``."""
        listed = "\n".join(f"- {name}: [{x:g}, {y:g}, {z:g}]" for name, (x, y, z) in sorted(self.places.items()))
        cx, cy, cz = self.workspace.reach_center
        return (
            "You set the task of a robot arm: where its end effector (the hand) goes. Safety is enforced "
            "separately; you only choose where to go.\n"
            "Positions are [x, y, z] in m, in the frame of the arm's base (z up). The hand reaches points "
            f"within {self.workspace.reach_radius:.2f} m of [{cx:g}, {cy:g}, {cz:g}].\n"
            f"Known places (name: [x, y, z] in m):\n{listed or '- none'}\n"
            f"{self.notes}"
            "Reply with exactly one JSON object that follows this JSON Schema, and nothing else:\n"
            f"{json.dumps(self.schema(), separators=(',', ':'))}\n"
            f"Command: {command}\n"
        )

    def plan(self, command: str) -> ArmTaskSpec:
        """Ask the client and parse its reply (TaskError on any problem)."""
        return parse_arm_task_json(ask_client(self.client, command, self.prompt), self.places, self.workspace,
                                   where="planner reply")
