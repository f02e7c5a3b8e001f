"""Build an arm scenario's parts: the arm model, its collision spheres among the obstacles.

:func:`build_arm` loads the scenario's URDF; :func:`arm_collision` gives the
spheres (the end-effector point, spheres fitted to the URDF's collision
geometry and grown by the scenario's padding, or the listed ones; listed
spheres replace the fitted ones of their link) with the obstacles; :func:`mesh_referee`
the URDF's collision meshes against the obstacles (the study's stricter referee), and against each
other with ``[collision] self = true`` (svmpc.geometry.mesh_self_referee); :func:`self_collision` the
sphere pairs that ``[collision] self = true`` checks.
"""

from __future__ import annotations

import pinocchio as pin

from svmpc.errors import ConfigError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.geometry.arm_spheres import MAX_SPHERES_PER_OBJECT, CollisionSphere, SphereModel, default_spheres
from svmpc.geometry.self_collision import SelfCollision, SelfPairRule, SelfPairSelection, select_sphere_pairs
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm


def build_arm(scenario: ArmScenario) -> FixedBaseArm:
    """The scenario's arm model (a fresh instance with its own pinocchio data)."""
    return FixedBaseArm(scenario.robot)


def collision_spheres(scenario: ArmScenario, robot: FixedBaseArm) -> tuple[CollisionSphere, ...]:
    """The scenario's spheres: see the module docstring."""
    listed = tuple(scenario.spheres)
    if scenario.sphere_mode == "listed":
        return listed
    if scenario.sphere_mode == "end-effector":
        frame = robot.model.frames[robot.ee_frame_id]
        link = robot.model.frames[frame.parentFrame].name
        return (CollisionSphere(link, tuple(scenario.robot.tool_offset), 0.0),) + listed  # type: ignore[arg-type]
    key = (scenario.robot.key(), scenario.max_spheres)
    if key not in _FITTED:
        _FITTED[key] = _fit_spheres(robot, scenario.max_spheres)
    fitted = tuple(CollisionSphere(s.link, s.center, s.radius + scenario.padding) for s in _FITTED[key])
    replaced = {s.link for s in listed}
    return tuple(s for s in fitted if s.link not in replaced) + listed


_FITTED: dict[tuple, tuple[CollisionSphere, ...]] = {}


def _fit_spheres(robot: FixedBaseArm, max_spheres: int) -> tuple[CollisionSphere, ...]:
    from svmpc.systems.robot_descriptions import RobotDescription, load_collision_model

    spec = robot.spec
    description = RobotDescription(name="scenario", urdf_path=spec.urdf_path, package_dirs=spec.package_dirs,
                                   source="scenario")
    geometry = load_collision_model(description, robot.model)
    return tuple(default_spheres(robot.model, geometry, max_spheres=max_spheres))


def arm_collision(scenario: ArmScenario, robot: FixedBaseArm) -> ArmCollision:
    """The scenario's collision spheres on ``robot`` among its obstacles."""
    spheres = collision_spheres(scenario, robot)
    if not spheres:
        raise ConfigError(f"{scenario.name}: the arm has no collision spheres")
    pairs = None
    if scenario.self_collision:
        pairs = self_collision(scenario, robot, spheres)
    return ArmCollision(SphereModel(robot.model, spheres), tuple(scenario.obstacles), pairs)


def mesh_referee(scenario: ArmScenario, robot: FixedBaseArm) -> MeshReferee:
    """The referee of ``scenario`` on ``robot``: the URDF's collision meshes against the obstacles."""
    from svmpc.systems.robot_descriptions import RobotDescription, load_collision_model

    description = RobotDescription(name=scenario.robot_name, urdf_path=scenario.robot.urdf_path,
                                   package_dirs=scenario.robot.package_dirs, source="scenario")
    geometry = load_collision_model(description, robot.model)
    self_referee = None
    if scenario.self_collision:
        from svmpc.geometry.mesh_self_referee import MeshSelfReferee

        self_referee = MeshSelfReferee(robot.model, geometry, SelfPairRule(scenario.srdf_disabled), robot.q_lower,
                                       robot.q_upper, where=scenario.name)
    return MeshReferee(robot.model, geometry, scenario.obstacles, where=scenario.name, self_referee=self_referee)


_SELECTIONS: dict[tuple, tuple[tuple[CollisionSphere, ...], SelfPairSelection]] = {}


def self_collision(scenario: ArmScenario, robot: FixedBaseArm,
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


def _base_spheres(robot: FixedBaseArm, padding: float) -> tuple[CollisionSphere, ...]:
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
