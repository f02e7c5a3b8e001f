"""``svmpc compare --scenario ARM``: the comparison of :mod:`svmpc.studies.compare_study` on any arm.

The value is the braking value V_b (its safe policy: brake every joint); the
controllers are the arm's SV-MPC, its baseline MPC, and the least-restrictive
and CBF-QP filters around the baseline MPC.  The plant
(:func:`compare_plant`, the study's :class:`ArmPlant`) adds a joint-acceleration
disturbance of bound B rad/s^2 on every joint (the unit of ``--disturbance`` on
an arm: 1 rad/s^2) and scales the links' masses and inertias by (1 + 0.1 K).
A rollout fails when the plant's state leaves the failure margin's set: a
sphere in an obstacle, a joint out of range or over its speed limit, at any
substep.  Initial states follow the scenario's ``[initial_states]`` recipe with
``--seed`` as its seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.filter_models import arm_filter_model
from svmpc.errors import ConfigError
from svmpc.execution import Executor, RecordSettings
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.simulation.model_mismatch import MISMATCH_UNIT, check_mismatch
from svmpc.simulation.closed_loop import Controller, Plant
from svmpc.simulation.disturbance_models import DisturbanceDraw
from svmpc.studies.arm_run_identity import arm_run_identity
from svmpc.studies.arm_trial import ArmPlant, initial_states
from svmpc.studies.compare_study import (
    CompareConfig,
    ComparisonSetup,
    make_filter,
    run_setup_comparison,
)
from svmpc.systems.rate_disturbance import RateDisturbance

ARM_DISTURBANCE_UNIT = 1.0  # rad/s^2 on every joint's acceleration per unit of --disturbance
ARM_GOAL_TOLERANCE = 0.05  # m: the default [task] arrival_radius (the bench uses the scenario's)
ARM_CONTROLLERS = ("sv-mpc", "baseline", "lr-filter", "cbf-filter")


def arm_run_scenario(scenario: ArmScenario, seed: int | None = None, steps: int | None = None) -> ArmScenario:
    """The scenario with its ``[initial_states]`` seed replaced by ``seed`` and its task cut to ``steps``."""
    if seed is not None:
        scenario = dataclasses.replace(scenario, initial_states=dataclasses.replace(scenario.initial_states,
                                                                                    seed=seed))
    if steps is not None:
        task = scenario.task
        scenario = scenario.with_task(task.with_steps(steps))
    return scenario


def check_arm_controllers(controllers: tuple[str, ...]) -> None:
    """Refuse (ConfigError) a controller an arm does not have: the filters around a task MPC."""
    unsupported = [k for k in controllers if k not in ARM_CONTROLLERS]
    if unsupported:
        raise ConfigError(f"--controllers: {unsupported[0]} is not available on an arm (no task MPC, no nominal value); "
                          f"use {', '.join(ARM_CONTROLLERS)}")


class ArmBench:
    """An arm scenario's braking value, MPCs, filters and plant (a bench of :func:`run_comparison`)."""

    def __init__(self, scenario: ArmScenario, config: CompareConfig):
        check_arm_controllers(config.controllers)
        self.scenario, self.config = scenario, config
        self.robot = build_arm(scenario)
        n = self.robot.nq
        self.value_function = braking_value_function(scenario, self.robot)
        margin = {} if config.value_margin is None else {"value_margin": config.value_margin}
        self.settings = arm_settings(scenario, horizon=config.horizon, **margin)
        self.level = self.value_margin = float(self.settings.value_margin)
        self.model = arm_filter_model(scenario, self.robot)
        self.control_lower, self.control_upper = self.model.control_lower, self.model.control_upper
        self.steps, self.time_step = scenario.task.steps, scenario.task.time_step
        self.goal_tolerance = scenario.task.arrival_radius  # the time-to-goal column: first within it
        self._goal = np.array(scenario.task.goal, dtype=float)
        self._unit = RateDisturbance(tuple(range(n, 2 * n)), (ARM_DISTURBANCE_UNIT,) * n, 2 * n)
        self._controllers: dict[str, Controller] = {}

    def controller(self, key: str) -> Controller:
        if key not in self._controllers:
            vf = self.value_function if key == "sv-mpc" else None
            mpc = make_arm_controller(self.scenario, vf, self.settings, self.robot)
            self._controllers[key] = mpc if key in ("sv-mpc", "baseline") else make_filter(
                key, mpc, self.value_function, self.model, self.level, self.config.alpha)
        return self._controllers[key]

    def plant(self, level_index: int, trial: int) -> Plant:
        config = self.config
        draw = DisturbanceDraw(self._unit.scaled(config.levels[level_index]), config.mode,
                               (config.seed, trial, level_index))
        return compare_plant(self.scenario, self.robot, config.mismatch, draw, adversary=self.value_function)

    def goal_distance(self, state: np.ndarray) -> float:
        return float(np.linalg.norm(self.robot.ee_position(state[: self.robot.nq]) - self._goal))

    def running_cost(self, x: np.ndarray, u: np.ndarray) -> float:
        return self.time_step * self.goal_distance(x)


@dataclass(frozen=True)
class ArmCompareSpec:
    """Rebuilds an :class:`ArmBench` in a worker."""

    scenario: ArmScenario
    config: CompareConfig

    def build(self) -> ArmBench:
        return ArmBench(self.scenario, self.config)


def arm_comparison_setup(scenario: ArmScenario, config: CompareConfig) -> ComparisonSetup:
    """An arm with its braking value (``[initial_states]`` seeded with ``config.seed``)."""
    seeded = arm_run_scenario(scenario, seed=config.seed)
    bench = ArmBench(seeded, config)
    states = initial_states(seeded, bench.robot, bench.value_function, config.trials)
    facts = dict(
        disturbance_unit={"joint_acceleration_rad_s2": ARM_DISTURBANCE_UNIT},
        unit_text=f"|d_a| <= {ARM_DISTURBANCE_UNIT:g} rad/s^2 on every joint",
        plant=bench.plant(0, 0).description,
        mismatch_text=f"plant link masses and inertias x {1 + 0.1 * config.mismatch:g}",
        value={"name": "braking", "level": bench.level}, level=bench.level,
        initial_states_from="the scenario's [initial_states] recipe within {V_b >= 0}, seeded with --seed",
        cost_definition="sum over executed steps of dt * ||FK(q) - goal|| (m*s)",
        failure_definition="a collision sphere in an obstacle, a joint out of range or over its speed limit, "
                           "at any plant substep" + ("; two of the arm's checked spheres overlapping "
                                                     "([collision] self = true)" if seeded.self_collision else ""),
        goal_tolerance=bench.goal_tolerance)
    return ComparisonSetup(seeded.to_dict(), ArmCompareSpec(seeded, config), bench, states,
                           {**arm_run_identity(seeded), "value": "braking"}, facts, source=seeded.source)


def run_arm_comparison(scenario: ArmScenario, config: CompareConfig, progress: bool = True,
                       log: Callable[[str], None] = print, executor: Executor | None = None,
                       record: RecordSettings | None = None) -> dict[str, Any]:
    """The comparison on an arm (:func:`~svmpc.studies.compare_study.run_setup_comparison`).

    ``record`` keeps the finished rollouts (``--resume`` skips them), fingerprinted by the scenario, its
    safety hash, its URDF's SHA-256, the value and the config (not the workers)."""
    return run_setup_comparison(arm_comparison_setup(scenario, config), config, progress, log, executor, record)


def compare_plant(scenario: ArmScenario, robot: Any, mismatch: float = 0.0, draw: DisturbanceDraw | None = None,
                  adversary: Any | None = None) -> Plant:
    """The study's plant (:class:`~svmpc.studies.arm_trial.ArmPlant`) for compare and sweep: every link's mass
    and inertia x (1 + 0.1 K), a bounded joint-acceleration disturbance (``adversary``: the worst case's value)."""
    factor = 1.0 + MISMATCH_UNIT * check_mismatch(mismatch)
    sample = draw.sampler(adversary) if draw is not None and not draw.disturbance.is_zero else None
    n = robot.nq
    push = None if sample is None else (lambda x: np.asarray(sample(x), dtype=float)[n:])
    plant = ArmPlant(scenario, robot, push=push,
                     scales=None if factor == 1.0 else (factor,) * (robot.model.njoints - 1)).closed_loop_plant()
    text = f"pinocchio ABA, {scenario.task.plant_substeps} semi-implicit Euler substeps"
    if mismatch:
        text += f"; link masses and inertias x {factor:g}"
    if sample is not None:
        text += (f"; {draw.mode} joint-acceleration disturbance |d| <= "
                 f"{float(np.max(draw.disturbance.bound_vector)):g} rad/s^2")
    return dataclasses.replace(plant, description=text)
