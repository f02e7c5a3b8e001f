"""Scenarios that ship with svmpc, by name: ``svmpc VERB NAME`` is ``svmpc VERB --scenario <its file>``.

The paper's Dubins car is the planar scenario ``dubins`` and its iiwa arm the arm scenario ``kuka``;
their files are ordinary data in the planar ``[system]`` and arm ``[robot]`` formats, read by the same
loaders as a user's files.
"""

from __future__ import annotations

from pathlib import Path

from svmpc.config.toml_fields import shipped_scenario_path
from svmpc.errors import ConfigError

SHIPPED = {  # name -> (file under svmpc/config/scenarios, its kind: svmpc.cli.command_shape.KINDS)
    "dubins": ("dubins.toml", "planar"),
    "kuka": ("kuka.toml", "arm"),  # the paper's iiwa, checked with its whole body
    "kuka-paper": ("kuka_paper.toml", "arm"),  # the paper's own setting: the end-effector point only
}


def shipped_names() -> tuple[str, ...]:
    """The names of the shipped scenarios."""
    return tuple(SHIPPED)


def shipped_path(name: str) -> Path:
    """The file of a shipped scenario (ConfigError naming the choices for an unknown name)."""
    try:
        return shipped_scenario_path(SHIPPED[name][0])
    except KeyError:
        raise ConfigError(f"no shipped scenario '{name}': choose one of {', '.join(SHIPPED)}") from None


def shipped_kind(name: str) -> str:
    """The kind of the shipped scenario ``name``: ``planar`` or ``arm``."""
    shipped_path(name)  # ConfigError for an unknown name
    return SHIPPED[name][1]


def load_shipped(name: str):  # -> Scenario | ArmScenario (imported lazily: the loaders need jax, pinocchio)
    """The shipped scenario ``name``, planar or arm."""
    if shipped_kind(name) == "arm":
        from svmpc.scenarios.arm_scenario import load_arm_scenario

        return load_arm_scenario(shipped_path(name))
    from svmpc.scenarios.scenario_file import load_scenario

    return load_scenario(shipped_path(name))
