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
as the others are.  Self-collision needs whole-arm spheres: the end-effector
mode is refused.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import pinocchio as pin

from svmpc.config.input_files import check_path_argument
from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import MAX_SPHERES_PER_OBJECT, CollisionSphere, SphereModel, default_spheres
from svmpc.geometry.self_collision import SelfCollision, SelfPairRule, SelfPairSelection, select_sphere_pairs
from svmpc.systems.srdf_files import LinkPair, read_srdf_disabled

if TYPE_CHECKING:
    from svmpc.scenarios.arm_scenario import ArmScenario
    from svmpc.systems.fixed_base_arm import FixedBaseArm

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


_SELECTIONS: dict[tuple, tuple[tuple[CollisionSphere, ...], SelfPairSelection]] = {}


def self_collision(scenario: "ArmScenario", robot: "FixedBaseArm",
                   spheres: tuple[CollisionSphere, ...]) -> SelfCollision:
    """The scenario's self-collision pairs among ``spheres`` (the arm's) and the base's fitted spheres.

    The pair selection (a seeded sample of the joint ranges) is computed once per process and arm.
    """
    key = (scenario.robot.key(), scenario.sphere_mode, scenario.padding, tuple(spheres), scenario.srdf_disabled,
           tuple(robot.q_lower), tuple(robot.q_upper))
    if key not in _SELECTIONS:
        every = tuple(spheres) + (_base_spheres(robot, scenario.padding) if scenario.sphere_mode == "default" else ())
        model = SphereModel(robot.model, every)
        selection = select_sphere_pairs(model, SelfPairRule(scenario.srdf_disabled), robot.q_lower, robot.q_upper)
        _SELECTIONS[key] = (every, selection)
    every, selection = _SELECTIONS[key]
    if len(selection.pairs) == 0:
        raise ConfigError(f"{scenario.name}: [collision] self = true, but no pair of the arm's spheres can touch "
                          f"(skipped: {selection.skipped})")
    return SelfCollision(SphereModel(robot.model, every), selection.pairs, selection)


def _base_spheres(robot: "FixedBaseArm", padding: float) -> tuple[CollisionSphere, ...]:
    """Spheres fitted to the collision geometry of the links no joint moves (grown by ``padding``)."""
    from svmpc.systems.robot_descriptions import RobotDescription, load_collision_model

    spec = robot.spec
    description = RobotDescription(name="scenario", urdf_path=spec.urdf_path, package_dirs=spec.package_dirs,
                                   source="scenario")
    geometry = load_collision_model(description, robot.model)
    base = pin.GeometryModel()
    for obj in geometry.geometryObjects:
        if obj.parentJoint == 0:
            base.addGeometryObject(obj)
    if base.ngeoms == 0:
        return ()
    fitted = default_spheres(robot.model, base, max_spheres=MAX_SPHERES_PER_OBJECT * base.ngeoms,
                             include_fixed_links=True)
    return tuple(CollisionSphere(s.link, s.center, s.radius + padding) for s in fitted)


def self_pairs_in_contact(collision: SelfCollision, q: np.ndarray) -> list[tuple[str, str, float]]:
    """The overlapping sphere pairs at q: (link, link, distance), nearest first."""
    distances = collision.pair_distances(q)
    links = collision.pair_links()
    return [(links[k][0], links[k][1], float(distances[k])) for k in np.argsort(distances) if distances[k] < 0.0]
