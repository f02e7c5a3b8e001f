"""ISO/TS 15066 speed and separation monitoring (SSM) around an MPC: the baseline for people near an arm.

The protective separation distance of ISO/TS 15066 (clause 5.5.4) is

    S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r

with v_h the person's speed (the mover's bound, 1.6 m/s for a walking person), T_r the robot's
reaction time (default one control period: the monitor acts at the next control instant), T_s and
S_s the robot's stopping time and distance, v_r its speed, C the intrusion distance, Z_d and Z_r the
position uncertainties of the person and the robot (all 0 by default: the study observes the
person's exact capsule, and the separation is measured between the robot's collision spheres and it).

The robot's stopping data come from the same braking model as the braking certificate
(:class:`~svmpc.safety.braking_value.BrakingValueFunction`): T_s is the slowest joint's stopping time,
S_s the farthest any collision sphere's centre moves along the braking path (sampled, plus the
inter-sample bound), v_r the fastest sphere centre's speed now (a bound on its speed towards the
person).

:class:`SpeedSeparationMonitor` wraps a controller that sees the static obstacles only (the
state-constrained MPC): at every control instant, if the separation to a mover is below its S_p it
triggers a protective stop (the braking policy until clear), and it resumes once every mover is at
least the S_p that triggered the stop away.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from svmpc.control.mpc_controller import MpcController
from svmpc.control.step_record import ControlSource, StepRecord
from svmpc.errors import ConfigError
from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.safety.braking_value import BrakingValueFunction


def protective_separation_distance(human_speed: float, robot_speed: float, reaction_time: float,
                                   stopping_time: float, stopping_distance: float, intrusion: float = 0.0,
                                   human_uncertainty: float = 0.0, robot_uncertainty: float = 0.0) -> float:
    """S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r (m; ISO/TS 15066, 5.5.4)."""
    return (human_speed * (reaction_time + stopping_time) + robot_speed * reaction_time + stopping_distance
            + intrusion + human_uncertainty + robot_uncertainty)


@dataclass(frozen=True)
class SeparationSettings:
    """The constants of S_p (s and m); ``reaction_time`` None: one control period."""

    reaction_time: float | None = None
    intrusion: float = 0.0
    human_uncertainty: float = 0.0
    robot_uncertainty: float = 0.0

    def __post_init__(self) -> None:
        for name in ("intrusion", "human_uncertainty", "robot_uncertainty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"SeparationSettings.{name} must be finite and >= 0, got {value}")
        if self.reaction_time is not None and not (math.isfinite(self.reaction_time) and self.reaction_time >= 0.0):
            raise ConfigError(f"SeparationSettings.reaction_time must be finite and >= 0, got {self.reaction_time}")


@dataclass(frozen=True)
class StoppingData:
    """The robot's stopping time T_s (s), stopping distance S_s (m) and speed v_r (m/s) at a state."""

    time: float
    distance: float
    speed: float


def stopping_data(braking: BrakingValueFunction, state: np.ndarray) -> StoppingData:
    """T_s, S_s and v_r of the braking policy from ``state`` (see the module docstring)."""
    x = braking.robot.check_state(state)
    n = braking.n
    q, v = x[:n], x[n:]
    b, ti = braking.deceleration(v), braking.stop_times(v)
    s = np.sign(v)
    times = braking.sample_times(v)
    tau = np.minimum(times[:, None], ti[None, :])
    qt = q + v * tau - 0.5 * s * b * tau**2
    spheres = braking.collision.spheres
    centers = spheres.centers_along(qt).reshape(3, len(times), spheres.size)  # (3, T, m)
    moved = np.linalg.norm(centers - centers[:, :1, :], axis=0)  # (T, m)
    slack = 0.5 * braking.sample_dt * (spheres.reach_radii() @ np.abs(v))  # (m,)
    _, jacobians = spheres.centers_and_jacobians(q)  # (m, 3, nv)
    speed = float(np.max(np.linalg.norm(jacobians @ v, axis=1)))
    return StoppingData(float(np.max(ti)) if n else 0.0, float(np.max(moved + slack[None, :])), speed)


class SpeedSeparationMonitor:
    """SSM around ``controller`` (the MPC of the static obstacles): protective stops by braking (module docstring).

    ``records`` holds every step's record (a stop step's source is the safe control, its solve time the
    monitor's); ``protective_stops`` counts the stops triggered, ``stop_steps`` the steps spent stopped.
    """

    def __init__(self, controller: MpcController, braking: BrakingValueFunction, clearance: ArmMoverClearance,
                 time_step: float, settings: SeparationSettings | None = None) -> None:
        self.controller = controller
        self.braking = braking
        self.clearance = clearance
        self.separation = settings or SeparationSettings()
        self.time_step = float(time_step)
        self.reaction_time = self.time_step if self.separation.reaction_time is None else self.separation.reaction_time
        self.records: list[StepRecord] = []
        self.protective_stops = 0
        self.stop_steps = 0
        self._mpc_fallbacks = 0
        self._latched: np.ndarray | None = None  # S_p per mover when the stop was triggered (None: running)
        self.last_separation = math.inf
        self.last_distance = 0.0

    @property
    def stopped(self) -> bool:
        """Whether a protective stop is in force."""
        return self._latched is not None

    @property
    def fallback_count(self) -> int:
        """Steps whose MPC plan was rejected (stop steps not counted)."""
        return self._mpc_fallbacks

    @property
    def solver(self):  # type: ignore[no-untyped-def]
        """The MPC's solver (the study's QP budget is set on it)."""
        return self.controller.solver

    @property
    def settings(self):  # type: ignore[no-untyped-def]
        return self.controller.settings

    def set_task(self, task: object) -> None:
        """The MPC's task (its cost)."""
        self.controller.set_task(task)

    @property
    def planned_states(self) -> np.ndarray | None:
        return None if self.stopped else self.controller.planned_states

    def reset(self) -> None:
        """Forget everything (a new rollout)."""
        self.controller.reset()
        self.records = []
        self.protective_stops = self.stop_steps = self._mpc_fallbacks = 0
        self._latched = None
        self.last_separation, self.last_distance = math.inf, 0.0

    def protective_distances(self, state: np.ndarray) -> np.ndarray:
        """S_p (k,) of every mover at ``state``."""
        data = stopping_data(self.braking, state)
        s = self.separation
        return np.array([protective_separation_distance(v_h, data.speed, self.reaction_time, data.time, data.distance,
                                                        s.intrusion, s.human_uncertainty, s.robot_uncertainty)
                         for v_h in self.clearance.observations.speeds()])

    def separations(self, state: np.ndarray) -> np.ndarray:
        """(k,) the current separation of each mover from the robot's spheres (m)."""
        n = self.braking.n
        return self.clearance.pair_distances(np.asarray(state, dtype=float)[:n]).min(axis=0)

    def step(self, state: np.ndarray) -> tuple[np.ndarray, StepRecord]:
        """Monitor, then the MPC's control or the braking policy's."""
        start = time.perf_counter()
        x = np.asarray(state, dtype=float)
        separation = self.separations(x)
        self.last_separation = float(separation.min())
        if self._latched is not None:
            if np.all(separation >= self._latched):  # clear: resume from a fresh MPC (its old plan is stale)
                self._latched = None
                self.controller.reset()
        if self._latched is None:
            protective = self.protective_distances(x)
            self.last_distance = float(protective.max())
            if np.any(separation < protective):
                self._latched = protective
                self.protective_stops += 1
        if self._latched is None:
            control, record = self.controller.step(x)
            self._mpc_fallbacks += int(record.used_fallback)
            record = dataclasses.replace(record, step=len(self.records))
        else:
            control = np.asarray(self.braking.safe_control(x), dtype=float)
            self.stop_steps += 1
            elapsed = time.perf_counter() - start
            record = StepRecord(step=len(self.records), solve_time=elapsed, sqp_iterations=0, qp_iterations=0,
                                constraint_violation=0.0, cost=float("nan"), source=ControlSource.SAFE_CONTROL,
                                control=tuple(float(c) for c in control), step_time=elapsed)
        self.records.append(record)
        return control, record
