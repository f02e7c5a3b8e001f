"""svmpc: Safety Value MPC.

Model predictive control whose terminal constraint is a Hamilton-Jacobi safety
value function, so that any task cost can be optimised without ever entering
the failure set.  Layers (each imports only those before it):
config -> systems -> geometry -> scenarios -> safety -> control -> simulation
-> studies -> plots -> cli.

The public API (imported lazily, so ``import svmpc`` stays cheap)::

    import jax.numpy as jnp
    import svmpc

    scenario = svmpc.load_scenario("examples/dubins4d.toml")   # or svmpc.load_shipped("dubins")
    value = svmpc.compute_value(scenario)                      # converged HJ safety value on the grid
    controller = svmpc.Controller.for_scenario(scenario, value)
    u, record = controller.step(x)                             # one SV-MPC step from the state x
    result = svmpc.run_rollout(scenario, value, x)             # SV-MPC on the RK4 plant
    report = svmpc.run_study(scenario)                         # SV-MPC against the baseline, seeded trials

    arm = svmpc.load_scenario("examples/arms/panda_table.toml")  # an arm: the same four calls
    braking = svmpc.compute_value(arm)                         # its certified braking set V_b

    system = svmpc.JaxControlAffineSystem(...)                 # or your own dynamics in jax.numpy
    failure = svmpc.PlanarFailureGeometry((0, 1), svmpc.Arena(-5, 5, -5, 5), (svmpc.Disc((0, 0), 1.0),))
    scenario = svmpc.Scenario("mine", system, failure, svmpc.TaskConfig((4, 0), 5.0, 0.01),
                              svmpc.ValueGridConfig((31, 31, 24)))

See docs/custom_systems.md.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    # systems
    "JaxControlAffineSystem": "svmpc.systems.jax_system",
    "StateAxis": "svmpc.systems.jax_system",
    "SaturatedAxis": "svmpc.systems.control_affine",
    "builtin_system": "svmpc.systems.builtin_systems",
    "BUILTIN_SYSTEMS": "svmpc.systems.builtin_systems",
    "RateDisturbance": "svmpc.systems.rate_disturbance",
    "disturbance_from_bounds": "svmpc.systems.rate_disturbance",
    # geometry
    "Arena": "svmpc.geometry", "Disc": "svmpc.geometry", "Box": "svmpc.geometry",
    "ConvexPolygon": "svmpc.geometry", "HalfPlane": "svmpc.geometry",
    "PlanarFailureGeometry": "svmpc.geometry", "FunctionFailure": "svmpc.geometry",
    "CombinedFailure": "svmpc.geometry",
    # scenarios and their settings
    "Scenario": "svmpc.scenarios", "CustomCost": "svmpc.scenarios", "load_scenario": "svmpc.scenarios.scenario_kinds",
    "ArmScenario": "svmpc.scenarios.arm_scenario",
    "load_shipped": "svmpc.scenarios.shipped", "StudyDefaults": "svmpc.config.scenario_tables",
    "TaskConfig": "svmpc.config.scenario_tables", "ValueGridConfig": "svmpc.config.scenario_tables",
    "MpcConfig": "svmpc.config.scenario_tables", "Landmark": "svmpc.config.scenario_tables",
    # safety values
    "compute_value": "svmpc.safety.scenario_value", "load_value": "svmpc.safety.scenario_value",
    "resolve_value": "svmpc.safety.scenario_value",
    "save_value_function": "svmpc.safety.value_artifact",
    # control, simulation, studies
    "GoalDistanceCost": "svmpc.control.task_cost", "SystemProblemBuilder": "svmpc.control.system_problem",
    "MpcController": "svmpc.control.mpc_controller", "MpcSettings": "svmpc.control.settings",
    "Controller": "svmpc.control.scenario_controller",
    "scenario_plant": "svmpc.simulation.system_plant", "run_rollout": "svmpc.studies.study_kinds",
    "compare_methods": "svmpc.studies.scenario_study",
    "run_study": "svmpc.studies.study_kinds", "StudyConfig": "svmpc.studies.scenario_study",
    "ArmStudyConfig": "svmpc.studies.arm_study",
    "ScenarioSource": "svmpc.studies.scenario_study", "draw_initial_states": "svmpc.studies.scenario_study",
    "check_safe_policy": "svmpc.simulation.safe_policy_rollouts",
    "DisturbanceDraw": "svmpc.simulation.disturbance_models",
    "run_grid_comparison": "svmpc.studies.compare_study", "CompareConfig": "svmpc.studies.compare_study",
    # figures
    "single_rollout_figure": "svmpc.plots.scenario_figures", "rollouts_figure": "svmpc.plots.scenario_figures",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


_ALIASES = {  # public name -> the name in its module
    "load_scenario": "load_any_scenario",  # either kind, from a file or a shipped name
    "run_study": "run_any_study", "run_rollout": "run_any_rollout",  # either kind
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), _ALIASES.get(name, name))
    raise AttributeError(f"module 'svmpc' has no attribute {name!r}")
