"""An arm scenario for any fixed-base arm: robot, collision spheres, obstacles, acceleration box, task.

A scenario file (TOML) names a robot shipped offline or a URDF path, the joints
to control (the rest locked), limit overrides, the spheres that stand for the
robot's body (default: fitted to the URDF's collision geometry), the obstacles
(spheres, boxes, capsules, cylinders, a table plane), the joint-acceleration
box, the goal and the MPC timing, how the study draws its initial states, and optionally obstacles
that move at a bounded speed (``[[movers]]``, :mod:`svmpc.geometry.moving_obstacles`).
``examples/arms/*.toml`` are annotated examples; :func:`load_arm_scenario`
validates a file strictly and returns a frozen :class:`ArmScenario`.

The paper's iiwa is the shipped file ``svmpc/config/scenarios/kuka.toml``, checked with
its whole body; ``kuka_paper.toml`` is the paper's own setting, whose end effector is one
sphere of radius 0 (its links unchecked) and its cylinder the only obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.input_files import check_path_argument
from svmpc.config.arm_task import ArmTaskConfig, parse_arm_task
from svmpc.config.limits import (
    BRAKING_SAMPLE_STEP,
    MAX_ARM_JOINTS,
    MAX_BRAKING_SAMPLES,
    MAX_BRAKING_TIME,
    check_seed,
    check_trials,
)
from svmpc.config.scenario_tables import QP_SOLVERS, parse_named_points, read_node_backend
from svmpc.config.model_error_bounds import ModelErrorBounds, parse_model_error
from svmpc.config.toml_fields import (
    canonical_sha256,
    read_choice,
    read_float,
    read_int,
    read_name,
    read_vector,
    read_toml,
    reject_unknown_keys,
    sub_table,
)
from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import CollisionSphere
from svmpc.geometry.moving_obstacles import MovingObstacle, parse_movers
from svmpc.geometry.solid_shapes import SolidShape, solid_shape_from_table
from svmpc.scenarios.arm_self_collision import SELF_COLLISION_KEYS, parse_self_collision, self_collision_description
from svmpc.systems.fixed_base_arm import ArmSpec, build_arm_model
from svmpc.systems.robot_descriptions import model_from_urdf_text, resolve_urdf
from svmpc.systems.urdf_files import read_urdf

SPHERE_MODES = ("default", "end-effector", "listed")
MAX_SPHERES = 256
MAX_OBSTACLES = 64
MAX_PLACES = 32
# The braking set and the safe policy brake at this share of the acceleration box: the plant holds each
# torque for a whole control step, and the instantaneous acceleration drifts from the step's mean; the
# rest of the box absorbs that drift (measured per scenario: ``box margin`` in the study's table).
DEFAULT_BRAKING_FRACTION = 0.8
# Fitted spheres cover every mesh vertex, but points of a face between the fit's 1 cm samples can lie up to
# ~3 mm outside (docs/arm_geometry.md): their radii grow by this much.
DEFAULT_PADDING = 0.005


@dataclass(frozen=True)
class ArmInitialStates:
    """Seeded initial states: q = posture + U(-posture_jitter, posture_jitter), v likewise around ``velocity``.

    Kept only if V_b >= 0, no sphere is in an obstacle and (``blocked_path``) the straight
    segment from the end effector to the goal passes through an obstacle.
    """

    count: int
    seed: int
    posture: tuple[float, ...]
    posture_jitter: tuple[float, ...]
    velocity: tuple[float, ...]
    velocity_jitter: tuple[float, ...]
    blocked_path: bool = True


@dataclass(frozen=True)
class ArmScenario:
    """A complete, validated arm scenario."""

    name: str
    robot_name: str
    robot: ArmSpec
    sphere_mode: str
    spheres: tuple[CollisionSphere, ...]
    max_spheres: int
    padding: float
    obstacles: tuple[SolidShape, ...]
    acceleration_lower: tuple[float, ...]
    acceleration_upper: tuple[float, ...]
    task: ArmTaskConfig
    initial_states: ArmInitialStates
    braking_fraction: float = 1.0
    acceleration_row_scale: tuple[float, ...] | None = None
    node_backend: str = "auto"  # [mpc] node_backend: auto | native | python (svmpc.control.node_backend)
    source: str = field(default="<memory>", compare=False)
    places: tuple[tuple[str, tuple[float, float, float]], ...] = ()  # [[places]]: labels, not in the safety hash
    model_error: ModelErrorBounds | None = None  # [model_error]: how far the model may be off (None: exact)
    # [collision] self: also keep the arm's spheres apart from each other (svmpc.geometry.self_collision);
    # srdf_disabled: the link pairs the robot's SRDF disables (None: no SRDF, the adjacency fallback)
    self_collision: bool = False
    srdf_disabled: tuple[tuple[str, str], ...] | None = None
    # [[movers]]: obstacles of bounded speed (svmpc.geometry.moving_obstacles); in the safety hash when present
    movers: tuple[MovingObstacle, ...] = ()
    # [mpc] qp_solver: the QP inside CSQP's SQP, "admm" (the arms' default) or "interior-point"
    qp_solver: str = "admm"

    def place_positions(self) -> dict[str, tuple[float, float, float]]:
        """The named end-effector places a task may refer to, name -> (x, y, z) in m."""
        return dict(self.places)

    @property
    def joint_count(self) -> int:
        """Number of controlled joints n (the state has 2n entries)."""
        return len(self.acceleration_lower)

    def with_task(self, task: ArmTaskConfig) -> "ArmScenario":
        """The same scenario with another task (goal, duration, horizon)."""
        return replace(self, task=task)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-compatible data (without the source path)."""
        spec = self.robot
        return {
            "name": self.name,
            "robot": {"name": self.robot_name, "joints": list(spec.joints), "locked": dict(spec.locked),
                      "end_effector": spec.end_effector, "tool_offset": list(spec.tool_offset),
                      "limits": {k: (list(getattr(spec, k)) if getattr(spec, k) is not None else None)
                                 for k in ("position_lower", "position_upper", "velocity", "torque")}},
            "collision": {"mode": self.sphere_mode, "max_spheres": self.max_spheres, "padding": self.padding,
                          "spheres": [{"link": s.link, "center": list(s.center), "radius": s.radius}
                                      for s in self.spheres],
                          **({"self": self_collision_description(self.srdf_disabled)} if self.self_collision
                             else {})},
            "obstacles": [shape.describe() for shape in self.obstacles],
            "acceleration": {"lower": list(self.acceleration_lower), "upper": list(self.acceleration_upper),
                             "braking_fraction": self.braking_fraction},
            "task": {"goal": list(self.task.goal), "duration": self.task.duration, "time_step": self.task.time_step,
                     "planning_horizon": self.task.planning_horizon, "plant_substeps": self.task.plant_substeps,
                     "arrival_radius": self.task.arrival_radius, "arrival_speed": self.task.arrival_speed,
                     "route": self.task.route},
            "initial_states": {k: (list(v) if isinstance(v, tuple) else v)
                               for k, v in self.initial_states.__dict__.items()},
            "places": [{"name": name, "position": list(p)} for name, p in self.places],
            **({} if self.model_error is None else {"model_error": self.model_error.to_dict()}),
            **({"movers": [m.describe() for m in self.movers]} if self.movers else {}),
        }

    def safety_hash(self) -> str:
        """SHA-256 of what a safety value for this arm depends on (robot, spheres, obstacles, box; movers if any)."""
        data = self.to_dict()
        return canonical_sha256({key: data[key] for key in ("robot", "collision", "obstacles", "acceleration",
                                                            "model_error", "movers") if key in data})


def load_arm_scenario(path: str | Path) -> ArmScenario:
    """Load and validate an arm scenario file."""
    path = check_path_argument(path, "--scenario", ConfigError)
    return parse_arm_scenario(read_toml(Path(path)), source=str(path))


def parse_arm_scenario(data: Mapping[str, Any], source: str = "<memory>") -> ArmScenario:
    """Validate parsed TOML into an :class:`ArmScenario`."""
    where = Path(source).name if source != "<memory>" else "scenario"
    reject_unknown_keys(data, {"name", "robot", "collision", "obstacles", "acceleration", "task",
                               "initial_states", "mpc", "places", "model_error", "movers"}, where)
    name = read_name(data, where, "arm")
    robot_table = sub_table(data, "robot", where)
    robot_name, spec = _parse_robot(robot_table, f"{where}.robot")
    n = len(spec.joints)
    mode, spheres, max_spheres, padding = _parse_collision(data.get("collision", {}), f"{where}.collision")
    self_collision, srdf_disabled = parse_self_collision(data.get("collision", {}), f"{where}.collision", mode,
                                                         robot_table)
    obstacles = _parse_obstacles(data.get("obstacles"), f"{where}.obstacles")
    box = sub_table(data, "acceleration", where)
    lower, upper = _parse_box(box, f"{where}.acceleration", n)
    braking_fraction = read_float(box, "braking_fraction", f"{where}.acceleration", default=DEFAULT_BRAKING_FRACTION)
    if not 0.0 < braking_fraction <= 1.0:
        raise ConfigError(f"{where}.acceleration.braking_fraction: must be in (0, 1], got {braking_fraction}")
    task = parse_arm_task(sub_table(data, "task", where), f"{where}.task")
    for i, shape in enumerate(obstacles):
        if float(shape.signed_distance(_row(task.goal))[0]) <= 0.0:
            raise ConfigError(f"{where}.task.goal: {list(task.goal)} lies inside obstacle {i} ({type(shape).__name__})")
    initial = _parse_initial(sub_table(data, "initial_states", where), f"{where}.initial_states", n)
    row_scale, node_backend, qp_solver = None, "auto", "admm"
    if "mpc" in data:
        mpc = sub_table(data, "mpc", where)
        reject_unknown_keys(mpc, {"acceleration_row_scale", "node_backend", "qp_solver"}, f"{where}.mpc")
        row_scale = read_vector(mpc, "acceleration_row_scale", f"{where}.mpc", n, positive=True, default=None,
                                per="one per controlled joint")
        node_backend = read_node_backend(mpc, f"{where}.mpc")
        qp_solver = read_choice(mpc, "qp_solver", f"{where}.mpc", QP_SOLVERS, "admm")
    places = _parse_places(data.get("places", []), f"{where}.places", obstacles)
    movers = parse_movers(data.get("movers"), f"{where}.movers")
    scenario = ArmScenario(name, robot_name, spec, mode, spheres, max_spheres, padding, obstacles, lower, upper,
                           task, initial, braking_fraction, row_scale, node_backend, source, places,
                           parse_model_error(sub_table(data, "model_error", where), f"{where}.model_error")
                           if "model_error" in data else None,
                           self_collision=self_collision, srdf_disabled=srdf_disabled, movers=movers,
                           qp_solver=qp_solver)
    check_braking_time(scenario, f"{where}.acceleration", ("lower", "upper"))
    return scenario


def braking_time(speed: float, bound: float, braking_fraction: float) -> float:
    """Seconds a joint at ``speed`` takes to stop, braking at ``braking_fraction`` of the box bound ``bound``."""
    return abs(speed) / (braking_fraction * abs(bound))


def check_braking_time(scenario: ArmScenario, where: str, keys: tuple[str, str]) -> None:
    """Refuse an acceleration box under which a joint brakes longer than MAX_BRAKING_TIME.

    The braking value samples the braking path every BRAKING_SAMPLE_STEP up to the slowest joint's stop,
    at most MAX_BRAKING_SAMPLES times.  From any state within the speed limits (and from the fastest
    initial state drawn) that path must fit; a bound this small is refused here, in one line naming it,
    rather than in the solver.  (``keys``: the names of the lower and upper bounds in the file.)
    """
    spec = scenario.robot
    speeds = spec.velocity if spec.velocity is not None else build_arm_model(spec)[1].velocity
    init = scenario.initial_states
    beta = scenario.braking_fraction
    for i, joint in enumerate(spec.joints):
        speed = max(float(speeds[i]), abs(init.velocity[i]) + init.velocity_jitter[i])
        for key, bound in zip(keys, (scenario.acceleration_lower[i], scenario.acceleration_upper[i])):
            seconds = braking_time(speed, bound, beta)
            if math.isfinite(seconds) and math.ceil(seconds / BRAKING_SAMPLE_STEP - 1e-12) <= MAX_BRAKING_SAMPLES:
                continue
            raise ConfigError(
                f"{where}.{key}[{i}] = {bound:g} rad/s^2 (joint '{joint}'): braking at {beta:g} x that from "
                f"{speed:g} rad/s takes {seconds:.3g} s, more than the {MAX_BRAKING_TIME:g} s a braking path "
                f"may take ({MAX_BRAKING_SAMPLES:,} samples of {BRAKING_SAMPLE_STEP:g} s); use a bound of at least "
                f"{speed / (beta * MAX_BRAKING_TIME):.3g} rad/s^2 in magnitude")


# -- tables -----------------------------------------------------------------------


def _row(p: tuple[float, ...]) -> Any:
    import numpy as np

    return np.asarray(p, dtype=float).reshape(1, 3)


def _per_joint(table: Mapping[str, Any], key: str, where: str, n: int, default: float) -> tuple[float, ...]:
    """A number for every joint or a list of n numbers (>= 0)."""
    raw = table.get(key, default)
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        values: tuple[float, ...] = (float(raw),) * n
    else:
        values = read_vector(table, key, where, n, default=(), per="one per controlled joint")
    for i, value in enumerate(values):
        if not (math.isfinite(value) and value >= 0.0):
            raise ConfigError(f"{where}.{key}[{i}]: must be finite and >= 0, got {value}")
    return values


def _parse_robot(table: Mapping[str, Any], where: str) -> tuple[str, ArmSpec]:
    reject_unknown_keys(table, {"name", "urdf", "joints", "locked", "end_effector", "tool_offset", "limits"}, where)
    if ("name" in table) == ("urdf" in table):
        raise ConfigError(f"{where}: give exactly one of name (a shipped robot) or urdf (a file path)")
    key = "name" if "name" in table else "urdf"
    raw = table[key]
    if not isinstance(raw, str) or not raw:
        raise ConfigError(f"{where}.{key}: expected a string, got {raw!r}")
    if key == "urdf":
        check_path_argument(raw, f"{where}.urdf", ConfigError)
    description = resolve_urdf(raw)
    urdf = read_urdf(description.urdf_path)  # bounded and checked: size, links, inertials
    model = model_from_urdf_text(urdf)
    urdf.check_meshes("collision", description.package_dirs)  # missing, outside the package, too big
    names = [model.names[j] for j in range(1, model.njoints)]
    joints = table.get("joints", [])
    if not isinstance(joints, list) or not all(isinstance(j, str) and j for j in joints):
        raise ConfigError(f"{where}.joints: expected a list of joint names")
    for joint in joints + list(table.get("locked", {}) if isinstance(table.get("locked", {}), Mapping) else []):
        if joint not in names:
            raise ConfigError(f"{where}: joint '{joint}' is not in the URDF (joints: {', '.join(names)})")
    if not joints:
        tools = set(description.tool_joints) | set(table.get("locked", {}) or {})
        joints = [model.names[j] for j in range(1, model.njoints)
                  if model.joints[j].nv > 0 and model.names[j] not in tools]
    if len(set(joints)) != len(joints):
        raise ConfigError(f"{where}.joints: a joint is listed twice")
    if len(joints) > MAX_ARM_JOINTS:
        raise ConfigError(f"{where}: {len(joints)} controlled joints, more than the {MAX_ARM_JOINTS} an arm scenario "
                          "may control; list the ones to control in joints = [...] (the others are locked)")
    locked_raw = table.get("locked", {})
    if not isinstance(locked_raw, Mapping):
        raise ConfigError(f"{where}.locked: expected a table of joint = value")
    locked = {}
    for name, value in locked_raw.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
            raise ConfigError(f"{where}.locked.{name}: expected a finite number, got {value!r}")
        locked[str(name)] = float(value)
    end_effector = table.get("end_effector", "")
    if not isinstance(end_effector, str):
        raise ConfigError(f"{where}.end_effector: expected a link name, got {end_effector!r}")
    if end_effector and not model.existFrame(end_effector):
        raise ConfigError(f"{where}.end_effector: '{end_effector}' is not a link of the URDF")
    offset = read_vector(table, "tool_offset", where, 3, default=(0.0, 0.0, 0.0))
    limits: dict[str, tuple[float, ...] | None] = {}
    if "limits" in table:
        lt = sub_table(table, "limits", where)
        reject_unknown_keys(lt, {"position_lower", "position_upper", "velocity", "torque"}, f"{where}.limits")
        for k in ("position_lower", "position_upper"):
            limits[k] = read_vector(lt, k, f"{where}.limits", len(joints), default=None, per="one per controlled joint")
        for k in ("velocity", "torque"):
            limits[k] = read_vector(lt, k, f"{where}.limits", len(joints), positive=True, default=None, per="one per controlled joint")
    spec = ArmSpec(urdf_path=description.urdf_path, package_dirs=tuple(description.package_dirs),
                   joints=tuple(joints), locked=locked, end_effector=end_effector,
                   tool_offset=offset, **limits)  # type: ignore[arg-type]
    return (raw if key == "name" else Path(raw).stem), spec


def _parse_collision(table: Any, where: str) -> tuple[str, tuple[CollisionSphere, ...], int, float]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(table, {"mode", "max_spheres", "padding", "spheres"} | SELF_COLLISION_KEYS, where)
    mode = table.get("mode", "default")
    if mode not in SPHERE_MODES:
        raise ConfigError(f"{where}.mode: expected one of {', '.join(SPHERE_MODES)}, got {mode!r}")
    max_spheres = read_int(table, "max_spheres", where, minimum=1, default=32)
    if max_spheres > MAX_SPHERES:
        raise ConfigError(f"{where}.max_spheres: at most {MAX_SPHERES}, got {max_spheres}")
    raw = table.get("spheres", [])
    if not isinstance(raw, list) or len(raw) > MAX_SPHERES:
        raise ConfigError(f"{where}.spheres: expected a list of at most {MAX_SPHERES} tables")
    spheres = []
    for i, item in enumerate(raw):
        w = f"{where}.spheres[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{w}: expected a table with link, center, radius")
        reject_unknown_keys(item, {"link", "center", "radius"}, w)
        link = item.get("link")
        if not isinstance(link, str) or not link:
            raise ConfigError(f"{w}.link: expected a link name")
        center = read_vector(item, "center", w, 3, default=(0.0, 0.0, 0.0))
        radius = read_float(item, "radius", w, minimum=0.0)
        spheres.append(CollisionSphere(link, center, radius))  # type: ignore[arg-type]
    if mode == "listed" and not spheres:
        raise ConfigError(f"{where}: mode 'listed' needs at least one [[collision.spheres]] entry")
    padding = read_float(table, "padding", where, minimum=0.0, default=DEFAULT_PADDING)
    if padding > 0.1:
        raise ConfigError(f"{where}.padding: at most 0.1 m, got {padding}")
    return mode, tuple(spheres), max_spheres, padding


def _parse_obstacles(raw: Any, where: str) -> tuple[SolidShape, ...]:
    if raw is None:
        raise ConfigError(f"{where}: needs at least one [[obstacles]] table (a table plane, a box...)")
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_OBSTACLES:
        raise ConfigError(f"{where}: expected 1 to {MAX_OBSTACLES} [[obstacles]] tables")
    return tuple(solid_shape_from_table(item, f"{where}[{i}]") for i, item in enumerate(raw))


def _parse_box(table: Mapping[str, Any], where: str, n: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    reject_unknown_keys(table, {"lower", "upper", "braking_fraction"}, where)
    lower = read_vector(table, "lower", where, n, default=None, per="one per controlled joint")
    upper = read_vector(table, "upper", where, n, default=None, per="one per controlled joint")
    if lower is None or upper is None:
        raise ConfigError(f"{where}: needs lower and upper (rad/s^2, one per controlled joint)")
    for i, (lo, hi) in enumerate(zip(lower, upper)):
        if not lo < 0.0 < hi:
            raise ConfigError(f"{where}: joint {i} needs lower < 0 < upper, got [{lo}, {hi}]")
    return lower, upper


def _parse_places(raw: Any, where: str, obstacles: tuple[SolidShape, ...]
                  ) -> tuple[tuple[str, tuple[float, float, float]], ...]:
    """``[[places]]``: named end-effector positions (m), each outside every obstacle."""

    def problem(position: tuple[float, ...]) -> str | None:
        for i, shape in enumerate(obstacles):
            if float(shape.signed_distance(_row(position))[0]) <= 0.0:
                return f"lies inside obstacle {i} ({type(shape).__name__})"
        return None

    points = parse_named_points(raw, where, 3, "place", problem)
    if len(points) > MAX_PLACES:
        raise ConfigError(f"{where}: at most {MAX_PLACES} places, got {len(points)}")
    return tuple((name, (p[0], p[1], p[2])) for name, p in points)


def _parse_initial(table: Mapping[str, Any], where: str, n: int) -> ArmInitialStates:
    reject_unknown_keys(table, {"count", "seed", "posture", "posture_jitter", "velocity", "velocity_jitter",
                                "blocked_path"}, where)
    posture = read_vector(table, "posture", where, n, default=None, per="one per controlled joint")
    if posture is None:
        raise ConfigError(f"{where}.posture: needed ({n} joint values, rad)")
    velocity = read_vector(table, "velocity", where, n, default=(0.0,) * n, per="one per controlled joint")
    blocked = table.get("blocked_path", True)
    if not isinstance(blocked, bool):
        raise ConfigError(f"{where}.blocked_path: expected true or false")
    return ArmInitialStates(
        count=check_trials(read_int(table, "count", where, minimum=1), f"{where}.count"),
        seed=check_seed(read_int(table, "seed", where, minimum=0), f"{where}.seed"),
        posture=posture,
        posture_jitter=_per_joint(table, "posture_jitter", where, n, 0.0),
        velocity=velocity or (0.0,) * n,
        velocity_jitter=_per_joint(table, "velocity_jitter", where, n, 0.0),
        blocked_path=blocked,
    )
