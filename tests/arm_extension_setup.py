"""Shared setup of the braking-extension tests: the default arm scenario and states of an extension E_level."""

from __future__ import annotations

import numpy as np

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
from svmpc.safety.braking_extension import BatchBrakingValue, sample_extension



def arm_extension_setup(level: float, count: int, seed: int):
    """(scenario, robot, spec, V_b, batch V_b, ``count`` states of E_level, the relaxation each needs)."""
    scenario = load_arm_scenario(shipped_scenario_path("kuka_paper.toml"))
    robot = build_arm(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    batch = BatchBrakingValue(spec)
    states, needed = sample_extension(batch, spec, level, count, np.random.default_rng(seed))
    return scenario, robot, spec, braking, batch, states, needed
