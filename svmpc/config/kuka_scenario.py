"""The Kuka iiwa arm scenario: torque and acceleration bounds, cylinder obstacle, goal, task, places.

A scenario is a TOML file (``scenarios/kuka_default.toml`` is the annotated
default).  :func:`load_kuka_scenario` validates it strictly and returns a frozen
:class:`KukaScenario`.  :meth:`KukaScenario.safety_hash` covers what a safety
value function for the arm depends on (robot, acceleration bounds, cylinder),
not the goal, the task timing or the named places (``[[places]]``: end-effector
positions a task may name, each outside the cylinder and within the arm's reach).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.limits import (
    check_seed,
    check_trials,
)
from svmpc.config.scenario_tables import parse_named_points
from svmpc.config.toml_fields import (
    canonical_sha256,
    shipped_scenario_path,
    read_float,
    read_int,
    read_name,
    read_toml,
    read_vector,
    reject_unknown_keys,
    sub_table,
)
from svmpc.config.arm_task import ArmTaskConfig, parse_arm_task
from svmpc.errors import ConfigError

# KUKA LBR iiwa 14 R820 data sheet, max. torque A1..A6 (N·m); see svmpc.systems.kuka_iiwa.
_DATASHEET_TORQUES = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0)

# The reach sphere of the end effector (lbr_iiwa_link_7's origin, A7 locked), in the base frame: centred
# on the A2 axis, 0.36 m above the base; radius 0.42 + 0.40 + 0.081 m (the URDF's links, arm stretched;
# tests/unit/tasks/test_arm_task_spec.py checks it against sampled configurations).  A tool offset adds its length.
ARM_SHOULDER = (0.0, 0.0, 0.36)  # m
ARM_REACH = 0.901  # m
MAX_PLACES = 32


@dataclass(frozen=True)
class ArmConfig:
    """Torque bounds |tau_i| <= torque_limits_i, acceleration box a_lo <= a <= a_hi (rad/s^2)."""

    torque_limits: tuple[float, ...]
    acceleration_lower: tuple[float, ...]
    acceleration_upper: tuple[float, ...]
    tool_offset: tuple[float, float, float]
    braking_fraction: float = 1.0  # share of the box the braking set brakes with (svmpc.scenarios.arm_scenario)


@dataclass(frozen=True)
class CylinderObstacle:
    """Vertical cylinder {||p_xy - center|| <= radius, z_min <= z <= z_max}; entering it is failure."""

    center: tuple[float, float]
    radius: float
    z_min: float
    z_max: float


@dataclass(frozen=True)
class InitialStateConfig:
    """How the study draws initial states (seeded)."""

    count: int
    seed: int
    start_angle: tuple[float, float]
    base_speed: tuple[float, float]
    posture: tuple[float, ...]
    posture_jitter: float
    velocity_jitter: float


@dataclass(frozen=True)
class ArmPlace:
    """A named end-effector position (m) that tasks may refer to ("put it on the shelf")."""

    name: str
    position: tuple[float, float, float]


@dataclass(frozen=True)
class KukaScenario:
    """A complete, validated arm scenario."""

    name: str
    arm: ArmConfig
    cylinder: CylinderObstacle
    task: ArmTaskConfig
    initial_states: InitialStateConfig
    source: str = field(default="<memory>", compare=False)
    places: tuple[ArmPlace, ...] = ()

    def place_positions(self) -> dict[str, tuple[float, float, float]]:
        """The named places, name -> (x, y, z) in m."""
        return {place.name: place.position for place in self.places}

    def reach_radius(self) -> float:
        """Radius (m) of the sphere about :data:`ARM_SHOULDER` the end effector can reach."""
        return ARM_REACH + sum(c * c for c in self.arm.tool_offset) ** 0.5

    def inside_cylinder(self, point: tuple[float, ...]) -> bool:
        """Whether the point (x, y, z) lies in the cylinder (its boundary included)."""
        c = self.cylinder
        dx, dy = point[0] - c.center[0], point[1] - c.center[1]
        return (dx * dx + dy * dy) ** 0.5 <= c.radius and c.z_min <= point[2] <= c.z_max

    def to_dict(self) -> dict[str, Any]:
        """All fields as plain JSON-compatible data (without the source path)."""
        data = asdict(self)
        data.pop("source")
        return data

    def safety_hash(self) -> str:
        """SHA-256 of the fields a safety value function depends on."""
        data = self.to_dict()
        safety = {key: data[key] for key in ("arm", "cylinder")}
        if safety["arm"]["braking_fraction"] == 1.0:  # the full box: hashed as before the field existed
            del safety["arm"]["braking_fraction"]
        return canonical_sha256(safety)


def default_kuka_scenario_path() -> Path:
    """Path of the arm scenario file shipped with svmpc."""
    return shipped_scenario_path("kuka_default.toml")


def load_kuka_scenario(path: str | Path | None = None) -> KukaScenario:
    """Load and validate an arm scenario file (the shipped default when ``path`` is None)."""
    path = Path(path) if path is not None else default_kuka_scenario_path()
    return parse_kuka_scenario(read_toml(path), source=str(path))


def parse_kuka_scenario(data: Mapping[str, Any], source: str = "<memory>") -> KukaScenario:
    """Validate parsed TOML into a :class:`KukaScenario`."""
    where = Path(source).name if source != "<memory>" else "scenario"
    reject_unknown_keys(data, {"name", "arm", "cylinder", "task", "initial_states", "places"}, where)
    name = read_name(data, where, "kuka")
    arm = _parse_arm(sub_table(data, "arm", where), f"{where}.arm")
    cylinder = _parse_cylinder(sub_table(data, "cylinder", where), f"{where}.cylinder")
    task = _parse_task(sub_table(data, "task", where), cylinder, f"{where}.task")
    initial = _parse_initial(sub_table(data, "initial_states", where), f"{where}.initial_states")
    scenario = KukaScenario(name, arm, cylinder, task, initial, source)
    places = _parse_places(data.get("places", []), scenario, f"{where}.places")
    return KukaScenario(name, arm, cylinder, task, initial, source, places)


def _parse_places(raw: Any, scenario: KukaScenario, where: str) -> tuple[ArmPlace, ...]:
    reach = scenario.reach_radius()

    def problem(p: tuple[float, ...]) -> str | None:
        if scenario.inside_cylinder(p):
            return "lies inside the cylinder"
        distance = sum((a - b) ** 2 for a, b in zip(p, ARM_SHOULDER)) ** 0.5
        if distance > reach:
            return f"is out of reach ({distance:.3f} m from the shoulder {list(ARM_SHOULDER)}, at most {reach:.3f})"
        return None

    if isinstance(raw, list) and len(raw) > MAX_PLACES:
        raise ConfigError(f"{where}: at most {MAX_PLACES} places, got {len(raw)}")
    points = parse_named_points(raw, where, 3, "place", problem)
    return tuple(ArmPlace(name, (p[0], p[1], p[2])) for name, p in points)


def _parse_arm(table: Mapping[str, Any], where: str) -> ArmConfig:
    reject_unknown_keys(
        table, {"torque_limits", "acceleration_lower", "acceleration_upper", "tool_offset", "braking_fraction"}, where
    )
    torques = read_vector(table, "torque_limits", where, 6)
    for i, (tau, cap) in enumerate(zip(torques, _DATASHEET_TORQUES)):
        if not 0.0 < tau <= cap:
            raise ConfigError(f"{where}.torque_limits[{i}]: must be in (0, {cap}] (data sheet), got {tau}")
    lower = read_vector(table, "acceleration_lower", where, 6)
    upper = read_vector(table, "acceleration_upper", where, 6)
    for i, (lo, hi) in enumerate(zip(lower, upper)):
        if not lo < 0.0 < hi:
            raise ConfigError(f"{where}: acceleration bounds of joint {i} must satisfy lower < 0 < upper, got [{lo}, {hi}]")
    offset = read_vector(table, "tool_offset", where, 3) if "tool_offset" in table else (0.0, 0.0, 0.0)
    braking = read_float(table, "braking_fraction", where, default=1.0)
    if not 0.0 < braking <= 1.0:
        raise ConfigError(f"{where}.braking_fraction: must be in (0, 1], got {braking}")
    return ArmConfig(torques, lower, upper, (offset[0], offset[1], offset[2]), braking)


def _parse_cylinder(table: Mapping[str, Any], where: str) -> CylinderObstacle:
    reject_unknown_keys(table, {"center", "radius", "z_min", "z_max"}, where)
    center = read_vector(table, "center", where, 2)
    cylinder = CylinderObstacle(
        center=(center[0], center[1]),
        radius=read_float(table, "radius", where, strictly_positive=True),
        z_min=read_float(table, "z_min", where),
        z_max=read_float(table, "z_max", where),
    )
    if cylinder.z_max <= cylinder.z_min:
        raise ConfigError(f"{where}: need z_min < z_max, got [{cylinder.z_min}, {cylinder.z_max}]")
    return cylinder


def _parse_task(table: Mapping[str, Any], cylinder: CylinderObstacle, where: str) -> ArmTaskConfig:
    task = parse_arm_task(table, where)
    goal = task.goal
    dx, dy = goal[0] - cylinder.center[0], goal[1] - cylinder.center[1]
    if (dx * dx + dy * dy) ** 0.5 <= cylinder.radius and cylinder.z_min <= goal[2] <= cylinder.z_max:
        raise ConfigError(f"{where}.goal: {goal} lies inside the cylinder")
    return task


def _parse_initial(table: Mapping[str, Any], where: str) -> InitialStateConfig:
    reject_unknown_keys(
        table,
        {"count", "seed", "start_angle", "base_speed", "posture", "posture_jitter", "velocity_jitter"},
        where,
    )
    angle = read_vector(table, "start_angle", where, 2)
    speed = read_vector(table, "base_speed", where, 2)
    if angle[0] > angle[1] or speed[0] > speed[1]:
        raise ConfigError(f"{where}: start_angle and base_speed must be [low, high] with low <= high")
    return InitialStateConfig(
        count=check_trials(read_int(table, "count", where, minimum=1), f"{where}.count"),
        seed=check_seed(read_int(table, "seed", where, minimum=0), f"{where}.seed"),
        start_angle=angle,
        base_speed=speed,
        posture=read_vector(table, "posture", where, 5),
        posture_jitter=read_float(table, "posture_jitter", where, minimum=0.0),
        velocity_jitter=read_float(table, "velocity_jitter", where, minimum=0.0),
    )
