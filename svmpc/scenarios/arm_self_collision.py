"""An arm scenario's self-collision switch, ``[collision] self = true``, and the sphere pairs it checks.

``self`` (default false: nothing changes) keeps the arm's collision spheres apart
from each other as well as from the obstacles, in the MPC's rows, the braking
value and the study's plant (svmpc.geometry.self_collision).  ``srdf`` names the
SRDF whose ``<disable_collisions>`` pairs are skipped; a robot shipped offline
uses its package's SRDF when it has one (svmpc.systems.robot_descriptions), any
other robot falls back to the adjacency rule.  The spheres checked are the
arm's own (the mode's) plus, in the default mode, spheres fitted to the
collision geometry of the links that no joint moves (the base), which the
obstacle rows leave out; the base's spheres are grown by the scenario's padding
as the others are (the pairs are built by :func:`svmpc.scenarios.arm_setup.self_collision`).
Self-collision needs whole-arm spheres: the end-effector mode is refused.
"""

from __future__ import annotations

from typing import Any, Mapping

from svmpc.config.input_files import check_path_argument
from svmpc.errors import ConfigError
from svmpc.geometry.self_collision import SelfPairRule
from svmpc.systems.srdf_files import LinkPair, read_srdf_disabled

SELF_COLLISION_KEYS = {"self", "srdf"}


def parse_self_collision(table: Any, where: str, mode: str,
                         robot_table: Mapping[str, Any]) -> tuple[bool, tuple[LinkPair, ...] | None]:
    """``[collision] self`` and ``srdf``: (on, the SRDF's disabled link pairs or None for the fallback)."""
    if not isinstance(table, Mapping):
        return False, None
    on = table.get("self", False)
    if not isinstance(on, bool):
        raise ConfigError(f"{where}.self: expected true or false, got {on!r:.40}")
    if "srdf" in table and not on:
        raise ConfigError(f"{where}.srdf: only used with self = true")
    if not on:
        return False, None
    if mode == "end-effector":
        raise ConfigError(f"{where}.self: self-collision needs whole-arm spheres (mode 'default' or 'listed'), "
                          "not the end-effector point")
    if "srdf" in table:
        raw = table["srdf"]
        if not isinstance(raw, str) or not raw:
            raise ConfigError(f"{where}.srdf: expected an SRDF file path, got {raw!r:.40}")
        check_path_argument(raw, f"{where}.srdf", ConfigError)
        return True, read_srdf_disabled(raw)
    name = robot_table.get("name")
    if isinstance(name, str) and name:
        from svmpc.systems.robot_descriptions import robot_description

        srdf = robot_description(name).srdf_path
        if srdf is not None:
            return True, read_srdf_disabled(srdf)
    return True, None


def self_collision_description(srdf_disabled: tuple[LinkPair, ...] | None) -> dict:
    """What the self-collision check depends on beyond the spheres (part of the scenario's safety hash)."""
    return SelfPairRule(srdf_disabled).describe()
