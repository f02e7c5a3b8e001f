"""The arm study's value functions by name: ``--value braking | extended | learned | none``.

``braking`` is the certified braking set of any arm.  ``learned`` (the DeepReach
value's verified union with the braking set) and ``extended`` (alias
``braking-extended``: the braking set with its cylinder term relaxed by a verified
constant) are verified for the paper's iiwa scenario only; on any other arm
scenario they are a one-line ConfigError.  Their factories import JAX, so they
are imported when asked for.
"""

from __future__ import annotations

from typing import Any, Callable

from svmpc.control.arm_controllers import braking_value_function
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm

ValueFactory = Callable[[ArmScenario, FixedBaseArm], SafetyValueFunction]


def _paper_only(name: str, factory: Callable[[], Callable[[Any, Any], Any]]) -> ValueFactory:
    """A factory for the paper's scenario only (its records were verified there)."""

    def build(scenario: Any, robot: Any) -> Any:
        paper = getattr(scenario, "paper", scenario)
        if paper is None:
            raise ConfigError(f"--value {name} is verified for the paper's iiwa scenario only, not "
                              f"{scenario.name!r}; use --value braking")
        return factory()(paper, robot)

    return build


def _learned() -> Callable[[Any, Any], Any]:
    from svmpc.safety.learned.union_value_function import union_value_factory

    return union_value_factory


def _extended() -> Callable[[Any, Any], Any]:
    from svmpc.safety.braking_extension import braking_extension_factory

    return braking_extension_factory


VALUE_FACTORIES: dict[str, ValueFactory] = {
    "braking": braking_value_function,
    "extended": _paper_only("extended", _extended),
    "braking-extended": _paper_only("extended", _extended),  # the old name
    "learned": _paper_only("learned", _learned),
}


def register_value_factory(name: str, factory: ValueFactory) -> None:
    """Make ``--value NAME`` available to the arm study (your own value function)."""
    VALUE_FACTORIES[name] = factory


def make_value_function(name: str, scenario: ArmScenario, robot: FixedBaseArm) -> SafetyValueFunction | None:
    """The named value function, or None for ``"none"`` (baseline only)."""
    if name == "none":
        return None
    if name not in VALUE_FACTORIES:
        raise ConfigError(f"unknown value function '{name}'; available: none, {', '.join(sorted(VALUE_FACTORIES))}")
    return VALUE_FACTORIES[name](scenario, robot)
