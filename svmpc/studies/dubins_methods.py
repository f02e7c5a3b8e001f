"""The methods of the Dubins study and how each is built and simulated, on the generic path.

The paper's scenario file is converted once to a generic scenario
(:func:`svmpc.scenarios.paper_scenarios.scenario_from_dubins`); its MPC is the
generic JAX-derived model unless ``model="hand-written"`` asks for the
hand-written Dubins action model (kept as a measured optimisation and a
cross-check: same rows, same Euler step; see docs/custom_systems.md).
"""

from __future__ import annotations

import functools
from dataclasses import replace

from svmpc.config.dubins_scenario import DubinsScenario, MpcConfig
from svmpc.control import DubinsProblemBuilder, MpcController
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.paper_scenarios import scenario_from_dubins
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import Plant
from svmpc.studies import scenario_study
from svmpc.studies.scenario_study import Method, study_methods  # noqa: F401  (the study's methods)

# generic: the scenario's system through SystemProblemBuilder with [mpc] node_backend; python / native: the
# same with that backend forced (svmpc.control.node_backend); hand-written: DubinsProblemBuilder
MODELS = ("generic", "python", "native", "hand-written")


@functools.lru_cache(maxsize=16)
def generic_scenario(scenario: DubinsScenario) -> Scenario:
    """The generic scenario of a Dubins scenario (converted once per process)."""
    return scenario_from_dubins(scenario)


def build_controller(
    scenario: DubinsScenario, method: Method, value_function: SafetyValueFunction | None,
    mpc: MpcConfig | None = None, model: str = "generic",
) -> MpcController:
    """The MPC of ``method`` for ``scenario`` (value function used only by SV-MPC); ``mpc`` overrides [mpc]."""
    if model not in MODELS:
        raise ConfigError(f"--model must be one of {', '.join(MODELS)}, got {model!r}")
    if mpc is not None:
        scenario = replace(scenario, mpc=mpc)
    builder = None
    if model == "hand-written":
        builder = DubinsProblemBuilder.from_scenario(scenario, path_margin=scenario.mpc.path_margin)
    elif model in ("python", "native"):
        scenario = replace(scenario, mpc=replace(scenario.mpc, node_backend=model))
    return scenario_study.build_controller(generic_scenario(scenario), method, value_function, builder)


def scenario_plant(scenario: DubinsScenario) -> Plant:
    """The study's plant: RK4 with 4 substeps per 10 ms, speed clamped (see svmpc.simulation.system_plant)."""
    from svmpc.simulation.system_plant import scenario_plant as generic_plant

    return generic_plant(generic_scenario(scenario))


def goal_distance_cost(scenario: DubinsScenario):
    """The paper's running cost r(x) = ||(px, py) - goal||, times dt (cost in m*s)."""
    return scenario_study.goal_distance_cost(generic_scenario(scenario))
