"""The arm study's value functions by name: ``--value braking | extended[:DIR] | learned[:DIR] | none``.

``braking`` is the certified braking set of any arm.  ``learned`` (the DeepReach
value's verified union with the braking set) and ``extended`` (alias
``braking-extended``: the braking set with its obstacle clearance relaxed by a
verified constant) read a verification record made for the scenario's safety hash:
``learned:DIR`` the checkpoint folder DIR (``svmpc value --scenario F --learned --out
DIR``, then ``svmpc verify --scenario F --mode learned --value DIR``), ``extended:DIR``
the record DIR/extension.json (``svmpc verify --scenario F --mode extended --value
DIR``).  Without ``:DIR`` they read the records shipped for the paper's iiwa
in the paper's setting
(svmpc/config/scenarios/kuka_paper.toml).  A missing record, or one made for another
scenario, is a one-line ArtifactError.  Their factories import JAX, so they are
imported when asked for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from svmpc.config.input_files import check_path_argument
from svmpc.control.arm_controllers import braking_value_function
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm

ValueFactory = Callable[[ArmScenario, FixedBaseArm], SafetyValueFunction]
RECORD_VALUES = ("extended", "braking-extended", "learned")  # the values that take a record folder (NAME:DIR)


def _learned(scenario: Any, robot: Any, folder: Path | None = None) -> Any:
    from svmpc.safety.learned.union_value_function import union_value_factory

    return union_value_factory(scenario, robot, folder)


def _extended(scenario: Any, robot: Any, folder: Path | None = None) -> Any:
    from svmpc.safety.braking_extension import braking_extension_factory

    return braking_extension_factory(scenario, robot, folder)


VALUE_FACTORIES: dict[str, ValueFactory] = {
    "braking": braking_value_function,
    "extended": _extended,
    "braking-extended": _extended,  # the old name
    "learned": _learned,
}


def register_value_factory(name: str, factory: ValueFactory) -> None:
    """Make ``--value NAME`` available to the arm study (your own value function)."""
    VALUE_FACTORIES[name] = factory


def split_value_name(name: str) -> tuple[str, Path | None]:
    """``NAME`` or ``NAME:DIR`` -> (NAME, DIR or None); a folder only for the record-backed values."""
    base, sep, folder = name.partition(":")
    if not sep:
        return name, None
    if base not in RECORD_VALUES:
        raise ConfigError(f"--value {base}: takes no record folder (only {', '.join(RECORD_VALUES)} do: NAME:DIR)")
    if not folder:
        raise ConfigError(f"--value {base}: empty record folder after ':'")
    return base, Path(check_path_argument(folder, f"--value {base}", ConfigError))


def make_value_function(name: str, scenario: ArmScenario, robot: FixedBaseArm) -> SafetyValueFunction | None:
    """The named value function, or None for ``"none"`` (baseline only)."""
    if name == "none":
        return None
    base, folder = split_value_name(name)
    if base not in VALUE_FACTORIES:
        raise ConfigError(f"unknown value function '{base}'; available: none, {', '.join(sorted(VALUE_FACTORIES))}")
    if folder is None:
        return VALUE_FACTORIES[base](scenario, robot)
    return VALUE_FACTORIES[base](scenario, robot, folder)  # type: ignore[call-arg]
