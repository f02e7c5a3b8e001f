"""Scenarios: a system, its failure geometry, a task and the value/MPC settings, in code or TOML."""

from svmpc.scenarios.custom_cost import CustomCost
from svmpc.scenarios.scenario import Scenario
from svmpc.scenarios.scenario_file import load_scenario, parse_scenario

__all__ = ["CustomCost", "Scenario", "load_scenario", "parse_scenario"]
