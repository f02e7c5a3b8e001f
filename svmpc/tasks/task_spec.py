"""The task specification a planner hands to the MPC, and its strict parser.

A task is *what* the robot should do (reach a goal, optionally through
waypoints, with some cost weights); it never says anything about safety.  The
format (JSON or TOML, schema in ``task_spec.schema.json``)::

    {"goal": "dock",                       # a scenario landmark, or [x, y] in m
     "waypoints": [[-3.0, 4.0], "north_bay"],  # optional, visited in order
     "waypoint_radius": 0.3,               # optional, m
     "weights": {"distance": 10, "terminal": 10, "control": 0.1, "heading": 1, "stop": 10},  # optional
     "stop_at_goal": true,                 # optional: arrive at rest (at most arrival_speed)
     "stop_deceleration": 1.0,             # optional, m/s^2: the braking profile of the stop term
     "arrival_speed": 0.1,                 # optional, m/s
     "timeout": 30.0,                      # optional, s: a rollout ends when the route is done or here
     "label": "patrol"}                    # optional free text

Everything is checked: unknown fields, wrong types or lengths, NaN/inf,
numbers out of range and unknown landmarks raise :class:`TaskError` with one
line.  A goal inside an obstacle or outside the arena is *accepted*: it is a
valid but adversarial task, and the safety constraints (not the parser) keep
the robot out of the failure set.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.input_files import parse_json_text, parse_toml_text, read_text_file
from svmpc.config.limits import MAX_TASK_FILE_BYTES, MAX_TASK_TEXT_CHARS
from svmpc.config.toml_fields import unknown_fields_message
from svmpc.tasks.task_fields import (
    TaskError,
    bounded,
    check_text,
    number,
    read_fields,
    read_label,
    read_route,
    short,
)

MAX_COORDINATE = 1.0e4  # m; any finite goal is a direction, this only keeps numbers sane
MAX_WEIGHT = 1.0e5
MIN_CONTROL_WEIGHT = 1.0e-5
MAX_WAYPOINTS = 32
MAX_TEXT_CHARS = MAX_TASK_TEXT_CHARS  # svmpc.config.limits: the same bound for JSON and TOML
DEFAULT_WAYPOINT_RADIUS = 0.3
DEFAULT_TIMEOUT = 30.0  # s
MAX_TIMEOUT = 3600.0  # s
DEFAULT_ARRIVAL_SPEED = 0.1  # m/s
DEFAULT_STOP_DECELERATION = 1.0  # m/s^2
TOP_LEVEL_FIELDS = frozenset({"goal", "waypoints", "waypoint_radius", "weights", "label", "stop_at_goal",
                              "stop_deceleration", "arrival_speed", "timeout"})
WEIGHT_FIELDS = frozenset({"distance", "terminal", "control", "heading", "stop"})


@dataclass(frozen=True)
class Target:
    """A point to reach, with the landmark name it was given by (None for raw coordinates).

    ``planned``: a point of a planned route (:mod:`svmpc.tasks.route_planner`), not one the task named;
    the holder may pass it as soon as the next target is in sight.
    """

    position: tuple[float, float]
    landmark: str | None = None
    planned: bool = False

    def describe(self) -> str:
        x, y = self.position
        return f"{self.landmark} ({x:g}, {y:g})" if self.landmark else f"({x:g}, {y:g})"


@dataclass(frozen=True)
class TaskWeights:
    """Weights of the goal-distance cost (see :class:`svmpc.control.GoalDistanceCost`)."""

    distance: float = 10.0
    terminal: float = 10.0
    control: float = 0.1
    heading: float = 1.0  # the paper's study uses 0; a task from a planner should make progress
    stop: float = 50.0  # weight of the speed above the braking profile when the task stops at its goal

    def __post_init__(self) -> None:
        for name in ("distance", "terminal", "control", "heading", "stop"):
            value = getattr(self, name)
            low = MIN_CONTROL_WEIGHT if name == "control" else 0.0
            if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= MAX_WEIGHT):
                raise TaskError(f"task.weights.{name}: must be a finite number in [{low:g}, {MAX_WEIGHT:g}], "
                                f"got {value!r}")


@dataclass(frozen=True)
class TaskSpec:
    """A validated task: reach ``waypoints`` in order, then ``goal``.

    With ``stop_at_goal`` the goal's cost adds the stop term (weight
    ``weights.stop``: the speed is held below the profile from which the robot
    stops at the goal decelerating at ``stop_deceleration``) and the task is done on
    *arrival*: within ``waypoint_radius`` of the goal at a speed of at most
    ``arrival_speed``; without it, on reaching the goal's radius.  A rollout
    of the task ends when it is done or after ``timeout`` seconds.
    """

    goal: Target
    waypoints: tuple[Target, ...] = ()
    waypoint_radius: float = DEFAULT_WAYPOINT_RADIUS
    weights: TaskWeights = TaskWeights()
    label: str = ""
    stop_at_goal: bool = True
    stop_deceleration: float = DEFAULT_STOP_DECELERATION
    arrival_speed: float = DEFAULT_ARRIVAL_SPEED
    timeout: float = DEFAULT_TIMEOUT

    @property
    def route(self) -> tuple[Target, ...]:
        """Waypoints then the goal: the targets the controller pursues in turn."""
        return (*self.waypoints, self.goal)

    def to_dict(self) -> dict[str, Any]:
        """The specification in its file format (landmarks by name, so it round-trips)."""

        def encode(target: Target) -> Any:
            return target.landmark if target.landmark else list(target.position)

        data: dict[str, Any] = {"goal": encode(self.goal)}
        if self.waypoints:
            data["waypoints"] = [encode(w) for w in self.waypoints]
        data["waypoint_radius"] = self.waypoint_radius
        data["weights"] = asdict(self.weights)
        data.update(stop_at_goal=self.stop_at_goal, stop_deceleration=self.stop_deceleration,
                    arrival_speed=self.arrival_speed, timeout=self.timeout)
        if self.label:
            data["label"] = self.label
        return data

    def describe(self) -> str:
        """One line for logs and figure titles."""
        via = f" via {', '.join(w.describe() for w in self.waypoints)}" if self.waypoints else ""
        w = self.weights
        stop = f", stop {w.stop:g}; stops at the goal" if self.stop_at_goal else "; passes the goal"
        return (f"goal {self.goal.describe()}{via}; weights distance {w.distance:g}, terminal {w.terminal:g}, "
                f"control {w.control:g}, heading {w.heading:g}{stop}; timeout {self.timeout:g} s")

    def with_route(self, waypoints: tuple[Target, ...], goal: Target) -> "TaskSpec":
        """The same task through other waypoints to another goal (e.g. a planned route)."""
        return replace(self, waypoints=tuple(waypoints), goal=goal)


Landmarks = Mapping[str, tuple[float, float]]


def parse_task_spec(data: Any, landmarks: Landmarks, where: str = "task") -> TaskSpec:
    """Validate already-parsed JSON/TOML data against the format and the scenario's landmarks."""
    read_fields(data, TOP_LEVEL_FIELDS, where)
    goal, waypoints = read_route(data, lambda raw, at: _parse_target(raw, landmarks, at), MAX_WAYPOINTS, where)
    radius = bounded(data, "waypoint_radius", DEFAULT_WAYPOINT_RADIUS, 0.01, 10.0, "m", where)
    weights = _parse_weights(data.get("weights", {}), f"{where}.weights")
    label = read_label(data, where)
    stop_at_goal = data.get("stop_at_goal", True)
    if not isinstance(stop_at_goal, bool):
        raise TaskError(f"{where}.stop_at_goal: expected true or false, got {short(stop_at_goal)}")
    stop_deceleration = bounded(data, "stop_deceleration", DEFAULT_STOP_DECELERATION, 0.01, 100.0, "m/s^2", where)
    arrival_speed = bounded(data, "arrival_speed", DEFAULT_ARRIVAL_SPEED, 1e-3, 10.0, "m/s", where)
    timeout = bounded(data, "timeout", DEFAULT_TIMEOUT, 0.01, MAX_TIMEOUT, "s", where)
    return TaskSpec(goal=goal, waypoints=waypoints, waypoint_radius=radius, weights=weights,
                    label=label, stop_at_goal=stop_at_goal, stop_deceleration=stop_deceleration,
                    arrival_speed=arrival_speed, timeout=timeout)


def parse_task_json(text: str, landmarks: Landmarks, where: str = "task") -> TaskSpec:
    """Parse a JSON document (NaN, Infinity and duplicate keys are refused)."""
    check_text(text, "JSON", where)
    return parse_task_spec(parse_json_text(text, where, TaskError, strict=True), landmarks, where)


def parse_task_toml(text: str, landmarks: Landmarks, where: str = "task") -> TaskSpec:
    """Parse a TOML document (TOML's nan/inf are refused by the field checks)."""
    check_text(text, "TOML", where)
    return parse_task_spec(parse_toml_text(text, where, TaskError), landmarks, where)


def load_task_spec(path: str | Path, landmarks: Landmarks) -> TaskSpec:
    """Load a ``.json`` or ``.toml`` task file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise TaskError(f"{path}: a task file must end in .json or .toml")
    text = read_text_file(path, "task file", MAX_TASK_FILE_BYTES, TaskError)
    parse = parse_task_json if suffix == ".json" else parse_task_toml
    return parse(text, landmarks, where=path.name)


# ---------------------------------------------------------------- field readers
def _parse_target(raw: Any, landmarks: Landmarks, where: str) -> Target:
    if isinstance(raw, str):
        if raw not in landmarks:
            known = ", ".join(sorted(landmarks)) or "none"
            raise TaskError(f"{where}: unknown landmark {short(raw)}; known: {known}")
        x, y = landmarks[raw]
        return Target(position=(float(x), float(y)), landmark=raw)
    if not isinstance(raw, list) or len(raw) != 2:
        raise TaskError(f"{where}: expected a landmark name or [x, y], got {short(raw)}")
    x, y = (number(value, f"{where}[{i}]") for i, value in enumerate(raw))
    if max(abs(x), abs(y)) > MAX_COORDINATE:
        raise TaskError(f"{where}: coordinates must be within +-{MAX_COORDINATE:g} m, got [{x:g}, {y:g}]")
    return Target(position=(x, y))


def _parse_weights(raw: Any, where: str) -> TaskWeights:
    if not isinstance(raw, Mapping):
        raise TaskError(f"{where}: expected an object with distance/terminal/control, got {short(raw)}")
    unknown = sorted(set(raw) - WEIGHT_FIELDS)
    if unknown:
        raise TaskError(unknown_fields_message(where, unknown, WEIGHT_FIELDS))
    default = TaskWeights()
    values = {name: number(raw.get(name, getattr(default, name)), f"{where}.{name}") for name in WEIGHT_FIELDS}
    try:
        return TaskWeights(**values)
    except TaskError as exc:
        raise TaskError(str(exc).replace("task.weights", where, 1)) from None
