"""The arm study's plants: svmpc's (pinocchio ABA, :class:`~svmpc.studies.arm_trial.ArmPlant`) or MuJoCo's.

``--plant mujoco`` runs the closed loop in MuJoCo (:mod:`svmpc.simulation.mujoco_arm`: the scenario's URDF
compiled by MuJoCo, torque motors, the URDF's inertias, the scenario's obstacles as geoms).
:class:`MujocoArmPlant` is :class:`~svmpc.studies.arm_trial.ArmPlant` with MuJoCo's step in place of
ABA's substep, so the study judges both plants by the same checks (the spheres, the joint limits, the
acceleration box, the mesh referee) on the states each plant produces, and it adds MuJoCo's own verdict:
the smallest signed distance among MuJoCo's robot-obstacle contacts over every step and whether it went
below 0 (a link's collision geometry, a mesh's convex hull as MuJoCo collides it, touched an obstacle).
Among ``[[movers]]`` MuJoCo moves each mover's geom along its true track (in no contact: its push on the arm
is in neither plant) and gives its verdict on them too, by its own collision functions: the closest
robot-mover distance while the arm moves, and contacts while moving and at rest.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

import numpy as np

from svmpc.control.mpc_controller import MpcController
from svmpc.errors import ConfigError
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.simulation.mujoco_arm import CONTACT_GAP, MujocoArm, MujocoArmSim, build_mujoco_arm, mujoco_version
from svmpc.control.torque_observer import TorqueObserver
from svmpc.studies.arm_movers import ContactTally, MoverJudge, arm_moving
from svmpc.studies.arm_trial import PLANTS, ArmPlant, PlantError, TrialResult
from svmpc.systems.fixed_base_arm import FixedBaseArm

PlantFactory = Callable[[ArmScenario, FixedBaseArm, "PlantError | None", "MeshReferee | None", int,
                         "TorqueObserver | None", "MoverJudge | None"], ArmPlant]


def check_plant(name: str, where: str = "plant") -> str:
    """``name`` if it is one of :data:`~svmpc.studies.arm_trial.PLANTS`, else ConfigError (one line)."""
    if name not in PLANTS:
        raise ConfigError(f"{where} must be one of {', '.join(PLANTS)}, got {name!r}")
    return name


class MujocoArmPlant(ArmPlant):
    """The arm study's plant stepped by MuJoCo (one MuJoCo step per substep, at the substep's length).

    ``arm`` is a prebuilt :class:`~svmpc.simulation.mujoco_arm.MujocoArm` of the scenario (a worker builds
    it once); each plant has its own MjData.  The plant error's friction torques are applied in MuJoCo
    as on :class:`ArmPlant` (added to the command at every substep) and its link inertias are scaled in a
    copy of the MuJoCo model (the same corner per trial).  ``contact_min_distance`` keeps the smallest
    signed distance among MuJoCo's robot-obstacle contacts after every substep (at most the detection
    gap, 5 cm), and ``contact_entered`` whether it went below 0.  With ``movers`` (the trial's
    :class:`~svmpc.studies.arm_movers.MoverJudge`) MuJoCo's mover geoms follow the true tracks, and MuJoCo's
    robot-mover distances are kept apart: the closest while the arm moves, contacts while moving and at rest."""

    def __init__(self, scenario: ArmScenario, robot: FixedBaseArm, friction: PlantError | None = None,
                 referee: MeshReferee | None = None, trial: int = 0, observer: TorqueObserver | None = None,
                 arm: MujocoArm | None = None, movers: MoverJudge | None = None):
        super().__init__(scenario, robot, friction, referee, trial, observer, movers=movers)
        arm = arm if arm is not None else build_mujoco_arm(scenario, robot)
        self.mujoco_arm = arm if self.scales is None else arm.with_link_scales(self.scales)
        if not math.isclose(self.mujoco_arm.timestep, self.h, rel_tol=1e-12):
            raise ConfigError(f"the MuJoCo model steps {self.mujoco_arm.timestep:g} s, the plant's substep is "
                              f"{self.h:g} s: build it from this scenario")
        self.sim = MujocoArmSim(self.mujoco_arm)
        self.contact_min_distance, self.contact_entered = CONTACT_GAP, False
        self._at: tuple[np.ndarray, np.ndarray] | None = None  # the state MuJoCo's data holds
        self.mover_contacts = ContactTally()  # MuJoCo's robot-mover distances (at most the detection gap)
        if movers is not None:
            self.sim.move_movers(self._mover_positions(0.0))

    def _mover_positions(self, time: float) -> np.ndarray:
        assert self.movers is not None
        return np.array([mover.position_at(time) for mover in self.movers.movers], dtype=float).reshape(-1, 3)

    def _substep(self, q: np.ndarray, v: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        at = self._at
        if at is None or not (np.array_equal(at[0], q) and np.array_equal(at[1], v)):
            self.sim.set_state(q, v)  # the trial's start (or a state set from outside)
        movers = None if self.movers is None else self._mover_positions((self.substeps_done + 1) * self.h)
        q, v, a = self.sim.step(torque, movers)
        self._at = (q, v)
        distance = self.sim.contact_distance()
        self.contact_min_distance = min(self.contact_min_distance, distance)
        self.contact_entered |= distance < 0.0
        if movers is not None:
            self.mover_contacts.add(self.sim.mover_contact_distance(), arm_moving(v))
        return q.copy(), v.copy(), a

    def description(self) -> str:
        return self.mujoco_arm.describe()

    def trial_result(self, method: str, trial: int, cost: float, final: float, controller: MpcController,
                     path: list) -> TrialResult:
        result = super().trial_result(method, trial, cost, final, controller, path)
        result = replace(result, contact_min_distance=float(self.contact_min_distance),
                         contact_collided=bool(self.contact_entered))
        if self.movers is None:
            return result
        contacts = self.mover_contacts
        return replace(result, contact_mover_moving_min_distance=min(float(contacts.moving_min_distance), CONTACT_GAP),
                       contact_mover_collided=contacts.collided, contact_mover_rest_contact=contacts.rest_contact)


def plant_factory(name: str, scenario: ArmScenario, robot: FixedBaseArm) -> PlantFactory | None:
    """What :func:`~svmpc.studies.arm_trial.run_trial` builds its plant with: None for svmpc's plant, a
    factory of :class:`MujocoArmPlant` sharing one compiled model for ``mujoco``."""
    if check_plant(name) == "svmpc":
        return None
    arm = build_mujoco_arm(scenario, robot)

    def make(scenario: ArmScenario, robot: FixedBaseArm, friction: PlantError | None,
             referee: MeshReferee | None, trial: int = 0, observer: TorqueObserver | None = None,
             movers: MoverJudge | None = None) -> ArmPlant:
        return MujocoArmPlant(scenario, robot, friction, referee, trial, observer, arm, movers)

    return make


def describe_plant(name: str, scenario: ArmScenario, robot: FixedBaseArm) -> str:
    """One line: what the plant ``name`` is for ``scenario`` (MuJoCo's model is compiled to say it)."""
    if check_plant(name) == "svmpc":
        return ArmPlant(scenario, robot).description()
    return build_mujoco_arm(scenario, robot).describe()


def plant_identity(name: str) -> dict:
    """What a plant adds to a job record's fingerprint: nothing for svmpc's (records written before the
    choice existed still resume), the name and MuJoCo's version for MuJoCo's."""
    if check_plant(name) == "svmpc":
        return {}
    return {"plant": name, "mujoco": mujoco_version()}
