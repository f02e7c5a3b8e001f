"""Registers the verified arm values with the arm study: ``--value learned`` and ``--value extended``.

``learned``: the DeepReach value's verified union with the braking set; ``extended``
(alias ``braking-extended``): the braking set with its cylinder term relaxed by the
verified constant c.  Both are verified for the paper's iiwa scenario only; on any
other arm scenario the factory is a one-line ConfigError.
"""

from __future__ import annotations

from typing import Any, Callable

from svmpc.errors import ConfigError
from svmpc.safety.braking_extension import braking_extension_factory
from svmpc.safety.learned.union_value_function import union_value_factory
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
    register_value_factory("learned", _on_paper_scenario(union_value_factory))
    register_value_factory("extended", _on_paper_scenario(braking_extension_factory))
    register_value_factory("braking-extended", _on_paper_scenario(braking_extension_factory))  # the old name


_register()
