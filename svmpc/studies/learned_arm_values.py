"""Registers the learned arm values with the arm study: ``--value learned``, ``learned-union``, ``braking-extended``.

They are trained and verified for the paper's iiwa scenario only; on any other
arm scenario the factory is a one-line ConfigError.
"""

from __future__ import annotations

from typing import Any, Callable

from svmpc.errors import ConfigError
from svmpc.safety.learned.braking_extension import braking_extension_factory, learned_extension_factory
from svmpc.safety.learned.learned_value_function import learned_value_factory
from svmpc.studies.arm_study import register_value_factory


def _on_paper_scenario(factory: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    def build(scenario: Any, robot: Any) -> Any:
        paper = getattr(scenario, "paper", scenario)
        if paper is None:
            raise ConfigError(f"the learned arm values are trained and verified for the paper's iiwa scenario "
                              f"only, not {scenario.name!r}; use --value braking")
        return factory(paper, robot)

    return build


def _register() -> None:
    register_value_factory("learned", _on_paper_scenario(learned_extension_factory))  # the learned relaxation field
    register_value_factory("learned-union", _on_paper_scenario(learned_value_factory))  # the DeepReach union
    register_value_factory("braking-extended", _on_paper_scenario(braking_extension_factory))


_register()
