"""The arm's plant as a :class:`~svmpc.simulation.closed_loop.Plant`: ABA substeps, disturbance, mass error.

One control period integrates pinocchio's ABA with the scenario's semi-implicit
Euler substeps (as the arm study does).  A bounded joint-acceleration
disturbance (a :class:`DisturbanceDraw` on the speed rates) is added to ABA's
acceleration at every substep; ``mismatch`` K scales every link's mass and
rotational inertia by (1 + 0.1 K).  The failure margin of a stepped state is
the minimum over the step's substeps of l = min(sphere-obstacle distances,
joint-range margins, speed margins), so a graze between control instants counts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.disturbance_models import DisturbanceDraw
from svmpc.simulation.model_mismatch import MISMATCH_UNIT, check_mismatch
from svmpc.systems.fixed_base_arm import FixedBaseArm

SPEED_TOLERANCE = 1e-3  # relative, as the arm study counts a speed-limit violation


def joint_margins(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 2n joint-range margins (q - lower, upper - q), >= 0 inside the range."""
    return np.concatenate([q - lower, upper - q])


MAX_INERTIA_ERROR = 0.5  # relative: a link's mass stays at least half the model's


def link_scales(robot: FixedBaseArm, bound: float, seed: int, trial: int) -> tuple[float, ...]:
    """Per moving link, 1 - bound or 1 + bound: trial 0 every link heavier, trial 1 every link lighter (the
    uniform corners: all gravity errors of one sign), every later trial a seeded corner (seed and trial pick it)."""
    links = robot.model.njoints - 1
    if trial in (0, 1):
        signs = np.full(links, 1.0 if trial == 0 else -1.0)
    else:
        signs = np.random.default_rng([int(seed), int(trial), 0x1E77]).choice((-1.0, 1.0), size=links)
    return tuple(float(1.0 + bound * s) for s in signs)


def scaled_links(model: pin.Model, scales: tuple[float, ...] | list[float]) -> pin.Model:
    """A copy of ``model`` with link j's mass and rotational inertia (about its centre of mass) times scales[j-1]."""
    scaled = model.copy()
    for j, factor in enumerate(scales, start=1):
        inertia = model.inertias[j]
        scaled.inertias[j] = pin.Inertia(inertia.mass * factor, inertia.lever, inertia.inertia * factor)
    return scaled


def heavier_robot(scenario: ArmScenario, mismatch: float) -> FixedBaseArm:
    """The scenario's arm with every link's mass and rotational inertia times (1 + 0.1 K)."""
    robot = build_arm(scenario)
    factor = 1.0 + MISMATCH_UNIT * check_mismatch(mismatch)
    if factor != 1.0:
        robot.model = scaled_links(robot.model, [factor] * (robot.model.njoints - 1))
        robot.data = robot.model.createData()
    return robot


def arm_plant(scenario: ArmScenario, mismatch: float = 0.0, draw: DisturbanceDraw | None = None,
              adversary: Any | None = None) -> Plant:
    """The arm's plant (see the module docstring); ``adversary`` is the worst case's value."""
    robot = heavier_robot(scenario, mismatch)
    model, data = robot.model, robot.model.createData()
    collision = arm_collision(scenario, build_arm(scenario))
    n = robot.nq
    substeps = scenario.task.plant_substeps
    h = scenario.task.time_step / substeps
    sample = draw.sampler(adversary) if draw is not None and not draw.disturbance.is_zero else None
    speed_limit = robot.v_max * (1.0 + SPEED_TOLERANCE)

    def margin_at(q: np.ndarray, v: np.ndarray) -> float:
        return min(float(collision.pair_distances(q).min()),
                   float(np.min(joint_margins(q, robot.q_lower, robot.q_upper))),
                   float(np.min(speed_limit - np.abs(v))))

    last: dict[str, Any] = {"state": None, "margin": np.inf}

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        q, v = np.array(x[:n], dtype=float), np.array(x[n:], dtype=float)
        push = np.zeros(n) if sample is None else np.asarray(sample(x), dtype=float)[n:]
        worst = np.inf
        for _ in range(substeps):
            v = v + h * (pin.aba(model, data, q, v, u) + push)
            q = q + h * v
            worst = min(worst, margin_at(q, v))
        state = np.concatenate([q, v])
        last["state"], last["margin"] = state, worst
        return state

    def failure_margin(x: np.ndarray) -> float:
        if last["state"] is not None and np.array_equal(last["state"], x):
            return float(last["margin"])
        return margin_at(np.asarray(x[:n], dtype=float), np.asarray(x[n:], dtype=float))

    text = f"pinocchio ABA, {substeps} semi-implicit Euler substeps"
    if mismatch:
        text += f"; link masses and inertias x {1.0 + MISMATCH_UNIT * mismatch:g}"
    if sample is not None:
        text += f"; {draw.mode} joint-acceleration disturbance |d| <= {float(np.max(draw.disturbance.bound_vector)):g} rad/s^2"
    return Plant(step=step, failure_margin=failure_margin, description=text)
