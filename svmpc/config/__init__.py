"""Typed, validated configuration objects loaded from TOML files (lowest layer)."""

from svmpc.config.dubins_scenario import (
    ArenaConfig,
    CircleObstacle,
    DubinsScenario,
    MpcConfig,
    TaskConfig,
    ValueGridConfig,
    VehicleConfig,
    default_dubins_scenario_path,
    load_dubins_scenario,
)

__all__ = [
    "ArenaConfig",
    "CircleObstacle",
    "DubinsScenario",
    "MpcConfig",
    "TaskConfig",
    "ValueGridConfig",
    "VehicleConfig",
    "default_dubins_scenario_path",
    "load_dubins_scenario",
]
