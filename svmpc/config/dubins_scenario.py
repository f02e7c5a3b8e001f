"""The Dubins-car scenario: vehicle limits, arena, obstacles, goal, task, value grid.

A scenario is a TOML file (see ``scenarios/dubins_default.toml`` for the
annotated default).  :func:`load_dubins_scenario` validates it strictly and
returns a frozen :class:`DubinsScenario`.  The *safety-relevant* part (vehicle,
arena, obstacles, value grid) is hashed by :meth:`DubinsScenario.safety_hash`;
value-function artifacts record that hash, so a goal or task change keeps a
cached value function valid while any change to what V_s depends on does not.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.toml_fields import (
    canonical_sha256,
    shipped_scenario_path,
    read_choice,
    read_float,
    read_int,
    read_name,
    read_toml,
    read_vector,
    reject_unknown_keys,
    sub_table,
)
from svmpc.errors import ConfigError

ACCURACY_CHOICES = ("low", "medium", "high", "very_high")


@dataclass(frozen=True)
class VehicleConfig:
    """Control and speed limits: |u1| <= max_turn_rate, |u2| <= max_acceleration."""

    max_turn_rate: float
    max_acceleration: float
    min_speed: float
    max_speed: float

    @property
    def braking_distance(self) -> float:
        """Distance needed to stop from max_speed at full deceleration."""
        return (self.max_speed**2 - self.min_speed**2) / (2.0 * self.max_acceleration)


@dataclass(frozen=True)
class ArenaConfig:
    """Axis-aligned walls; leaving the box [x_min, x_max] x [y_min, y_max] is failure."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float


@dataclass(frozen=True)
class CircleObstacle:
    """A disc in the plane; entering it is failure."""

    center: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class TaskConfig:
    """Goal and timing of the reach task."""

    goal: tuple[float, float]
    duration: float
    time_step: float

    @property
    def steps(self) -> int:
        """Number of control steps in the task horizon."""
        return int(round(self.duration / self.time_step))


@dataclass(frozen=True)
class ValueGridConfig:
    """Grid and solver settings of the HJ safety value function."""

    shape: tuple[int, int, int, int]
    padding: float
    accuracy: str
    tolerance: float
    max_time: float
    check_interval: float


@dataclass(frozen=True)
class MpcConfig:
    """Controller settings shared by SV-MPC and the baseline (not part of the safety hash)."""

    max_sqp_iterations: int = 3
    max_qp_iterations: int = 200
    constraint_tolerance: float = 1e-3
    value_margin: float = 0.1
    path_margin: float = 0.01


LANDMARK_NAME_PATTERN = r"[a-z][a-z0-9_]{0,31}"


@dataclass(frozen=True)
class Landmark:
    """A named point in the arena that tasks may refer to ("go to the dock").

    Landmarks are labels only: they change no constraint and are not part of
    the safety hash.  A landmark may lie inside an obstacle (a task naming it is
    valid but adversarial; the MPC then gets as close as safety allows).
    """

    name: str
    position: tuple[float, float]


@dataclass(frozen=True)
class DubinsScenario:
    """A complete, validated Dubins-car scenario."""

    name: str
    vehicle: VehicleConfig
    arena: ArenaConfig
    obstacles: tuple[CircleObstacle, ...]
    task: TaskConfig
    value_grid: ValueGridConfig
    mpc: MpcConfig = MpcConfig()
    landmarks: tuple[Landmark, ...] = ()
    source: str = field(default="<memory>", compare=False)

    def landmark_positions(self) -> dict[str, tuple[float, float]]:
        """Landmark name -> position (the mapping task specifications are resolved against)."""
        return {landmark.name: landmark.position for landmark in self.landmarks}

    def to_dict(self) -> dict[str, Any]:
        """All fields as plain JSON-compatible data (without the source path)."""
        data = asdict(self)
        data.pop("source")
        return data

    def safety_dict(self) -> dict[str, Any]:
        """The fields the safety value function depends on."""
        data = self.to_dict()
        return {key: data[key] for key in ("vehicle", "arena", "obstacles", "value_grid")}

    def safety_hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`safety_dict`."""
        return canonical_sha256(self.safety_dict())

    def with_goal(self, goal: tuple[float, float]) -> "DubinsScenario":
        """A copy with another goal (the safety hash is unchanged)."""
        task = TaskConfig(goal=goal, duration=self.task.duration, time_step=self.task.time_step)
        return replace(self, task=task)


def default_dubins_scenario_path() -> Path:
    """Path of the scenario file shipped with svmpc."""
    return shipped_scenario_path("dubins_default.toml")


def load_dubins_scenario(path: str | Path | None = None) -> DubinsScenario:
    """Load and validate a scenario file (the shipped default when ``path`` is None)."""
    path = Path(path) if path is not None else default_dubins_scenario_path()
    return parse_dubins_scenario(read_toml(path), source=str(path))


def parse_dubins_scenario(data: Mapping[str, Any], source: str = "<memory>") -> DubinsScenario:
    """Validate parsed TOML (or artifact metadata) into a :class:`DubinsScenario`."""
    where = Path(source).name if source != "<memory>" else "scenario"
    reject_unknown_keys(
        data, {"name", "vehicle", "arena", "obstacles", "task", "value_grid", "mpc", "landmarks"}, where
    )
    name = read_name(data, where, "dubins")
    vehicle = _parse_vehicle(sub_table(data, "vehicle", where), f"{where}.vehicle")
    arena = _parse_arena(sub_table(data, "arena", where), f"{where}.arena")
    obstacles = _parse_obstacles(data.get("obstacles", []), arena, f"{where}.obstacles")
    task = _parse_task(sub_table(data, "task", where), arena, f"{where}.task")
    grid = _parse_value_grid(sub_table(data, "value_grid", where), f"{where}.value_grid")
    mpc = _parse_mpc(data.get("mpc", {}), f"{where}.mpc")
    landmarks = _parse_landmarks(data.get("landmarks", []), arena, f"{where}.landmarks")
    return DubinsScenario(name, vehicle, arena, obstacles, task, grid, mpc, landmarks, source)


def _parse_landmarks(raw: Any, arena: ArenaConfig, where: str) -> tuple[Landmark, ...]:
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: expected an array of tables [[landmarks]]")
    landmarks: list[Landmark] = []
    for index, table in enumerate(raw):
        here = f"{where}[{index}]"
        if not isinstance(table, Mapping):
            raise ConfigError(f"{here}: expected a table with name and position")
        reject_unknown_keys(table, {"name", "position"}, here)
        name = table.get("name")
        if not isinstance(name, str) or re.fullmatch(LANDMARK_NAME_PATTERN, name) is None:
            raise ConfigError(
                f"{here}.name: expected lower-case letters, digits and '_' (1-32, starting with a letter), "
                f"got {name!r}"
            )
        if any(existing.name == name for existing in landmarks):
            raise ConfigError(f"{here}.name: duplicate landmark '{name}'")
        position = read_vector(table, "position", here, 2)
        if not _inside_arena(position, arena):
            raise ConfigError(f"{here}.position: {position} lies outside the arena walls")
        landmarks.append(Landmark(name=name, position=(position[0], position[1])))
    return tuple(landmarks)


def _parse_mpc(table: Any, where: str) -> MpcConfig:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(
        table, {"max_sqp_iterations", "max_qp_iterations", "constraint_tolerance", "value_margin",
                "path_margin"}, where,
    )
    default = MpcConfig()
    return MpcConfig(
        max_sqp_iterations=read_int(table, "max_sqp_iterations", where, minimum=1,
                                    default=default.max_sqp_iterations),
        max_qp_iterations=read_int(table, "max_qp_iterations", where, minimum=1,
                                   default=default.max_qp_iterations),
        constraint_tolerance=read_float(table, "constraint_tolerance", where, strictly_positive=True,
                                        default=default.constraint_tolerance),
        value_margin=read_float(table, "value_margin", where, minimum=0.0, default=default.value_margin),
        path_margin=read_float(table, "path_margin", where, minimum=0.0, default=default.path_margin),
    )


def _parse_vehicle(table: Mapping[str, Any], where: str) -> VehicleConfig:
    reject_unknown_keys(
        table, {"max_turn_rate", "max_acceleration", "min_speed", "max_speed"}, where
    )
    vehicle = VehicleConfig(
        max_turn_rate=read_float(table, "max_turn_rate", where, strictly_positive=True),
        max_acceleration=read_float(table, "max_acceleration", where, strictly_positive=True),
        min_speed=read_float(table, "min_speed", where, minimum=0.0),
        max_speed=read_float(table, "max_speed", where, strictly_positive=True),
    )
    if vehicle.max_speed <= vehicle.min_speed:
        raise ConfigError(
            f"{where}: max_speed ({vehicle.max_speed}) must exceed min_speed ({vehicle.min_speed})"
        )
    return vehicle


def _parse_arena(table: Mapping[str, Any], where: str) -> ArenaConfig:
    reject_unknown_keys(table, {"x_min", "x_max", "y_min", "y_max"}, where)
    arena = ArenaConfig(*(read_float(table, key, where) for key in ("x_min", "x_max", "y_min", "y_max")))
    if arena.x_max <= arena.x_min or arena.y_max <= arena.y_min:
        raise ConfigError(f"{where}: need x_min < x_max and y_min < y_max, got {arena}")
    return arena


def _parse_obstacles(raw: Any, arena: ArenaConfig, where: str) -> tuple[CircleObstacle, ...]:
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: expected an array of tables [[obstacles]]")
    obstacles = []
    for index, table in enumerate(raw):
        here = f"{where}[{index}]"
        if not isinstance(table, Mapping):
            raise ConfigError(f"{here}: expected a table with center and radius")
        reject_unknown_keys(table, {"center", "radius"}, here)
        center = read_vector(table, "center", here, 2)
        radius = read_float(table, "radius", here, strictly_positive=True)
        if not _inside_arena(center, arena):
            raise ConfigError(f"{here}.center: {center} lies outside the arena walls")
        obstacles.append(CircleObstacle(center=(center[0], center[1]), radius=radius))
    return tuple(obstacles)


def _parse_task(table: Mapping[str, Any], arena: ArenaConfig, where: str) -> TaskConfig:
    reject_unknown_keys(table, {"goal", "duration", "time_step"}, where)
    goal = read_vector(table, "goal", where, 2)
    if not _inside_arena(goal, arena):
        raise ConfigError(f"{where}.goal: {goal} lies outside the arena walls")
    duration = read_float(table, "duration", where, strictly_positive=True)
    time_step = read_float(table, "time_step", where, strictly_positive=True)
    steps = duration / time_step
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(
            f"{where}: duration ({duration}) must be a whole number of time steps ({time_step})"
        )
    return TaskConfig(goal=(goal[0], goal[1]), duration=duration, time_step=time_step)


def _parse_value_grid(table: Mapping[str, Any], where: str) -> ValueGridConfig:
    reject_unknown_keys(
        table, {"shape", "padding", "accuracy", "tolerance", "max_time", "check_interval"}, where
    )
    raw_shape = table.get("shape")
    if (
        not isinstance(raw_shape, list)
        or len(raw_shape) != 4
        or not all(isinstance(n, int) and not isinstance(n, bool) for n in raw_shape)
    ):
        raise ConfigError(f"{where}.shape: expected 4 integers (x, y, heading, speed), got {raw_shape!r}")
    if min(raw_shape) < 4:
        raise ConfigError(f"{where}.shape: every axis needs at least 4 nodes, got {raw_shape}")
    grid = ValueGridConfig(
        shape=(raw_shape[0], raw_shape[1], raw_shape[2], raw_shape[3]),
        padding=read_float(table, "padding", where, strictly_positive=True),
        accuracy=read_choice(table, "accuracy", where, ACCURACY_CHOICES, "low"),
        tolerance=read_float(table, "tolerance", where, strictly_positive=True),
        max_time=read_float(table, "max_time", where, strictly_positive=True),
        check_interval=read_float(table, "check_interval", where, strictly_positive=True),
    )
    if grid.check_interval > grid.max_time:
        raise ConfigError(f"{where}: check_interval must not exceed max_time")
    return grid


def _inside_arena(point: tuple[float, ...], arena: ArenaConfig) -> bool:
    return arena.x_min < point[0] < arena.x_max and arena.y_min < point[1] < arena.y_max


def grid_bounds(scenario: DubinsScenario) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Lower and upper bounds of the value grid (x, y, heading, speed).

    The planar axes extend ``padding`` beyond the walls so that walls lie inside
    the grid; heading spans [-pi, pi) periodically; speed spans the speed limits.
    """
    arena, pad, vehicle = scenario.arena, scenario.value_grid.padding, scenario.vehicle
    lower = (arena.x_min - pad, arena.y_min - pad, -math.pi, vehicle.min_speed)
    upper = (arena.x_max + pad, arena.y_max + pad, math.pi, vehicle.max_speed)
    return lower, upper


def arena_state_bounds(scenario: DubinsScenario) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The box of states studies sample from: inside the walls, any heading, any admissible speed."""
    arena, vehicle = scenario.arena, scenario.vehicle
    return ((arena.x_min, arena.y_min, -math.pi, vehicle.min_speed),
            (arena.x_max, arena.y_max, math.pi, vehicle.max_speed))
