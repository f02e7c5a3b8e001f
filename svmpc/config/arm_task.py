"""The ``[task]`` table of an arm scenario: the end effector's goal, arrival, and the MPC's timing.

A study's trial runs until the arm *arrives* -- the end effector within ``arrival_radius`` of the
goal with every joint slower than ``arrival_speed`` -- or ``duration`` (its timeout) has passed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np

from svmpc.config.limits import (
    MAX_ARRIVAL_RADIUS,
    MAX_ARRIVAL_SPEED,
    MAX_PLANT_SUBSTEPS,
    MIN_ARRIVAL_RADIUS,
    MIN_ARRIVAL_SPEED,
    check_bounded,
    check_horizon,
    check_range,
    check_run_length,
)
from svmpc.config.toml_fields import read_float, read_int, read_vector, reject_unknown_keys
from svmpc.errors import ConfigError


DEFAULT_ARRIVAL_RADIUS = 0.05  # m
DEFAULT_ARRIVAL_SPEED = 0.05  # rad/s, every joint
# How a trial's cost leads the arm to its goal: "joint" along a joint route around the obstacles to a rest
# configuration at the goal (svmpc.studies.arm_arrival), "none" straight at the goal (the paper's cost).
ROUTES = ("joint", "none")


@dataclass(frozen=True)
class ArmTaskConfig:
    """Goal of the end effector, when it counts as arrived, and the timing of the MPC.

    ``duration`` is the timeout: a trial ends on arrival or after that long."""

    goal: tuple[float, float, float]
    duration: float
    time_step: float
    planning_horizon: int
    plant_substeps: int
    arrival_radius: float = DEFAULT_ARRIVAL_RADIUS  # m: the end effector this close to the goal ...
    arrival_speed: float = DEFAULT_ARRIVAL_SPEED  # rad/s: ... with every joint slower than this
    route: str = "joint"  # ROUTES

    def __post_init__(self) -> None:
        if self.route not in ROUTES:
            raise ConfigError(f"[task].route must be one of {', '.join(ROUTES)}, got {self.route!r}")
        check_bounded(self.arrival_radius, "[task].arrival_radius", MIN_ARRIVAL_RADIUS, MAX_ARRIVAL_RADIUS, "m")
        check_bounded(self.arrival_speed, "[task].arrival_speed", MIN_ARRIVAL_SPEED, MAX_ARRIVAL_SPEED, "rad/s")

    @property
    def steps(self) -> int:
        """Number of control steps in the task horizon."""
        return int(round(self.duration / self.time_step))

    def arrived(self, distance: float, joint_speeds: np.ndarray) -> bool:
        """Arrival: the end effector within ``arrival_radius`` (m) of the goal, every |v_i| <= ``arrival_speed``."""
        return bool(distance <= self.arrival_radius and float(np.max(np.abs(joint_speeds))) <= self.arrival_speed)

    def with_steps(self, steps: int) -> "ArmTaskConfig":
        """The same task with a timeout of ``steps`` control steps."""
        return replace(self, duration=steps * self.time_step)


def parse_arm_task(table: Mapping[str, Any], where: str) -> ArmTaskConfig:
    """The ``[task]`` table of an arm scenario: goal, duration (the timeout), time step, horizon, plant
    substeps, arrival radius and speed, route."""
    reject_unknown_keys(
        table, {"goal", "duration", "time_step", "planning_horizon", "plant_substeps", "arrival_radius",
                "arrival_speed", "route"}, where
    )
    route = table.get("route", "joint")
    if route not in ROUTES:
        raise ConfigError(f"{where}.route: expected one of {', '.join(repr(r) for r in ROUTES)}, got {route!r}")
    goal = read_vector(table, "goal", where, 3)
    duration = read_float(table, "duration", where, strictly_positive=True)
    time_step = read_float(table, "time_step", where, strictly_positive=True)
    check_run_length(duration, time_step, where)  # first: a huge ratio (1e308 s) would overflow round()
    steps = duration / time_step
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(f"{where}: duration ({duration}) must be a whole number of time steps ({time_step})")
    return ArmTaskConfig(
        goal=(goal[0], goal[1], goal[2]),
        duration=duration,
        time_step=time_step,
        planning_horizon=check_horizon(read_int(table, "planning_horizon", where, minimum=2),
                                       f"{where}.planning_horizon"),
        plant_substeps=check_range(read_int(table, "plant_substeps", where, minimum=1, default=10),
                                   f"{where}.plant_substeps", 1, MAX_PLANT_SUBSTEPS),
        arrival_radius=check_bounded(read_float(table, "arrival_radius", where, default=DEFAULT_ARRIVAL_RADIUS),
                                     f"{where}.arrival_radius", MIN_ARRIVAL_RADIUS, MAX_ARRIVAL_RADIUS, "m"),
        arrival_speed=check_bounded(read_float(table, "arrival_speed", where, default=DEFAULT_ARRIVAL_SPEED),
                                    f"{where}.arrival_speed", MIN_ARRIVAL_SPEED, MAX_ARRIVAL_SPEED, "rad/s"),
        route=route,
    )
