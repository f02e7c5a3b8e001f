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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.toml_fields import (
    canonical_sha256,
    shipped_scenario_path,
    read_float,
    read_name,
    read_toml,
    read_vector,
    reject_unknown_keys,
    sub_table,
)
from svmpc.config.scenario_tables import (  # noqa: F401  (re-exported: the Dubins scenario's tables)
    ACCURACY_CHOICES,
    LANDMARK_NAME_PATTERN,
    Landmark,
    MpcConfig,
    TaskConfig,
    ValueGridConfig,
    parse_landmarks,
    parse_mpc,
    parse_task,
    parse_value_grid,
)
from svmpc.errors import ConfigError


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
        return replace(self, task=replace(self.task, goal=goal))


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
    inside = lambda point: _inside_arena(point, arena)  # noqa: E731
    task = parse_task(sub_table(data, "task", where), f"{where}.task", inside)
    grid = parse_value_grid(sub_table(data, "value_grid", where), f"{where}.value_grid",
                            ("x", "y", "heading", "speed"))
    mpc = parse_mpc(data.get("mpc", {}), f"{where}.mpc")
    landmarks = parse_landmarks(data.get("landmarks", []), f"{where}.landmarks", inside)
    return DubinsScenario(name, vehicle, arena, obstacles, task, grid, mpc, landmarks, source)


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
