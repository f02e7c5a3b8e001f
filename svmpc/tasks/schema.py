"""The published JSON Schema of the task specification (``task_spec.schema.json``).

The schema documents the format for planner authors and language-model
prompts; :func:`svmpc.tasks.task_spec.parse_task_spec` is the authority (it
also resolves landmark names against the scenario, which a schema cannot).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from svmpc.tasks.task_fields import MAX_LABEL_CHARS
from svmpc.tasks.task_spec import (
    DEFAULT_ARRIVAL_SPEED,
    DEFAULT_STOP_DECELERATION,
    DEFAULT_TIMEOUT,
    DEFAULT_WAYPOINT_RADIUS,
    MAX_TIMEOUT,
    MAX_COORDINATE,
    MAX_WAYPOINTS,
    MAX_WEIGHT,
    MIN_CONTROL_WEIGHT,
    TaskWeights,
)

SCHEMA_FILE = "task_spec.schema.json"


def _target(description: str) -> dict[str, Any]:
    return {
        "description": description,
        "oneOf": [
            {"type": "string", "pattern": "^[a-z][a-z0-9_]{0,31}$",
             "description": "name of a landmark of the scenario ([[landmarks]] in its TOML)"},
            {"type": "array", "minItems": 2, "maxItems": 2,
             "items": {"type": "number", "minimum": -MAX_COORDINATE, "maximum": MAX_COORDINATE},
             "description": "[x, y] in metres (may lie outside the arena or inside an obstacle)"},
        ],
    }


def task_spec_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a task specification."""
    default = TaskWeights()

    def weight(name: str, low: float, text: str) -> dict[str, Any]:
        return {"type": "number", "minimum": low, "maximum": MAX_WEIGHT,
                "default": getattr(default, name), "description": text}

    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://svmpc.invalid/schemas/task_spec.schema.json",
        "title": "svmpc task specification",
        "description": ("What the MPC should do (never how to stay safe: the safety constraints are fixed). "
                        "Numbers must be finite; NaN and Infinity are refused."),
        "type": "object",
        "additionalProperties": False,
        "required": ["goal"],
        "properties": {
            "goal": _target("where to go"),
            "waypoints": {"type": "array", "maxItems": MAX_WAYPOINTS, "items": _target("a waypoint"),
                          "description": "visited in order before the goal; the next one becomes active "
                                         "when the car is within waypoint_radius"},
            "waypoint_radius": {"type": "number", "minimum": 0.01, "maximum": 10.0,
                                "default": DEFAULT_WAYPOINT_RADIUS, "description": "m"},
            "weights": {
                "type": "object", "additionalProperties": False,
                "properties": {
                    "distance": weight("distance", 0.0, "running weight of the distance to the active target"),
                    "terminal": weight("terminal", 0.0, "weight of the distance at the end of the plan"),
                    "control": weight("control", MIN_CONTROL_WEIGHT, "weight of |u|^2 / 2"),
                    "heading": weight("heading", 0.0, "weight of how far the target is from straight ahead "
                                      "(about d (1 - cos(heading error)), in m); turns a slow car toward it"),
                    "stop": weight("stop", 0.0, "weight of the squared speed above the braking profile "
                                   "sqrt(2 stop_deceleration d) near the goal, when stop_at_goal"),
                },
            },
            "stop_at_goal": {"type": "boolean", "default": True,
                             "description": "arrive at rest: the task is done within waypoint_radius of the goal "
                                            "at a speed of at most arrival_speed"},
            "stop_deceleration": {"type": "number", "minimum": 0.01, "maximum": 100.0,
                                  "default": DEFAULT_STOP_DECELERATION,
                                  "description": "m/s^2; the stop term holds the speed below the profile from "
                                                 "which the robot stops at the goal braking this hard"},
            "arrival_speed": {"type": "number", "minimum": 1e-3, "maximum": 10.0, "default": DEFAULT_ARRIVAL_SPEED,
                              "description": "m/s; at rest below this speed"},
            "timeout": {"type": "number", "minimum": 0.01, "maximum": MAX_TIMEOUT, "default": DEFAULT_TIMEOUT,
                        "description": "s; a rollout of the task ends when it is done or after this long"},
            "label": {"type": "string", "maxLength": MAX_LABEL_CHARS, "description": "free text for logs"},
        },
    }


def shipped_schema_path() -> Path:
    """The schema file shipped inside the package."""
    return Path(str(resources.files("svmpc.tasks") / SCHEMA_FILE))


def schema_text() -> str:
    """The schema as the canonical text of the shipped file."""
    return json.dumps(task_spec_schema(), indent=2) + "\n"
