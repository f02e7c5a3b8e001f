"""The ``[task]`` table of an arm scenario: the end effector's goal and the MPC's timing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from svmpc.config.limits import MAX_PLANT_SUBSTEPS, check_horizon, check_range, check_run_length
from svmpc.config.toml_fields import read_float, read_int, read_vector, reject_unknown_keys
from svmpc.errors import ConfigError


@dataclass(frozen=True)
class ArmTaskConfig:
    """Goal of the end effector and the timing of the MPC."""

    goal: tuple[float, float, float]
    duration: float
    time_step: float
    planning_horizon: int
    plant_substeps: int

    @property
    def steps(self) -> int:
        """Number of control steps in the task horizon."""
        return int(round(self.duration / self.time_step))


def parse_arm_task(table: Mapping[str, Any], where: str) -> ArmTaskConfig:
    """The ``[task]`` table of an arm scenario: goal, duration, time step, horizon, plant substeps."""
    reject_unknown_keys(
        table, {"goal", "duration", "time_step", "planning_horizon", "plant_substeps"}, where
    )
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
    )
