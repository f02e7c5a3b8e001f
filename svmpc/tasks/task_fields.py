"""The field readers every task format shares (the planar task and the arm task): the object and its known
fields, the route (goal and waypoints), the label, numbers and bounded numbers, and the text's limits.

Each raises :class:`TaskError` with one line naming the field (``where``)."""

from __future__ import annotations

import math
from typing import Any, Callable, Collection, Mapping, TypeVar

from svmpc.config.limits import MAX_TASK_TEXT_CHARS
from svmpc.config.toml_fields import unknown_fields_message
from svmpc.errors import ConfigError

MAX_LABEL_CHARS = 200
T = TypeVar("T")


class TaskError(ConfigError):
    """A task specification (or a planner's reply) is malformed; the last valid task stays active."""


def read_fields(data: Any, known: Collection[str], where: str) -> None:
    """Refuse ``data`` unless it is an object of ``known`` fields with a ``goal``."""
    if not isinstance(data, Mapping):
        raise TaskError(f"{where}: expected an object with a 'goal', got {short(data)}")
    unknown = sorted(map(str, set(data) - set(known)))
    if unknown:
        raise TaskError(unknown_fields_message(where, unknown, known))
    if "goal" not in data:
        raise TaskError(f"{where}: missing field 'goal'")


def read_route(data: Mapping[str, Any], read_target: Callable[[Any, str], T], max_waypoints: int,
               where: str) -> tuple[T, tuple[T, ...]]:
    """The goal and the waypoints (at most ``max_waypoints``), each read by ``read_target(raw, where)``."""
    goal = read_target(data["goal"], f"{where}.goal")
    raw = data.get("waypoints", [])
    if not isinstance(raw, list):
        raise TaskError(f"{where}.waypoints: expected a list of targets, got {short(raw)}")
    if len(raw) > max_waypoints:
        raise TaskError(f"{where}.waypoints: at most {max_waypoints} waypoints, got {len(raw)}")
    return goal, tuple(read_target(w, f"{where}.waypoints[{i}]") for i, w in enumerate(raw))


def read_label(data: Mapping[str, Any], where: str) -> str:
    """The free-text label (whitespace collapsed), at most MAX_LABEL_CHARS characters."""
    label = data.get("label", "")
    if not isinstance(label, str) or len(label) > MAX_LABEL_CHARS:
        raise TaskError(f"{where}.label: expected a string of at most {MAX_LABEL_CHARS} characters")
    return " ".join(label.split())


def bounded(data: Mapping[str, Any], key: str, default: float, low: float, high: float, unit: str,
            where: str) -> float:
    """``data[key]`` (default ``default``): a finite number in [low, high]."""
    value = number(data.get(key, default), f"{where}.{key}")
    if not low <= value <= high:
        raise TaskError(f"{where}.{key}: must be in [{low:g}, {high:g}] {unit}, got {value:g}")
    return value


def number(value: Any, where: str) -> float:
    """A finite number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TaskError(f"{where}: expected a number, got {short(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise TaskError(f"{where}: number too large") from None
    if not math.isfinite(result):
        raise TaskError(f"{where}: must be finite, got {result}")
    return result


def check_text(text: Any, syntax: str, where: str) -> None:
    """The size and type limits every task text (file or planner reply) shares."""
    if not isinstance(text, str):
        raise TaskError(f"{where}: expected {syntax} text, got {type(text).__name__}")
    if len(text) > MAX_TASK_TEXT_CHARS:
        raise TaskError(f"{where}: text too long ({len(text)} characters, at most {MAX_TASK_TEXT_CHARS})")


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
