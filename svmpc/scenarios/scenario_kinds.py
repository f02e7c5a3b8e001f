"""The two scenario kinds, planar (``[system]``) and arm (``[robot]``), behind one loader.

:func:`load_any_scenario` reads a file (or a shipped name) and returns a planar
:class:`~svmpc.scenarios.scenario.Scenario` or an
:class:`~svmpc.scenarios.arm_scenario.ArmScenario`; the public ``svmpc.load_scenario`` is this
function, so ``compute_value``, ``Controller.for_scenario`` and ``run_rollout`` take either.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from svmpc.config.input_files import check_path_argument
from svmpc.config.toml_fields import read_toml
from svmpc.errors import ConfigError


def file_kind(data: dict[str, Any], where: str) -> str:
    """``planar`` or ``arm`` from a scenario file's top-level tables (ConfigError for anything else)."""
    if "robot" in data:
        return "arm"
    if "cylinder" in data or "arm" in data:
        raise ConfigError(f"{where}: the [arm] + [cylinder] format is gone; write the arm as an arm scenario "
                          f"([robot], [[obstacles]] with type = \"cylinder\"), as the shipped "
                          f"svmpc/config/scenarios/kuka.toml does")
    if "vehicle" in data:
        raise ConfigError(f"{where}: the [vehicle] format is gone; write the car as a planar scenario "
                          f"([system] kind = \"dubins4d\", obstacles with kind = \"disc\"), as the shipped "
                          f"svmpc/config/scenarios/dubins.toml does")
    if "system" in data:
        return "planar"
    raise ConfigError(f"{where}: no [system] or [robot] table, so not a scenario file "
                      f"(docs/custom_systems.md, docs/arms.md)")


def load_any_scenario(path_or_name: str | Path) -> Any:  # -> Scenario | ArmScenario
    """A scenario of either kind from its file, or a shipped scenario by name (``dubins``, ``kuka``, ``kuka-paper``)."""
    from svmpc.scenarios.shipped import SHIPPED, load_shipped

    if isinstance(path_or_name, str) and path_or_name in SHIPPED:
        return load_shipped(path_or_name)
    path = check_path_argument(path_or_name, "scenario", ConfigError)
    if file_kind(read_toml(Path(path)), f"scenario {path}") == "arm":
        from svmpc.scenarios.arm_scenario import load_arm_scenario

        return load_arm_scenario(path)
    from svmpc.scenarios.scenario_file import load_scenario

    return load_scenario(path)
