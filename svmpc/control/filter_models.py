"""The :class:`~svmpc.control.safety_filters.FilterModel` of a grid scenario's system and of any arm.

A grid scenario's system is control affine already (drift f(x), control
matrix G(x), control box); its one-step prediction is one RK4 step of the
nominal model (no disturbance).  The arm is control affine in the torque:
v' = M(q)^-1 (tau - h(q, v)), so f = (v, -M^-1 h) and G = (0; M^-1), with the
torque box; its prediction is the model's semi-implicit Euler substeps.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from svmpc.control.safety_filters import FilterModel
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.scenario import Scenario
from svmpc.systems.fixed_base_arm import FixedBaseArm

ACCELERATION_BACKOFF = 0.97  # as the arm MPC: the plant is finer than the model


def system_filter_model(scenario: Scenario) -> FilterModel:
    """f, G and the box of the scenario's system; x+ = one RK4 step of dt."""
    system, dt = scenario.system, scenario.task.time_step

    def affine(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(system.drift(x), dtype=float), np.asarray(system.control_matrix(x), dtype=float)

    return FilterModel(predict=lambda x, u: system.rk4_step(x, u, dt), affine=affine,
                       control_lower=np.asarray(system.control_lower, dtype=float),
                       control_upper=np.asarray(system.control_upper, dtype=float))


def arm_filter_model(scenario: ArmScenario, robot: FixedBaseArm) -> FilterModel:
    """The arm's f, G (torque input), torque box and acceleration box; x+ = the model's flow over one step.

    The acceleration box a_lo <= M^-1 (tau - h) <= a_hi (the arm MPC's rows, at 97 % as its back-off) is
    linear in tau: the CBF-QP keeps it as ``rows``.
    """
    model, data = robot.model, robot.model.createData()
    dt, substeps, n = scenario.task.time_step, scenario.task.plant_substeps, robot.nq
    limits = np.asarray(robot.torque_limits, dtype=float)

    def affine(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, v = x[:n], x[n:]
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        inverse = np.linalg.inv(mass)
        bias = pin.rnea(model, data, q, v, np.zeros(n))
        drift = np.concatenate([v, -inverse @ bias])
        return drift, np.vstack([np.zeros((n, n)), inverse])

    a_lo = ACCELERATION_BACKOFF * np.asarray(scenario.acceleration_lower, dtype=float)
    a_hi = ACCELERATION_BACKOFF * np.asarray(scenario.acceleration_upper, dtype=float)

    def rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        drift, matrix = affine(x)
        inverse, bias_acceleration = matrix[n:], drift[n:]
        return inverse, a_lo - bias_acceleration, a_hi - bias_acceleration

    return FilterModel(predict=lambda x, u: robot.step(x, u, dt, substeps), affine=affine,
                       control_lower=-limits, control_upper=limits, rows=rows)
