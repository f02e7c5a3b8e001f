"""The arm's task specification (where the end effector goes), its JSON Schema and its strict parser.

The format (JSON)::

    {"goal": "shelf",                      # a named place of the arm scenario, or [x, y, z] in m
     "waypoints": ["tray"],                # optional, visited in order (at most MAX_ARM_WAYPOINTS)
     "waypoint_radius": 0.1,               # optional, m: a waypoint is passed this close
     "arrival_radius": 0.05,               # optional, m: arrived this close to the goal ...
     "arrival_speed": 0.05,                # optional, rad/s: ... with every joint slower than this
     "weights": {"terminal": 1.0, "stop": 0.5},   # optional, each in [0, MAX_ARM_WEIGHT]
     "timeout": 10.0,                      # optional, s: the rollout ends when done or here
     "label": "fetch"}                     # optional free text

Unlike the planar task (where a goal inside an obstacle is valid but
adversarial), an arm target is *refused* when it is inside the obstacle or out
of the arm's reach, and weights beyond :data:`MAX_ARM_WEIGHT` are refused:
the workspace check is a callable ``inside_obstacle(p) -> bool`` and a reach
sphere (:class:`ArmWorkspace`), so the parser does not depend on the shape of
the obstacle.  Unknown fields, wrong types, NaN/Infinity, duplicate keys and
unknown place names are refused too (:class:`~svmpc.tasks.task_spec.TaskError`,
one line).  A valid task only sets the MPC's cost; the constraints stay.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from svmpc.config.input_files import parse_json_text, read_text_file
from svmpc.config.arm_task import DEFAULT_ARRIVAL_RADIUS, DEFAULT_ARRIVAL_SPEED
from svmpc.config.limits import (
    MAX_ARRIVAL_RADIUS,
    MAX_ARRIVAL_SPEED,
    MAX_TASK_FILE_BYTES,
    MIN_ARRIVAL_RADIUS,
    MIN_ARRIVAL_SPEED,
)
from svmpc.config.toml_fields import unknown_fields_message
from svmpc.tasks.task_fields import (
    MAX_LABEL_CHARS,
    TaskError,
    bounded,
    check_text,
    number,
    read_fields,
    read_label,
    read_route,
    short,
)

MAX_ARM_WAYPOINTS = 8
MAX_ARM_WEIGHT = 10.0
MAX_ARM_TIMEOUT = 120.0  # s
DEFAULT_ARM_TIMEOUT = 10.0  # s
DEFAULT_WAYPOINT_RADIUS = 0.1  # m
DEFAULT_TERMINAL_WEIGHT = 1.0  # the study's
DEFAULT_STOP_WEIGHT = 0.5  # the reach task's
ARM_FIELDS = frozenset({"goal", "waypoints", "waypoint_radius", "arrival_radius", "arrival_speed", "weights",
                        "timeout", "label"})
ARM_WEIGHT_FIELDS = frozenset({"terminal", "stop"})
PLACE_PATTERN = "^[a-z][a-z0-9_]{0,31}$"

Point = tuple[float, float, float]
Places = Mapping[str, Sequence[float]]


@dataclass(frozen=True)
class ArmWorkspace:
    """Where an arm target may be: not ``inside_obstacle(p)``, within ``reach_radius`` of ``reach_center``
    (a ball holding every end-effector position, e.g. :meth:`FixedBaseArm.reach_sphere`)."""

    inside_obstacle: Callable[[Point], bool]
    reach_center: Point
    reach_radius: float

    def problem(self, point: Point) -> str | None:
        """Why ``point`` cannot be a target (one phrase), or None."""
        if self.inside_obstacle(point):
            return "lies inside the obstacle"
        distance = math.dist(point, self.reach_center)
        if distance > self.reach_radius:
            return (f"is out of reach ({distance:.2f} m from the arm's first joint, at most "
                    f"{self.reach_radius:.2f} m)")
        return None


@dataclass(frozen=True)
class ArmTarget:
    """An end-effector position (m) and the place name it was given by (None for coordinates)."""

    position: Point
    place: str | None = None

    def describe(self) -> str:
        x, y, z = self.position
        return f"{self.place} ({x:g}, {y:g}, {z:g})" if self.place else f"({x:g}, {y:g}, {z:g})"


@dataclass(frozen=True)
class ArmTaskWeights:
    """``terminal``: the goal distance at the plan's last node; ``stop``: the joint-velocity weight at the goal."""

    terminal: float = DEFAULT_TERMINAL_WEIGHT
    stop: float = DEFAULT_STOP_WEIGHT


@dataclass(frozen=True)
class ArmTaskSpec:
    """A validated arm task: the end effector through ``waypoints`` to ``goal``, arriving at rest."""

    goal: ArmTarget
    waypoints: tuple[ArmTarget, ...] = ()
    waypoint_radius: float = DEFAULT_WAYPOINT_RADIUS
    arrival_radius: float = DEFAULT_ARRIVAL_RADIUS
    arrival_speed: float = DEFAULT_ARRIVAL_SPEED
    weights: ArmTaskWeights = ArmTaskWeights()
    timeout: float = DEFAULT_ARM_TIMEOUT
    label: str = ""

    @property
    def route(self) -> tuple[ArmTarget, ...]:
        """Waypoints then the goal."""
        return (*self.waypoints, self.goal)

    def to_dict(self) -> dict[str, Any]:
        """The task in its JSON format (places by name)."""
        def encode(target: ArmTarget) -> Any:
            return target.place if target.place else list(target.position)

        data: dict[str, Any] = {"goal": encode(self.goal)}
        if self.waypoints:
            data["waypoints"] = [encode(w) for w in self.waypoints]
        data.update(waypoint_radius=self.waypoint_radius, arrival_radius=self.arrival_radius,
                    arrival_speed=self.arrival_speed,
                    weights=asdict(self.weights), timeout=self.timeout)
        if self.label:
            data["label"] = self.label
        return data

    def describe(self) -> str:
        """One line for logs."""
        via = f" via {', '.join(w.describe() for w in self.waypoints)}" if self.waypoints else ""
        return (f"goal {self.goal.describe()}{via}; arrive within {self.arrival_radius:g} m at "
                f"{self.arrival_speed:g} rad/s; weights terminal {self.weights.terminal:g}, "
                f"stop {self.weights.stop:g}; timeout {self.timeout:g} s")


def hold_arm_task(position: Sequence[float]) -> ArmTaskSpec:
    """Stay where the end effector is: the task in force until a planner's first valid reply."""
    x, y, z = (float(c) for c in position)
    return ArmTaskSpec(goal=ArmTarget((x, y, z)), label="hold (waiting for the planner)")


def parse_arm_task(data: Any, places: Places, workspace: ArmWorkspace, where: str = "arm task") -> ArmTaskSpec:
    """Validate parsed JSON against the format, the scenario's places and the workspace."""
    read_fields(data, ARM_FIELDS, where)
    goal, waypoints = read_route(data, lambda raw, at: _target(raw, places, workspace, at), MAX_ARM_WAYPOINTS,
                                 where)
    weights = _weights(data.get("weights", {}), f"{where}.weights")
    label = read_label(data, where)
    return ArmTaskSpec(
        goal=goal, waypoints=waypoints,
        waypoint_radius=bounded(data, "waypoint_radius", DEFAULT_WAYPOINT_RADIUS, 0.01, 0.5, "m", where),
        arrival_radius=bounded(data, "arrival_radius", DEFAULT_ARRIVAL_RADIUS, MIN_ARRIVAL_RADIUS, MAX_ARRIVAL_RADIUS, "m",
                                where),
        arrival_speed=bounded(data, "arrival_speed", DEFAULT_ARRIVAL_SPEED, MIN_ARRIVAL_SPEED, MAX_ARRIVAL_SPEED,
                               "rad/s", where),
        weights=weights,
        timeout=bounded(data, "timeout", DEFAULT_ARM_TIMEOUT, 0.01, MAX_ARM_TIMEOUT, "s", where),
        label=label)


def parse_arm_task_json(text: str, places: Places, workspace: ArmWorkspace, where: str = "arm task") -> ArmTaskSpec:
    """Parse a JSON document (NaN, Infinity and duplicate keys refused), then :func:`parse_arm_task`."""
    check_text(text, "JSON", where)
    return parse_arm_task(parse_json_text(text, where, TaskError, strict=True), places, workspace, where)


def load_arm_task_spec(path: str | Path, places: Places, workspace: ArmWorkspace) -> ArmTaskSpec:
    """Load a ``.json`` arm task file (at most MAX_TASK_FILE_BYTES), checked like a planner's reply."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise TaskError(f"{path}: an arm task file must end in .json")
    text = read_text_file(path, "task file", MAX_TASK_FILE_BYTES, TaskError)
    return parse_arm_task_json(text, places, workspace, where=path.name)


def parse_arm_goal(text: str, places: Places, workspace: ArmWorkspace, where: str = "--goal") -> ArmTarget:
    """``x,y,z`` (m, 3 finite numbers) or a place name: a target checked against the workspace."""
    text = str(text).strip()
    if "," in text:
        parts = text.split(",")
        try:
            values = [float(part) for part in parts]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise TaskError(f"{where}: expected x,y,z (3 finite numbers, m) or a place name, got {short(text)}")
        raw: Any = values
    else:
        raw = text
        if raw not in places:
            known = ", ".join(sorted(places)) or "none (the scenario has no [[places]])"
            raise TaskError(f"{where}: unknown place {short(text)} (known: {known}); or give x,y,z in m")
    return _target(raw, places, workspace, where)


def arm_task_schema(place_names: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of an arm task; with ``place_names``, places are that enum."""
    name: dict[str, Any] = {"type": "string", "description": "name of a place of the arm scenario"}
    if place_names:
        name["enum"] = sorted(place_names)
    else:
        name["pattern"] = PLACE_PATTERN
    point = {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"},
             "description": "[x, y, z] in metres, base frame, z up (outside the obstacle, within reach)"}

    def target(description: str) -> dict[str, Any]:
        return {"description": description, "oneOf": [dict(name), dict(point)]}

    def number(low: float, high: float, default: float, text: str) -> dict[str, Any]:
        return {"type": "number", "minimum": low, "maximum": high, "default": default, "description": text}

    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://svmpc.invalid/schemas/arm_task_spec.schema.json",
        "title": "svmpc arm task specification",
        "description": "Where the arm's end effector goes (never how to stay safe). Numbers must be finite.",
        "type": "object", "additionalProperties": False, "required": ["goal"],
        "properties": {
            "goal": target("where the end effector goes and stops"),
            "waypoints": {"type": "array", "maxItems": MAX_ARM_WAYPOINTS, "items": target("a waypoint"),
                          "description": "visited in order before the goal"},
            "waypoint_radius": number(0.01, 0.5, DEFAULT_WAYPOINT_RADIUS, "m"),
            "arrival_radius": number(MIN_ARRIVAL_RADIUS, MAX_ARRIVAL_RADIUS, DEFAULT_ARRIVAL_RADIUS, "m"),
            "arrival_speed": number(MIN_ARRIVAL_SPEED, MAX_ARRIVAL_SPEED, DEFAULT_ARRIVAL_SPEED, "rad/s, every joint"),
            "weights": {"type": "object", "additionalProperties": False, "properties": {
                "terminal": number(0.0, MAX_ARM_WEIGHT, DEFAULT_TERMINAL_WEIGHT,
                                   "weight of the goal distance at the end of the plan"),
                "stop": number(0.0, MAX_ARM_WEIGHT, DEFAULT_STOP_WEIGHT, "joint-velocity weight at the goal"),
            }},
            "timeout": number(0.01, MAX_ARM_TIMEOUT, DEFAULT_ARM_TIMEOUT, "s"),
            "label": {"type": "string", "maxLength": MAX_LABEL_CHARS},
        },
    }


# ---------------------------------------------------------------- field readers
def _target(raw: Any, places: Places, workspace: ArmWorkspace, where: str) -> ArmTarget:
    if isinstance(raw, str):
        if raw not in places:
            raise TaskError(f"{where}: unknown place {short(raw)}; known: {', '.join(sorted(places)) or 'none'}")
        x, y, z = (float(c) for c in places[raw])
        target = ArmTarget((x, y, z), raw)
    elif isinstance(raw, list) and len(raw) == 3:
        x, y, z = (number(value, f"{where}[{i}]") for i, value in enumerate(raw))
        target = ArmTarget((x, y, z))
    else:
        raise TaskError(f"{where}: expected a place name or [x, y, z], got {short(raw)}")
    why = workspace.problem(target.position)
    if why:
        raise TaskError(f"{where}: {target.describe()} {why}")
    return target


def _weights(raw: Any, where: str) -> ArmTaskWeights:
    if not isinstance(raw, Mapping):
        raise TaskError(f"{where}: expected an object with terminal/stop, got {short(raw)}")
    unknown = sorted(map(str, set(raw) - ARM_WEIGHT_FIELDS))
    if unknown:
        raise TaskError(unknown_fields_message(where, unknown, ARM_WEIGHT_FIELDS))
    default = ArmTaskWeights()
    values = {name: bounded(raw, name, getattr(default, name), 0.0, MAX_ARM_WEIGHT, "(weight)", where)
              for name in sorted(ARM_WEIGHT_FIELDS)}
    return ArmTaskWeights(**values)

