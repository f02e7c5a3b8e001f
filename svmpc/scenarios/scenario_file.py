"""Scenario TOML files naming a built-in system and obstacles of any primitive kind.

::

    name = "unicycle-boxes"

    [system]                 # a built-in system and its parameters (defaults for the rest),
    kind = "unicycle3d"      # or python = "my_robot.py:make_system" (your factory; the rest: its arguments)
    speed = 1.0
    max_turn_rate = 1.5

    [arena]                  # leaving this box is failure
    x_min = -5.0
    x_max = 5.0
    y_min = -5.0
    y_max = 5.0

    [[obstacles]]            # kind = disc | box | polygon | half_plane
    kind = "box"
    center = [0.0, 0.0]
    half_extents = [1.0, 0.5]
    angle_deg = 30.0

    [task]
    goal = [4.0, 0.0]
    duration = 10.0
    time_step = 0.01

    [value_grid]             # one node count per state axis of the system
    shape = [41, 41, 36]
    padding = 0.5
    tolerance = 1e-3
    max_time = 12.0
    check_interval = 0.1

    [disturbance]            # optional: |d| <= bound on these state rates (robust value)
    v = 0.3

    [mpc]                    # optional; see svmpc.config.scenario_tables.MpcConfig
    [study]                  # optional: trials, horizons, reference_horizon of 'svmpc study' 
    [[landmarks]]            # optional named places
    [mover]                  # optional: a disc agent of bounded speed (svmpc.geometry.planar_mover);
    radius = 0.5             # then no [arena] and no [[obstacles]]: the state is relative to the agent
    max_speed = 1.0

The built-in systems are listed in :mod:`svmpc.systems.builtin_systems`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from svmpc.config.input_files import check_path_argument
from svmpc.config.scenario_tables import (parse_disturbance, parse_landmarks, parse_mpc, parse_study, parse_task,
                                          parse_value_grid, parse_value_solve)
from svmpc.config.toml_fields import read_float, read_name, read_toml, reject_unknown_keys, sub_table
from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry, shape_from_table
from svmpc.geometry.planar_mover import parse_planar_mover
from svmpc.scenarios.scenario import Scenario
from svmpc.systems.builtin_systems import builtin_system
from svmpc.systems.python_factory import system_from_factory
from svmpc.systems.rate_disturbance import disturbance_from_bounds

TOP_LEVEL_KEYS = {"name", "system", "arena", "obstacles", "task", "value_grid", "mpc", "landmarks", "disturbance",
                  "study", "value", "mover"}


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (ConfigError with the field's location on any problem)."""
    path = check_path_argument(path, "scenario file", ConfigError)
    return parse_scenario(read_toml(path), source=str(path))


def parse_scenario(data: Mapping[str, Any], source: str = "<memory>") -> Scenario:
    """Validate parsed TOML into a :class:`Scenario`."""
    where = Path(source).name if source != "<memory>" else "scenario"
    reject_unknown_keys(data, TOP_LEVEL_KEYS, where)
    name = read_name(data, where, "scenario")
    system_table = dict(sub_table(data, "system", where))
    kind = system_table.pop("kind", None)
    factory = system_table.pop("python", None)
    if factory is not None:
        if kind is not None:
            raise ConfigError(f"{where}.system: give either kind (a built-in system) or python (your factory), "
                              f"not both")
        base_dir = Path(source).parent if source != "<memory>" else Path.cwd()
        system = system_from_factory(factory, base_dir, system_table, where=f"{where}.system")
        system_record = {"python": factory, **system_table}
    else:
        if not isinstance(kind, str):
            raise ConfigError(f"{where}.system.kind: name a built-in system (dubins4d, unicycle3d, "
                              f"double_integrator2d, kinematic_bicycle4d, kinematic_car5d) or give python = \"FILE.py:FUNCTION\", "
                              f"got {kind!r}")
        system = builtin_system(kind, system_table, where=f"{where}.system")
        system_record = {"kind": kind, **system.parameters}
    arena = None
    if "arena" in data:
        table = sub_table(data, "arena", where)
        here = f"{where}.arena"
        reject_unknown_keys(table, {"x_min", "x_max", "y_min", "y_max"}, here)
        arena = Arena(*(read_float(table, key, here) for key in ("x_min", "x_max", "y_min", "y_max")))
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ConfigError(f"{where}.obstacles: expected an array of tables [[obstacles]]")
    obstacles = []
    for index, table in enumerate(raw_obstacles):
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}.obstacles[{index}]: expected a table with a kind")
        obstacles.append(shape_from_table(table, f"{where}.obstacles[{index}]"))
    mover = parse_planar_mover(data["mover"], f"{where}.mover") if "mover" in data else None
    if mover is not None:
        if arena is not None or obstacles:
            raise ConfigError(f"{where}: a scenario with a [mover] has no [arena] and no [[obstacles]] (its value is "
                              "over the state relative to the agent, whose disc is the failure set)")
        obstacles = [Disc((0.0, 0.0), mover.radius)]
    elif arena is None and not obstacles:
        raise ConfigError(f"{where}: give an [arena] or at least one [[obstacles]] (the failure set is empty)")
    failure = PlanarFailureGeometry(system.position_axes, arena, tuple(obstacles))

    def inside(point: tuple[float, ...]) -> bool:
        return arena is None or (arena.x_min < point[0] < arena.x_max and arena.y_min < point[1] < arena.y_max)

    task = parse_task(sub_table(data, "task", where), f"{where}.task", inside)
    grid = parse_value_grid(sub_table(data, "value_grid", where), f"{where}.value_grid", system.state_names)
    mpc = parse_mpc(data.get("mpc", {}), f"{where}.mpc")
    landmarks = parse_landmarks(data.get("landmarks", []), f"{where}.landmarks", inside)
    disturbance = None
    if "disturbance" in data:
        bounds = parse_disturbance(data["disturbance"], f"{where}.disturbance", system.state_names)
        disturbance = disturbance_from_bounds(bounds, system.state_names, f"{where}.disturbance")
    if mover is not None:  # the agent's velocity: a disturbance on the relative position rates
        bounds = {} if disturbance is None else disturbance.describe(system.state_names)
        for axis in system.position_axes:
            axis_name = system.state_names[axis]
            bounds[axis_name] = bounds.get(axis_name, 0.0) + mover.max_speed
        disturbance = disturbance_from_bounds(bounds, system.state_names, f"{where}.mover")
    study = parse_study(data.get("study", {}), f"{where}.study")
    solve = parse_value_solve(data.get("value", {}), f"{where}.value", grid.shape)
    return Scenario(name, system, failure, task, grid, mpc, landmarks, None, system_record, source, disturbance,
                    study, solve, mover)
