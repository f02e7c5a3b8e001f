"""The arm study among moving obstacles (``[[movers]]``): its methods, the trial's movers and their judge.

Methods (:data:`MOVER_METHODS`), all from the same initial states and on the same seeded tracks:

* ``baseline``: the state-constrained MPC, whose rows see each mover at its observed position (not
  grown) on every node;
* ``ssm``: ISO/TS 15066 speed and separation monitoring (:mod:`svmpc.control.speed_separation`) around
  the MPC of the static obstacles: a protective stop (braking) while a mover is closer than S_p;
* ``sv-mpc-braking``: SV-MPC, node k clear of every mover grown by max_speed * k dt and the braking
  certificate from the terminal node against the movers grown over the braking
  (:mod:`svmpc.control.moving_obstacle_rows`).

Each trial draws its movers' tracks (a mover's ``crossing``, seeded by the trial index; a scripted track
is the same for every trial).  The controller observes every mover on its track at each control instant;
the plant judges every substep against the mover's true position at that time (:class:`MoverJudge`):
the collision spheres and, with the study's mesh referee, the URDF's collision meshes.  A contact while
the arm moves (some joint faster than ``REST_SPEED``) is a *collision*; a contact with the arm at rest
(a person walking into a standing arm, which no braking can prevent) is counted apart, as a *contact at
rest*: the certificate is passive safety, as SSM's.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from svmpc.control.arm_controllers import make_arm_controller
from svmpc.control.moving_obstacle_rows import MoverRowSet
from svmpc.control.settings import MpcSettings
from svmpc.control.speed_separation import SpeedSeparationMonitor
from svmpc.errors import ConfigError
from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.geometry.moving_obstacles import MoverObservations, MovingObstacle
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.mover_braking import MoverBrakingTerm
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision
from svmpc.systems.fixed_base_arm import FixedBaseArm


MOVER_METHODS = ("baseline", "ssm", "sv-mpc-braking")
REST_SPEED = 0.01  # rad/s: the arm is at rest while every joint is slower than this


def mover_methods(value: str, braking: BrakingValueFunction) -> dict[str, BrakingValueFunction | None]:
    """The study's methods among movers and their value functions (SV-MPC's braking value only)."""
    if value != "braking":
        raise ConfigError(f"--value {value}: a scenario with [[movers]] runs SV-MPC with the braking value only "
                          "(its certificate against the movers is the braking one)")
    return {"baseline": None, "ssm": None, "sv-mpc-braking": braking}


def mover_controller(method: str, scenario: ArmScenario, robot: FixedBaseArm, braking: BrakingValueFunction,
                     settings: MpcSettings, observations: MoverObservations) -> Any:
    """``method``'s controller (:data:`MOVER_METHODS`), reading ``observations`` at every step."""
    spheres = arm_collision(scenario, robot).spheres
    if method == "baseline":
        return make_arm_controller(scenario, None, settings, robot,
                                   movers=MoverRowSet(observations, spheres, grow=False))
    if method == "ssm":
        inner = make_arm_controller(replace(scenario, movers=()), None, settings, robot)
        return SpeedSeparationMonitor(inner, braking, ArmMoverClearance(spheres, observations), settings.time_step)
    if method == "sv-mpc-braking":
        return make_arm_controller(scenario, braking, settings, robot,
                                   movers=MoverRowSet(observations, spheres, grow=True, braking=braking))
    raise ConfigError(f"unknown method {method!r} among movers (expected one of {', '.join(MOVER_METHODS)})")


def trial_movers(scenario: ArmScenario, trial: int) -> tuple[MovingObstacle, ...]:
    """The movers on trial ``trial``'s tracks."""
    return tuple(m.for_trial(trial) for m in scenario.movers)


def initial_mover_margins(scenario: ArmScenario, braking: BrakingValueFunction, x0s: np.ndarray) -> np.ndarray:
    """The braking certificate against trial i's movers at its start, W(x0_i; 0) (m), for every trial."""
    observations = MoverObservations(scenario.movers)
    term = MoverBrakingTerm(braking, ArmMoverClearance(braking.collision.spheres, observations))
    margins = np.empty(len(x0s))
    for i, x0 in enumerate(x0s):
        observations.reset(trial_movers(scenario, i))
        margins[i] = term.value(x0)
    return margins



def arm_moving(v: np.ndarray) -> bool:
    """Whether the arm moves: some joint faster than :data:`REST_SPEED`."""
    return bool(np.max(np.abs(v)) > REST_SPEED)


class ContactTally:
    """One judge's verdict on the movers over a trial: the smallest distance (over every substep, and over
    those in which the arm moves), a contact while moving (a collision) and one at rest."""

    def __init__(self) -> None:
        self.min_distance = self.moving_min_distance = math.inf
        self.collided = self.rest_contact = False

    def add(self, distance: float, moving: bool) -> None:
        """One substep's distance (m, < 0: in contact), the arm moving or at rest."""
        self.min_distance = min(self.min_distance, distance)
        if moving:
            self.moving_min_distance = min(self.moving_min_distance, distance)
        if distance < 0.0:
            self.collided |= moving
            self.rest_contact |= not moving


class MoverJudge:
    """The plant's judge of the movers over one trial (spheres; meshes with a referee), every substep."""

    def __init__(self, scenario: ArmScenario, robot: FixedBaseArm, movers: tuple[MovingObstacle, ...],
                 referee: MeshReferee | None = None) -> None:
        self.movers = movers
        self.observations = MoverObservations(movers)
        self.clearance = ArmMoverClearance(arm_collision(scenario, robot).spheres, self.observations)
        self.referee = referee
        self.spheres, self.meshes = ContactTally(), ContactTally()

    def judge(self, q: np.ndarray, v: np.ndarray, time: float) -> None:
        """The arm at (q, v) at ``time`` (s) against every mover's true position then."""
        self.observations.reset(time=time)  # the true positions (the tracks) at this substep
        moving = arm_moving(v)
        self.spheres.add(float(self.clearance.pair_distances(q).min()), moving)
        if self.referee is None:
            return
        for o, (mover, position) in enumerate(zip(self.movers, self.observations.positions())):
            self.referee.move_obstacle(o, mover.shape_at(position))
        # (a ceiling >= 0 keeps the sign exact at every substep; pairs that cannot go below it are skipped)
        meshes = self.meshes
        ceiling = max(meshes.moving_min_distance if moving else meshes.min_distance, 0.0)
        meshes.add(self.referee.min_distance_below(q, ceiling), moving)

    def fields(self) -> dict[str, Any]:
        """The trial result's mover fields."""
        finite = lambda value: None if not math.isfinite(value) else float(value)  # noqa: E731
        spheres, meshes = self.spheres, self.meshes
        out: dict[str, Any] = {"mover_min_distance": finite(spheres.min_distance),
                               "mover_moving_min_distance": finite(spheres.moving_min_distance),
                               "mover_collided": spheres.collided, "mover_rest_contact": spheres.rest_contact}
        if self.referee is not None:
            out.update(mesh_mover_min_distance=finite(meshes.min_distance),
                       mesh_mover_moving_min_distance=finite(meshes.moving_min_distance),
                       mesh_mover_collided=meshes.collided, mesh_mover_rest_contact=meshes.rest_contact)
        return out


class MoverTrial:
    """One trial's movers: the observations the controller reads (updated before every step) and the judge."""

    def __init__(self, scenario: ArmScenario, robot: FixedBaseArm, trial: int, observations: MoverObservations,
                 referee: MeshReferee | None = None) -> None:
        self.movers = trial_movers(scenario, trial)
        self.observations = observations
        self.time_step = scenario.task.time_step
        self.judge = MoverJudge(scenario, robot, self.movers, referee)

    def start(self) -> None:
        """Put the controller's observations at the trial's start."""
        self.observations.reset(self.movers, 0.0)

    def before_step(self, k: int, _x: np.ndarray, _controller: Any) -> None:
        """Observe every mover on its track at the step's time."""
        self.observations.observe_tracks(k * self.time_step)


def mover_referee(scenario: ArmScenario, robot: FixedBaseArm) -> MeshReferee:
    """The URDF's collision meshes against the scenario's movers (placed at every substep by the judge)."""
    from svmpc.scenarios.arm_setup import mesh_referee

    movers = tuple(m.for_trial(0) for m in scenario.movers)
    return mesh_referee(replace(scenario, obstacles=tuple(m.shape_at(m.position_at(0.0)) for m in movers)), robot)
