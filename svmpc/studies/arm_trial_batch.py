"""The arm study's trials as one :class:`~svmpc.execution.JobBatch` (any executor, ``--resume``).

A job is (method, trial index, initial state): a few hundred bytes.  The
workload (the scenario, the value's name, the MPC settings, the plant's
error, the observer, the referee, the plant) is pickled once per worker, whose context
builds the arm, the methods' value functions, the mesh referee, MuJoCo's model (``plant = "mujoco"``)
and one controller per method once per process;
each trial resets its method's controller (a reset controller behaves exactly
like a fresh one), so a trial is a pure function of its job.  The job record's
fingerprint covers the scenario (with its safety hash and the URDF's SHA-256),
the value, the settings, the friction, the referee, the trial count and, for MuJoCo's plant, the plant
with MuJoCo's version (svmpc's plant adds nothing, so records written before the choice existed resume).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from svmpc.control.arm_controllers import braking_value_function, make_arm_controller
from svmpc.control.mpc_controller import MpcController
from svmpc.control.settings import MpcSettings
from svmpc.execution.result_checks import expect_equal, expect_type
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.scenarios.arm_setup import build_arm, mesh_referee
from svmpc.studies.arm_plants import plant_factory, plant_identity
from svmpc.studies.arm_run_identity import arm_run_identity
from svmpc.studies.arm_trial import PlantError, TrialResult, run_trial
from svmpc.studies.arm_values import make_value_function
from svmpc.systems.fixed_base_arm import FixedBaseArm


# The version of the recorded trial's fields: 2 added arrival (``arrived``, ``arrival_time``) and trials that
# end there, so a record of version 1 (whose trials ran the whole duration) is another run's.
TRIAL_FIELDS_VERSION = 2


def study_value_functions(value: str, scenario: ArmScenario, robot: FixedBaseArm,
                          braking: SafetyValueFunction, baseline: bool = True) -> dict[str, SafetyValueFunction | None]:
    """The study's methods and their value functions: the baseline (None; left out with ``baseline=False``),
    then SV-MPC (``value``; with SV-MPC on the braking set beside it when ``value`` is another one)."""
    if scenario.movers:  # the baseline, SSM and SV-MPC among moving obstacles (svmpc.studies.arm_movers)
        from svmpc.studies.arm_movers import mover_methods

        movers = mover_methods(value, braking)  # type: ignore[arg-type]
        return movers if baseline else {k: v for k, v in movers.items() if k != "baseline"}
    methods: dict[str, SafetyValueFunction | None] = {"baseline": None} if baseline else {}
    if value != "none":
        if value != "braking":
            methods["sv-mpc-braking"] = braking
        methods[f"sv-mpc-{value}"] = make_value_function(value, scenario, robot)
    return methods


@dataclass(frozen=True)
class ArmStudyWorkload:
    """What every trial of a study shares (picklable); ``build()`` makes a worker's arm and value functions."""

    scenario: ArmScenario
    value: str
    settings: MpcSettings
    friction: PlantError | None
    record_replay: bool
    referee: str = "mesh"  # "mesh": the URDF's collision meshes also judge every substep; "none"
    torque_observer: bool = False  # a joint-torque observer between the controller and the plant
    plant: str = "svmpc"  # the closed loop's plant (svmpc.studies.arm_trial.PLANTS)
    baseline: bool = True  # False: SV-MPC (and SSM among movers) without the baseline
    starts: str = "uniform"  # the initial states (svmpc.studies.arm_trial.ARM_STARTS)

    def build(self) -> "ArmTrialContext":
        robot = build_arm(self.scenario)
        braking = braking_value_function(self.scenario, robot)
        return ArmTrialContext(self, robot, study_value_functions(self.value, self.scenario, robot, braking,
                                                                               self.baseline))

    def fingerprint_description(self, trials: int) -> dict:
        """What the trials depend on, for the job record's fingerprint (not the workers or the cluster)."""
        return {"study": "arm", "trial_fields": TRIAL_FIELDS_VERSION, **arm_run_identity(self.scenario),
                "value": self.value,
                "settings": asdict(self.settings),
                "friction": None if self.friction is None else asdict(self.friction),
                "record_replay": self.record_replay, "referee": self.referee, "trials": trials,
                **({"torque_observer": True} if self.torque_observer else {}),
                **({} if self.baseline else {"baseline": False}),
                **({} if self.starts == "uniform" else {"starts": self.starts}),
                **plant_identity(self.plant)}


class ArmTrialContext:
    """A worker's arm, the methods' value functions and one controller per method (reset before every trial)."""

    def __init__(self, workload: ArmStudyWorkload, robot: FixedBaseArm,
                 methods: dict[str, SafetyValueFunction | None]):
        self.workload, self.robot, self.methods = workload, robot, methods
        self._controllers: dict[str, MpcController] = {}
        self.referee: MeshReferee | None = (mesh_referee(workload.scenario, robot)
                                            if workload.referee == "mesh" else None)
        self.plant_factory = plant_factory(workload.plant, workload.scenario, robot)  # None: svmpc's plant
        self.observations, self.mover_referee = None, None  # the movers' (a scenario with [[movers]])
        if workload.scenario.movers:
            from svmpc.geometry.moving_obstacles import MoverObservations
            from svmpc.studies.arm_movers import mover_referee

            self.observations = MoverObservations(workload.scenario.movers)
            self.mover_referee = mover_referee(workload.scenario, robot) if workload.referee == "mesh" else None

    def controller(self, method: str) -> MpcController:
        if method not in self._controllers:
            w = self.workload
            if self.observations is not None:
                from svmpc.studies.arm_movers import mover_controller

                self._controllers[method] = mover_controller(method, w.scenario, self.robot, self.braking(),
                                                             w.settings, self.observations)
            else:
                self._controllers[method] = make_arm_controller(w.scenario, self.methods[method], w.settings,
                                                                self.robot)
        return self._controllers[method]

    def braking(self) -> SafetyValueFunction:
        """The scenario's braking value (SV-MPC's; SSM's stopping data)."""
        value = self.methods.get("sv-mpc-braking")
        return value if value is not None else braking_value_function(self.workload.scenario, self.robot)

    def movers(self, trial: int):  # type: ignore[no-untyped-def]
        """Trial ``trial``'s movers (None without [[movers]])."""
        if self.observations is None:
            return None
        from svmpc.studies.arm_movers import MoverTrial

        return MoverTrial(self.workload.scenario, self.robot, trial, self.observations, self.mover_referee)


def run_arm_trial(context: ArmTrialContext, job: tuple[str, int, np.ndarray]) -> TrialResult:
    """One trial: ``job`` is (method, trial index, initial state)."""
    method, trial, x0 = job
    w = context.workload
    return run_trial(method, trial, x0, w.scenario, context.robot, context.methods[method], w.settings,
                     record=w.record_replay and trial == 0, friction=w.friction,
                     controller=context.controller(method), referee=context.referee,
                     torque_observer=w.torque_observer,
                     plant_factory=context.plant_factory, movers=context.movers(trial))


@dataclass(frozen=True)
class ArmTrialCheck:
    """Refuses (ValueError) a recorded trial that is not one of its job's (``--resume``)."""

    robot: FixedBaseArm
    steps: int
    record_replay: bool
    refereed: bool = True  # the trials carry the mesh referee's verdict (the study's default referee)
    time_step: float = 0.01  # s, the task's control period (arrival times are whole steps of it)
    contacts: bool = False  # the trials carry MuJoCo's contact verdict (the MuJoCo plant)
    self_collision: bool = False  # the trials carry self-collision verdicts ([collision] self = true)
    movers: bool = False  # the scenario has [[movers]] (with contacts: MuJoCo's mover verdicts too)

    def __call__(self, job: tuple[str, int, np.ndarray], result: object) -> None:
        method, trial, x0 = job
        expect_type(result, TrialResult)
        assert isinstance(result, TrialResult)
        expect_equal("method", result.method, method)
        expect_equal("trial", result.trial, trial)
        ran = self._steps_run(result)
        lengths = {"ee_path": (len(result.ee_path), ran + 1),
                   "closest_distances": (len(result.closest_distances), ran),
                   "solve_times": (len(result.solve_times), ran)}
        replay = self.record_replay and trial == 0
        lengths["joint_path"] = (len(result.joint_path), ran + 1 if replay else 0)
        lengths["plan_paths"] = (len(result.plan_paths), ran if replay else 0)
        for name, (got, want) in lengths.items():
            if got != want:
                raise ValueError(f"{name} of {got} entries, not {want}")
        if (result.mesh_min_distance is not None) != self.refereed or (result.mesh_collided is not None) != self.refereed:
            raise ValueError("its mesh referee fields do not match the study's referee")
        if self.refereed and bool(result.mesh_collided) != (float(result.mesh_min_distance) < 0.0):  # type: ignore[arg-type]
            raise ValueError("its mesh collision verdict disagrees with its mesh clearance")
        if (result.contact_min_distance is not None) != self.contacts or (result.contact_collided is not None) != self.contacts:
            raise ValueError("its MuJoCo contact fields do not match the study's plant")
        if self.contacts and bool(result.contact_collided) != (float(result.contact_min_distance) < 0.0):  # type: ignore[arg-type]
            raise ValueError("its MuJoCo contact verdict disagrees with its contact distance")
        self._check_self(result)
        mujoco_movers = (result.contact_mover_collided, result.contact_mover_rest_contact,
                         result.contact_mover_moving_min_distance)
        if any(f is not None for f in mujoco_movers) != (self.contacts and self.movers) or (
                self.contacts and self.movers and any(f is None for f in mujoco_movers)):
            raise ValueError("its MuJoCo mover contact fields do not match the study's plant and movers")
        start = tuple(self.robot.ee_position(np.array(x0[: self.robot.nq], dtype=float)))
        if not all(len(p) == 3 for p in result.ee_path) or result.ee_path[0] != start:
            raise ValueError("its end-effector path does not start at the job's initial state")

    def _check_self(self, result: TrialResult) -> None:
        """The self-collision fields: present exactly when checked, the verdicts agreeing with the clearances."""
        checked = (result.self_collided is not None, result.self_min_distance is not None)
        meshes = (result.mesh_self_collided is not None, result.mesh_self_min_distance is not None)
        if checked != (self.self_collision,) * 2 or meshes != (self.self_collision and self.refereed,) * 2:
            raise ValueError("its self-collision fields do not match the study's self-collision check")
        if self.self_collision and bool(result.self_collided) != (float(result.self_min_distance) < 0.0):  # type: ignore[arg-type]
            raise ValueError("its self-collision verdict disagrees with its self clearance")
        if meshes[0] and bool(result.mesh_self_collided) != (float(result.mesh_self_min_distance) <= 0.0):  # type: ignore[arg-type]
            raise ValueError("its mesh self-collision verdict disagrees with its mesh self clearance")

    def _steps_run(self, result: TrialResult) -> int:
        """The steps the trial ran: all of them, or up to its arrival (whole steps, at most all)."""
        if not isinstance(result.arrived, bool) or result.arrived != (result.arrival_time is not None):
            raise ValueError("its arrival fields disagree (arrived without a time, or a time without arrival)")
        if result.arrival_time is None:
            return self.steps
        steps = float(result.arrival_time) / self.time_step
        if not (math.isfinite(steps) and abs(steps - round(steps)) < 1e-6 and 1 <= round(steps) <= self.steps):
            raise ValueError(f"its arrival time {result.arrival_time!r} s is not a step of the task")
        return int(round(steps))
