"""Typed, validated configuration objects loaded from TOML files (lowest layer)."""

from svmpc.config.scenario_tables import Landmark, MpcConfig, StudyDefaults, TaskConfig, ValueGridConfig

__all__ = ["Landmark", "MpcConfig", "StudyDefaults", "TaskConfig", "ValueGridConfig"]
