"""Scenarios that ship with svmpc, by name: ``svmpc VERB NAME`` is ``svmpc VERB --scenario <its file>``.

The paper's Dubins car is the planar scenario ``dubins``; its file is ordinary data in the
planar ``[system]`` format, read by the same loader as a user's file.
"""

from __future__ import annotations

from pathlib import Path

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.errors import ConfigError

SHIPPED = {  # name -> file under svmpc/config/scenarios
    "dubins": "dubins.toml",
}


def shipped_names() -> tuple[str, ...]:
    """The names of the shipped scenarios."""
    return tuple(SHIPPED)


def shipped_path(name: str) -> Path:
    """The file of a shipped scenario (ConfigError naming the choices for an unknown name)."""
    try:
        return shipped_scenario_path(SHIPPED[name])
    except KeyError:
        raise ConfigError(f"no shipped scenario '{name}': choose one of {', '.join(SHIPPED)}") from None


def load_shipped(name: str):  # -> Scenario (imported lazily: the loader needs jax)
    """The shipped scenario ``name``."""
    from svmpc.scenarios.scenario_file import load_scenario

    return load_scenario(shipped_path(name))
