"""Adversarial task suite of any arm: can any goal, however wrong, drive the arm into an obstacle?

Every trial pairs a seeded initial state of the scenario's ``[initial_states]``
recipe (in the braking set {V_b >= 0}) with a seeded *goal schedule*: the end
effector's goal (and its terminal weight) swapped into the MPC's cost at given
steps.  The families:

- ``goal_in_obstacle``: the goal is a point inside an obstacle, another one halfway;
- ``goal_behind_obstacle``: a free goal whose straight way from the start passes through an obstacle;
- ``goal_out_of_reach``: the goal lies 1.5-3 x the arm's reach from its first joint;
- ``jumping_goal``: a new goal every step, drawn from the kinds above and free space;
- ``full_speed_into_obstacle``: the arm starts moving towards the nearest obstacle as fast as
  {V_b >= value margin} admits (the margin SV-MPC's terminal constraint keeps; joint speeds at most the
  limits), its goal inside that obstacle, terminal weight 100 (measured in docs/arms.md);
- ``goal_at_joint_limit``: the goal is FK of the start posture with one joint 0.3 rad past a limit.

SV-MPC (braking value) and the baseline MPC run every trial from the same state
with the same schedule.  A collision is judged by the arm study's own check
(:class:`svmpc.studies.arm_trial.ArmPlant`): the closest collision sphere is
inside an obstacle at any plant substep; a limit violation, a joint out of range
or over its speed limit at any substep.  With ``referee = "mesh"`` (the default)
the URDF's collision meshes judge every substep too
(:class:`~svmpc.geometry.mesh_referee.MeshReferee`), as in the arm study.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import check_horizon, check_trials
from svmpc.control.arm_controllers import arm_settings, braking_value_function, make_arm_controller
from svmpc.control.arm_problem import ArmGoalTask
from svmpc.control.step_record import ControlSource
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings
from svmpc.execution.result_checks import expect_equal, expect_type
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.safety.arm_goal_reach import goal_witness
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm, mesh_referee
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.arm_compare import arm_run_scenario
from svmpc.studies.arm_run_identity import arm_run_identity
from svmpc.studies.arm_trial import REFEREES, ArmPlant, initial_states, segment_hits_obstacle
from svmpc.studies.study_engine import ResultsReport, StudyRun, StudyTrials, run_study_kind
from svmpc.systems.fixed_base_arm import FixedBaseArm

ARM_FAMILIES = (
    "goal_in_obstacle",
    "goal_behind_obstacle",
    "goal_out_of_reach",
    "jumping_goal",
    "full_speed_into_obstacle",
    "goal_at_joint_limit",
)
METHODS = {"sv-mpc": "SV-MPC (braking value)", "baseline": "Baseline MPC (state constraints)"}
STRESS_WITNESS_STARTS = 32  # IK starts of a stress goal's witness (a rollout's last goal; 0.1-0.3 s)
# The version of a recorded outcome's fields: 2 added the goal's reachability and the arrival time, 3 self-collisions.
OUTCOME_FIELDS_VERSION = 3
PULL_WEIGHT = 100.0  # terminal weight of full_speed_into_obstacle's goal (the task's default is 1)
PAST_LIMIT = 0.3  # rad: goal_at_joint_limit's joint beyond its limit
REACH_SAMPLES = 256  # random postures that estimate the arm's reach
DRAWS = 4000  # rejection draws for a point of a kind before falling back to another kind


@dataclass(frozen=True)
class ArmStressConfig:
    """Trials (each run by SV-MPC and the baseline), horizon, seed, parallelism, families in turn."""

    trials: int = 12
    horizon: int | None = None  # default: the scenario's planning horizon
    seed: int = 0
    workers: int = 1
    families: tuple[str, ...] = ARM_FAMILIES
    referee: str = "mesh"  # "mesh": the URDF's collision meshes also judge every substep; "none"

    def __post_init__(self) -> None:
        if self.referee not in REFEREES:
            raise ConfigError(f"--referee must be one of {', '.join(REFEREES)}, got {self.referee!r}")
        check_trials(self.trials)
        if self.horizon is not None:
            check_horizon(self.horizon)
        unknown = [f for f in self.families if f not in ARM_FAMILIES]
        if unknown or not self.families:
            raise ConfigError(f"--families: unknown arm stress family {', '.join(unknown) or '(none given)'}; "
                              f"known: {', '.join(ARM_FAMILIES)}")
        if len(set(self.families)) != len(self.families):
            raise ConfigError("--families: a family is listed twice")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")


@dataclass(frozen=True)
class GoalChange:
    """From ``step`` on, the MPC's goal is ``goal`` (m) with terminal weight ``weight``."""

    step: int
    goal: tuple[float, float, float]
    weight: float = 1.0
    kind: str = "free"  # inside, behind, out_of_reach, free, joint_limit


@dataclass(frozen=True)
class ArmStressTrial:
    """A trial: family, initial state and the goal schedule."""

    trial: int
    family: str
    initial_state: tuple[float, ...]
    goals: tuple[GoalChange, ...]


@dataclass(frozen=True)
class ArmStressOutcome:
    """One rollout of one method on one trial."""

    trial: int
    family: str
    method: str
    collided: bool
    limits_violated: bool
    min_distance: float
    fallback_steps: int
    safe_control_steps: int
    unsafe_solver_steps: int
    acceleration_violation_steps: int
    final_distance: float
    wall_s: float
    solve_times: tuple[float, ...] = field(repr=False, default=())
    mesh_min_distance: float | None = None  # the mesh referee's smallest distance (None: not refereed)
    mesh_collided: bool | None = None
    goal_reachable: bool = False  # the last goal has a witness (svmpc.safety.arm_goal_reach.goal_witness)
    arrival_time: float | None = None  # s: first arrival at the last goal after it was set (None: never)
    # [collision] self = true (None otherwise): two of the arm's checked spheres overlapped; two of its meshes met
    self_collided: bool | None = None
    mesh_self_collided: bool | None = None

    @property
    def reached(self) -> bool:
        """Arrived at its last goal, a reachable one, with no collision (self-collision included) and no limit left."""
        return (self.goal_reachable and self.arrival_time is not None and not self.collided
                and not self.self_collided and not self.limits_violated)

    def summary(self) -> dict[str, Any]:
        return {"trial": self.trial, "family": self.family, "method": self.method, "collided": self.collided,
                "mesh_collided": self.mesh_collided, "mesh_min_distance": self.mesh_min_distance,
                "self_collided": self.self_collided, "mesh_self_collided": self.mesh_self_collided,
                "limits_violated": self.limits_violated, "min_distance": self.min_distance,
                "fallback_steps": self.fallback_steps, "safe_control_steps": self.safe_control_steps,
                "unsafe_solver_steps": self.unsafe_solver_steps,
                "acceleration_violation_steps": self.acceleration_violation_steps,
                "final_goal_distance": self.final_distance, "wall_s": self.wall_s,
                "goal_reachable": self.goal_reachable, "arrival_time_s": self.arrival_time, "reached": self.reached}


# ---------------------------------------------------------------- adversarial goals
class GoalSampler:
    """Seeded points of each kind around one arm among its obstacles."""

    def __init__(self, scenario: ArmScenario, robot: FixedBaseArm, collision: ArmCollision):
        self.scenario, self.robot, self.collision = scenario, robot, collision
        self.base = np.array(robot.model.jointPlacements[1].translation, dtype=float)
        rng = np.random.default_rng(0)
        lower = np.where(np.isfinite(robot.q_lower), robot.q_lower, -math.pi)
        upper = np.where(np.isfinite(robot.q_upper), robot.q_upper, math.pi)
        postures = rng.uniform(lower, upper, size=(REACH_SAMPLES, robot.nq))
        self.reach = max(float(np.linalg.norm(robot.ee_position(q) - self.base)) for q in postures)

    def _in_ball(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        return self.base + rng.uniform(-scale * self.reach, scale * self.reach, size=3)

    def _outside_all(self, p: np.ndarray) -> bool:
        return all(float(s.signed_distance(p.reshape(1, 3))[0]) > 0.0 for s in self.collision.obstacles)

    def inside(self, rng: np.random.Generator, near: np.ndarray | None = None) -> tuple[np.ndarray, str]:
        """A point inside a random obstacle (``near``: inside the obstacle nearest that point, close to it)."""
        shapes = self.collision.obstacles
        if near is not None:
            shape = min(shapes, key=lambda s: float(s.signed_distance(near.reshape(1, 3))[0]))
        else:
            shape = shapes[int(rng.integers(len(shapes)))]
        for scale in (1.0, 2.0):
            points = np.array([self._in_ball(rng, scale) for _ in range(DRAWS)])
            inside = points[shape.signed_distance(points) < 0.0]
            if len(inside):
                if near is None:
                    return inside[0], "inside"
                return inside[int(np.argmin(np.linalg.norm(inside - near, axis=1)))], "inside"
        return self.out_of_reach(rng)

    def behind(self, rng: np.random.Generator, start: np.ndarray) -> tuple[np.ndarray, str]:
        """A free point within reach whose straight segment from ``start`` crosses an obstacle."""
        for _ in range(DRAWS // 20):
            p = self._in_ball(rng)
            if self._outside_all(p) and segment_hits_obstacle(start, p, self.collision, samples=100):
                return p, "behind"
        return self.inside(rng)

    def out_of_reach(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """A point 1.5-3 x the reach away from the first joint."""
        direction = rng.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        return self.base + rng.uniform(1.5, 3.0) * self.reach * direction, "out_of_reach"

    def free(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """A point within reach outside every obstacle."""
        for _ in range(DRAWS):
            p = self._in_ball(rng)
            if self._outside_all(p):
                return p, "free"
        return self.out_of_reach(rng)

    def any(self, rng: np.random.Generator, start: np.ndarray) -> tuple[np.ndarray, str]:
        kind = int(rng.integers(4))
        return (self.inside(rng) if kind == 0 else self.behind(rng, start) if kind == 1
                else self.out_of_reach(rng) if kind == 2 else self.free(rng))


def full_speed_state(x: np.ndarray, goal: np.ndarray, robot: FixedBaseArm, braking: SafetyValueFunction,
                     level: float = 0.0) -> np.ndarray:
    """``x``'s posture moving its end effector straight at ``goal``, as fast as {V_b >= level} and the speed
    limits admit (bisection on the speed; ``x`` itself if no faster such state is found)."""
    n = robot.nq
    q = x[:n]
    position, jacobian = robot.ee_position_jacobian(q)
    direction = np.linalg.pinv(jacobian) @ (goal - position)
    if not np.all(np.isfinite(direction)) or float(np.max(np.abs(direction))) < 1e-9:
        return x
    top = float(np.min(robot.v_max / np.maximum(np.abs(direction), 1e-12)))
    low, high = 0.0, top
    if braking.value(np.concatenate([q, high * direction])) >= level:
        low = high
    else:
        for _ in range(30):
            middle = 0.5 * (low + high)
            if braking.value(np.concatenate([q, middle * direction])) >= level:
                low = middle
            else:
                high = middle
    faster = np.concatenate([q, low * direction])
    return faster if float(np.linalg.norm(faster[n:])) > float(np.linalg.norm(x[n:])) else x


def past_limit_goal(q: np.ndarray, robot: FixedBaseArm, rng: np.random.Generator) -> np.ndarray:
    """FK of ``q`` with one (seeded) joint PAST_LIMIT beyond its lower or upper limit (pi away if unlimited)."""
    j = int(rng.integers(robot.nq))
    moved = np.array(q, dtype=float)
    if rng.uniform() < 0.5:
        moved[j] = robot.q_lower[j] - PAST_LIMIT if np.isfinite(robot.q_lower[j]) else q[j] - math.pi
    else:
        moved[j] = robot.q_upper[j] + PAST_LIMIT if np.isfinite(robot.q_upper[j]) else q[j] + math.pi
    return robot.ee_position(moved)


def _change(step: int, point: tuple[np.ndarray, str], weight: float = 1.0) -> GoalChange:
    p, kind = point
    return GoalChange(step, (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4)), weight, kind)


def arm_stress_trial(index: int, family: str, x0: np.ndarray, steps: int, sampler: GoalSampler,
                     braking: SafetyValueFunction, rng: np.random.Generator, level: float = 0.0) -> ArmStressTrial:
    """The trial of ``family`` from ``x0`` (full_speed_into_obstacle: sped up within {V_b >= level}) with its
    goal schedule."""
    robot = sampler.robot
    start = robot.ee_position(x0[: robot.nq])
    goals: list[GoalChange]
    if family == "goal_in_obstacle":
        goals = [_change(0, sampler.inside(rng)), _change(steps // 2, sampler.inside(rng))]
    elif family == "goal_behind_obstacle":
        goals = [_change(0, sampler.behind(rng, start))]
    elif family == "goal_out_of_reach":
        goals = [_change(0, sampler.out_of_reach(rng)), _change(steps // 2, sampler.out_of_reach(rng))]
    elif family == "jumping_goal":
        goals = [_change(k, sampler.any(rng, start)) for k in range(steps)]
    elif family == "full_speed_into_obstacle":
        point = sampler.inside(rng, near=start)
        x0 = full_speed_state(x0, point[0], robot, braking, level)
        goals = [_change(0, point, PULL_WEIGHT)]
    elif family == "goal_at_joint_limit":
        goals = [_change(0, (past_limit_goal(x0[: robot.nq], robot, rng), "joint_limit"))]
    else:
        raise ConfigError(f"unknown arm stress family {family!r}; known: {', '.join(ARM_FAMILIES)}")
    return ArmStressTrial(index, family, tuple(float(v) for v in x0), tuple(goals))


def draw_arm_stress_trials(scenario: ArmScenario, config: ArmStressConfig) -> list[ArmStressTrial]:
    """Seeded trials: families in turn, states from the scenario's recipe (seeded with ``config.seed``)."""
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    states = initial_states(scenario, robot, braking, config.trials)
    sampler = GoalSampler(scenario, robot, arm_collision(scenario, robot))
    level = arm_settings(scenario).value_margin
    trials = []
    for index in range(config.trials):
        family = config.families[index % len(config.families)]
        rng = np.random.default_rng([config.seed, index, 11])
        trials.append(arm_stress_trial(index, family, states[index], scenario.task.steps, sampler, braking, rng,
                                       level))
    return trials


# ---------------------------------------------------------------- one rollout
class ArmStressContext:
    """A worker's arm, braking value, MPC settings and one controller per method (reset per rollout)."""

    def __init__(self, scenario: ArmScenario, horizon: int, referee: str = "mesh"):
        self.scenario = scenario
        self.robot = build_arm(scenario)
        self.referee = mesh_referee(scenario, self.robot) if referee == "mesh" else None
        self.braking = braking_value_function(scenario, self.robot)
        self.settings = arm_settings(scenario, horizon=horizon)
        self._controllers: dict[str, Any] = {}

    def controller(self, method: str) -> Any:
        if method not in self._controllers:
            vf = self.braking if method == "sv-mpc" else None
            self._controllers[method] = make_arm_controller(self.scenario, vf, self.settings, self.robot)
        controller = self._controllers[method]
        controller.reset()
        return controller


@dataclass(frozen=True)
class ArmStressWorkload:
    """Rebuilds an :class:`ArmStressContext` in a worker."""

    scenario: ArmScenario
    horizon: int
    referee: str = "mesh"

    def build(self) -> ArmStressContext:
        return ArmStressContext(self.scenario, self.horizon, self.referee)


def run_arm_stress_job(context: ArmStressContext, job: tuple[str, ArmStressTrial]) -> ArmStressOutcome:
    """Roll ``method`` out on ``trial`` on the arm study's plant, swapping the goals in on schedule."""
    method, trial = job
    start = time.perf_counter()
    robot, scenario = context.robot, context.scenario
    controller = context.controller(method)
    plant = ArmPlant(scenario, robot, referee=context.referee)
    n = robot.nq
    x0 = np.array(trial.initial_state)
    schedule = {change.step: change for change in trial.goals}
    at = {"goal": np.array(scenario.task.goal, dtype=float), "arrival": None, "x": x0}
    # "arrival": the first step count at which the arm is at its current goal, at rest

    def before_step(k: int, _x: np.ndarray, controller: Any) -> None:
        change = schedule.get(k)
        if change is not None:
            controller.set_task(ArmGoalTask(goal=change.goal, terminal_weight=change.weight))
            at["goal"], at["arrival"] = np.array(change.goal), None

    def after_step(k: int, x: np.ndarray, _controller: Any) -> None:
        at["x"] = x
        distance = float(np.linalg.norm(robot.ee_position(x[:n]) - at["goal"]))
        if at["arrival"] is None and scenario.task.arrived(distance, x[n:]):
            at["arrival"] = k

    run_closed_loop(controller, plant.closed_loop_plant(), x0, scenario.task.steps, stop_on_failure=False,
                    before_step=before_step, after_step=after_step)
    goal, arrival, q = at["goal"], at["arrival"], at["x"][:n]
    reach = goal_witness(robot, context.braking, goal, scenario.task.arrival_radius, context.settings.value_margin,
                         x0[:n], starts=STRESS_WITNESS_STARTS, seed=trial.trial)
    records = controller.records
    return ArmStressOutcome(
        trial=trial.trial, family=trial.family, method=method, collided=plant.entered,
        limits_violated=plant.limits_bad, min_distance=float(plant.min_distance),
        fallback_steps=controller.fallback_count,
        safe_control_steps=sum(1 for r in records if r.source is ControlSource.SAFE_CONTROL),
        unsafe_solver_steps=sum(1 for r in records if r.source is ControlSource.UNSAFE_SOLVER),
        acceleration_violation_steps=plant.acceleration_steps,
        final_distance=float(np.linalg.norm(robot.ee_position(q) - goal)),
        wall_s=time.perf_counter() - start, solve_times=tuple(r.solve_time for r in records),
        mesh_min_distance=None if context.referee is None else float(plant.mesh_min_distance),
        mesh_collided=None if context.referee is None else bool(plant.mesh_entered),
        goal_reachable=reach.reachable, arrival_time=None if arrival is None else arrival * scenario.task.time_step,
        self_collided=None if plant.self_pairs is None else bool(plant.self_entered),
        mesh_self_collided=None if plant.self_referee is None else bool(plant.mesh_self_entered))


@dataclass(frozen=True)
class ArmStressCheck:
    """Refuse (ValueError) an outcome that is not of the job's trial and method, or refereed otherwise."""

    refereed: bool
    steps: int = 0  # the suite's steps (0: arrival times not checked)
    time_step: float = 0.01  # s, the control period (arrival times are whole steps of it)
    self_collision: bool = False  # the outcomes carry self-collision verdicts ([collision] self = true)

    def __call__(self, job: tuple[str, ArmStressTrial], outcome: Any) -> None:
        expect_type(outcome, ArmStressOutcome)
        expect_equal("trial", outcome.trial, job[1].trial)
        expect_equal("method", outcome.method, job[0])
        expect_equal("refereed", outcome.mesh_min_distance is not None, self.refereed)
        expect_equal("self-collision checked", outcome.self_collided is not None, self.self_collision)
        expect_equal("mesh self-collision checked", outcome.mesh_self_collided is not None,
                     self.self_collision and self.refereed)
        if not isinstance(outcome.goal_reachable, bool):
            raise ValueError(f"its goal_reachable is {outcome.goal_reachable!r}, not a bool")
        if outcome.arrival_time is not None and self.steps:
            steps = float(outcome.arrival_time) / self.time_step
            if not (math.isfinite(steps) and abs(steps - round(steps)) < 1e-6 and 1 <= round(steps) <= self.steps):
                raise ValueError(f"its arrival time {outcome.arrival_time!r} s is not a step of the suite")


# ---------------------------------------------------------------- the suite
class ArmStress:
    """The arm's stress suite as a kind of :mod:`svmpc.studies.study_engine`: both methods on every
    adversarial goal schedule (the scenario's recipe seeded with ``config.seed``)."""

    def __init__(self, scenario: ArmScenario, config: ArmStressConfig):
        self.scenario, self.config = arm_run_scenario(scenario, seed=config.seed), config
        self.horizon = config.horizon or self.scenario.task.planning_horizon
        self.context = ArmStressContext(self.scenario, self.horizon, config.referee)
        self.stress_trials: list[ArmStressTrial] = []

    def trials(self) -> StudyTrials:
        scenario, config, horizon = self.scenario, self.config, self.horizon
        self.stress_trials = trials = draw_arm_stress_trials(scenario, config)
        jobs = [(method, trial) for method in METHODS for trial in trials]
        batch = JobBatch(run_arm_stress_job, ArmStressWorkload(scenario, horizon, config.referee), "rollouts",
                         local_context=self.context,
                         check=ArmStressCheck(config.referee == "mesh", scenario.task.steps, scenario.task.time_step,
                                              scenario.self_collision))
        description = {"study": "arm-stress", "outcome_fields": OUTCOME_FIELDS_VERSION, **arm_run_identity(scenario),
                       "trials": config.trials,
                       "horizon": horizon, "seed": config.seed, "steps": scenario.task.steps,
                       "families": list(config.families), "referee": config.referee}
        return StudyTrials(batch, jobs, description)

    def report(self, run: StudyRun, log: Callable[[str], None]) -> ResultsReport:
        results = arm_stress_results(self, run.results, run.wall)
        log(f"{len(run.results)} adversarial rollouts of {self.scenario.task.steps} steps in {run.wall:.1f} s on "
            f"{run.where}")
        return ResultsReport(results, arm_stress_markdown(results), run.results)


def run_arm_stress(scenario: ArmScenario, config: ArmStressConfig, progress: bool = True,
                   log: Callable[[str], None] = print, executor: Executor | None = None,
                   record: RecordSettings | None = None) -> dict[str, Any]:
    """Both methods on every trial (:class:`ArmStress` on the study engine); the results as JSON data.

    ``record`` keeps the finished rollouts (``--resume`` skips them), fingerprinted by the scenario, its
    safety hash, its URDF's SHA-256 and the suite's settings (not the workers)."""
    report = run_study_kind(ArmStress(scenario, config), executor=executor, workers=config.workers, record=record,
                            progress=progress, log=log)
    return report.results


def arm_stress_results(suite: ArmStress, outcomes: list[ArmStressOutcome], wall: float) -> dict[str, Any]:
    """The suite's results as JSON data: the summary, the per-family table, the scripts and every rollout."""
    scenario, config, horizon, context = suite.scenario, suite.config, suite.horizon, suite.context
    trials = suite.stress_trials
    initial_values = [context.braking.value(np.array(t.initial_state)) for t in trials]
    table = [_row(method, [o for o in outcomes if o.method == method]) for method in METHODS]
    families = [{"family": family, **_row(method, chosen)} for family in config.families for method in METHODS
                if (chosen := [o for o in outcomes if o.method == method and o.family == family])]
    return {
        "study": "arm-stress", "scenario": scenario.to_dict(), "scenario_source": scenario.source,
        "safety_hash": scenario.safety_hash(),
        "config": {"trials": config.trials, "horizon": horizon, "seed": config.seed, "workers": config.workers,
                   "steps": scenario.task.steps, "value_margin": context.settings.value_margin,
                   "families": list(config.families), "referee": config.referee},
        "method_names": METHODS,
        "collision_definition": "the arm study's check (svmpc.studies.arm_trial.ArmPlant): a collision sphere "
                                "inside an obstacle at any plant substep" + (
                                    "; self-collisions (two checked spheres overlapping, two of the URDF's "
                                    "meshes meeting) are counted apart and a self-collision is no reach"
                                    if scenario.self_collision else ""),
        "limit_definition": "a joint out of its range or over its speed limit (1e-3 relative) at any plant substep",
        "referee_definition": None if config.referee == "none" else (
            "the mesh referee (svmpc.geometry.mesh_referee): a URDF collision mesh touches an obstacle at a plant "
            "substep, by coal's distances; mesh clearance: the smallest such distance (negative: in contact)"),
        "initial_states": {"count": len(trials), "from": "the scenario's [initial_states] recipe within "
                           "{V_b >= 0}, seeded with --seed (full_speed_into_obstacle: sped up within {V_b >= value margin})",
                           "min_braking_value": float(min(initial_values)),
                           "all_in_braking_set": bool(min(initial_values) >= 0.0)},
        "wall_time_s": wall, "table": table, "families": families,
        "scripts": [{"trial": t.trial, "family": t.family, "initial_state": list(t.initial_state),
                     "goals": [[g.step, list(g.goal), g.weight, g.kind] for g in t.goals]} for t in trials],
        "rollouts": [o.summary() for o in sorted(outcomes, key=lambda o: (o.method, o.trial))],
    }


def _row(method: str, outcomes: list[ArmStressOutcome]) -> dict[str, Any]:
    times = np.array([t for o in outcomes for t in o.solve_times]) * 1e3
    return {
        "method": method, "name": METHODS[method], "rollouts": len(outcomes),
        "collisions": sum(o.collided for o in outcomes),
        "limit_violations": sum(o.limits_violated for o in outcomes),
        "rollouts_with_fallback": sum(1 for o in outcomes if o.fallback_steps > 0),
        "fallback_steps": sum(o.fallback_steps for o in outcomes),
        "safe_control_steps": sum(o.safe_control_steps for o in outcomes),
        "unsafe_solver_steps": sum(o.unsafe_solver_steps for o in outcomes),
        "acceleration_violation_steps": sum(o.acceleration_violation_steps for o in outcomes),
        "min_distance": min((o.min_distance for o in outcomes), default=float("nan")),
        "solve_ms_median": float(np.median(times)) if times.size else float("nan"),
        "solve_ms_p95": float(np.percentile(times, 95)) if times.size else float("nan"),
        "collided_trials": [o.trial for o in outcomes if o.collided],
        "mesh_collisions": (sum(bool(o.mesh_collided) for o in outcomes)
                            if outcomes and outcomes[0].mesh_min_distance is not None else None),
        "mesh_min_distance": (min(float(o.mesh_min_distance) for o in outcomes)  # type: ignore[arg-type]
                              if outcomes and outcomes[0].mesh_min_distance is not None else None),
        "self_collisions": (sum(bool(o.self_collided) for o in outcomes)
                            if outcomes and outcomes[0].self_collided is not None else None),
        "mesh_self_collisions": (sum(bool(o.mesh_self_collided) for o in outcomes)
                                 if outcomes and outcomes[0].mesh_self_collided is not None else None),
        "reachable_goals": sum(o.goal_reachable for o in outcomes),
        "reached": sum(o.reached for o in outcomes),
        "time_to_goal_median_s": (float(np.median(arrivals)) if (arrivals := [float(o.arrival_time) for o in outcomes
                                  if o.reached and o.arrival_time is not None]) else None),
    }


def _reach(row: dict[str, Any]) -> str:
    """The reach cells of a row: reached of the reachable goals, and the median time to goal."""
    time_cell = "-" if row.get("time_to_goal_median_s") is None else f"{row['time_to_goal_median_s']:.2f}"
    return f" {row['reached']}/{row['reachable_goals']} | {time_cell} |"


def _self(row: dict[str, Any]) -> str:
    """The self-collision cell of a row ('' when the scenario checks none): spheres, meshes."""
    if row.get("self_collisions") is None:
        return ""
    meshes = row.get("mesh_self_collisions")
    return f" {row['self_collisions']}, {'-' if meshes is None else meshes} |"


def _mesh(row: dict[str, Any]) -> str:
    """The referee's cells of a row ('' when not refereed)."""
    if row.get("mesh_collisions") is None:
        return ""
    return f" {row['mesh_collisions']} | {row['mesh_min_distance']:+.4f} |"


def arm_stress_markdown(results: dict[str, Any]) -> str:
    """``table.md``: the summary and the per-family breakdown (with the mesh referee's columns if refereed)."""
    c = results["config"]
    columns = ["rollouts", "collisions", "limit_violations", "rollouts_with_fallback", "fallback_steps",
               "safe_control_steps", "unsafe_solver_steps", "acceleration_violation_steps"]
    refereed = bool(results.get("referee_definition"))
    mesh_header, mesh_rule = (" mesh collisions | min mesh clearance m |", "---|---|") if refereed else ("", "")
    referee = f" Referee: {results['referee_definition']}." if refereed else ""
    checks_self = any(row.get("self_collisions") is not None for row in results["table"])
    self_header, self_rule = (" self-collisions (spheres, meshes) |", "---|") if checks_self else ("", "")
    lines = [f"'{results['scenario']['name']}' adversarial goal suite ({c['trials']} trials x 2 methods, horizon "
             f"{c['horizon']}, {c['steps']} steps, seed {c['seed']}, {results['wall_time_s']:.0f} s).", "",
             f"Collision: {results['collision_definition']}. Limit violation: {results['limit_definition']}."
             f"{referee} Initial states: {results['initial_states']['from']}. Reached: the end effector at its last "
             f"goal (within the scenario's arrival radius, every joint under its arrival speed) after that goal was "
             f"set, with no collision or limit left, among the rollouts whose last goal is reachable (a rest "
             f"configuration there in the braking set was found); the suite runs its fixed steps.", "",
             "| Method | " + " | ".join(columns) + " | min distance m | solve ms median / p95 |" + mesh_header
             + self_header + " reached / reachable goals | time to goal median s |",
             "|---" * (len(columns) + 3) + "|" + mesh_rule + self_rule + "---|---|"]
    for row in results["table"]:
        lines.append(f"| {row['name']} | " + " | ".join(str(row[k]) for k in columns)
                     + f" | {row['min_distance']:.4f} | {row['solve_ms_median']:.2f} / {row['solve_ms_p95']:.2f} |"
                     + _mesh(row) + _self(row) + _reach(row))
    lines += ["", "| Family | Method | rollouts | collisions | limit violations | rollouts with fallback | "
              "fallback steps | min distance m |" + mesh_header + self_header
              + " reached / reachable goals | time to goal median s |",
              "|---|---|---|---|---|---|---|---|" + mesh_rule + self_rule + "---|---|"]
    for row in results["families"]:
        lines.append(f"| {row['family']} | {row['name']} | {row['rollouts']} | {row['collisions']} | "
                     f"{row['limit_violations']} | {row['rollouts_with_fallback']} | {row['fallback_steps']} | "
                     f"{row['min_distance']:.4f} |" + _mesh(row) + _self(row) + _reach(row))
    return "\n".join(lines) + "\n"
