"""The arm study: baseline MPC vs SV-MPC on any arm scenario (the paper's Figure 2 is the iiwa's).

Initial states are drawn (seeded) from the scenario's ``[initial_states]`` table
and kept only if they lie in the braking safe set {V_b >= 0}, no collision
sphere is in an obstacle and (``blocked_path``) the straight segment from the
end effector to the goal passes through an obstacle.  Each method runs the task
in closed loop on the plant: pinocchio ABA integrated with ``plant_substeps``
semi-implicit Euler substeps per MPC step (finer than the MPC's Euler model).
One trial (its plant, :class:`~svmpc.studies.arm_trial.ArmPlant`, and its rollout) is
:mod:`svmpc.studies.arm_trial`; this module is the driver, the summaries, the table and the outputs.
The trials run as one job batch on any executor (:mod:`svmpc.studies.arm_trial_batch`:
a local pool, Ray, a resumable job record).

Value functions are looked up by name in :mod:`svmpc.studies.arm_values`.
The figures are drawn by :mod:`svmpc.plots.arm_figures` (plots import studies,
not the other way round).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from svmpc.atomic_files import write_text_atomic
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.control.settings import MpcSettings
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings
from svmpc.config.limits import check_trials
from svmpc.safety.arm_goal_reach import GoalReach, goal_witness
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.systems.fixed_base_arm import FixedBaseArm
from svmpc.studies.arm_movers import REST_SPEED, initial_mover_margins
from svmpc.studies.arm_plants import describe_plant
from svmpc.studies.arm_trial import ARM_STARTS, PLANTS, REFEREES, PlantError, TrialResult, initial_states
from svmpc.studies.arm_trial_batch import (ArmStudyWorkload, ArmTrialCheck, ArmTrialContext, run_arm_trial,
                                           study_value_functions)
from svmpc.studies.study_engine import StudyRun, StudyTrials, run_study_kind


@dataclass(frozen=True)
class MethodSummary:
    """Aggregates of one method over all trials."""

    method: str
    trials: int
    successes: int
    success_rate: float
    mean_cost: float
    collisions: int
    joint_limit_violations: int
    acceleration_violation_steps: int
    max_acceleration_excess: float
    fallbacks: int
    solve_time_median_ms: float
    solve_time_p95_ms: float
    mesh_collisions: int | None = None  # trials the mesh referee saw a mesh touch an obstacle (None: not refereed)
    mesh_min_distance: float | None = None  # m, the smallest mesh clearance over the trials
    reaches: int = 0  # trials that arrived at the goal without a collision or a limit left
    reach_rate: float = 0.0
    time_to_goal_median: float | None = None  # s, over the reaching trials (None: none reached)
    time_to_goal_max: float | None = None  # s
    contact_collisions: int | None = None  # trials in which MuJoCo's contacts went below 0 (None: svmpc's plant)
    contact_min_distance: float | None = None  # m, the smallest MuJoCo contact distance over the trials
    self_collisions: int | None = None  # trials in which two of the arm's spheres overlapped (None: not checked)
    self_min_distance: float | None = None  # m, the smallest sphere-pair distance over the trials
    mesh_self_collisions: int | None = None  # trials in which two URDF meshes of the arm met (None: not refereed)
    mesh_self_min_distance: float | None = None  # m (0: in contact)


def summarise(method: str, results: list[TrialResult]) -> MethodSummary:
    refereed = [r for r in results if r.mesh_min_distance is not None]
    if refereed and len(refereed) != len(results):
        raise ConfigError(f"{method}: {len(refereed)} of {len(results)} trials were refereed by the meshes; "
                          "a summary needs all or none")
    times = np.concatenate([np.array(r.solve_times) for r in results]) * 1e3
    n = len(results)
    successes = sum(r.success for r in results)
    arrivals = [float(r.arrival_time) for r in results if r.reached and r.arrival_time is not None]
    contacts = [r for r in results if r.contact_min_distance is not None]
    checked = [r for r in results if r.self_min_distance is not None]
    meshes = [r for r in results if r.mesh_self_min_distance is not None]
    return MethodSummary(
        method=method,
        trials=n,
        successes=successes,
        success_rate=successes / n,
        mean_cost=float(np.mean([r.cost for r in results])),
        collisions=sum(r.collided for r in results),
        joint_limit_violations=sum(r.joint_limits_violated for r in results),
        acceleration_violation_steps=sum(r.acceleration_violation_steps for r in results),
        max_acceleration_excess=max(r.max_acceleration_excess for r in results),
        fallbacks=sum(r.fallbacks for r in results),
        solve_time_median_ms=float(np.median(times)),
        solve_time_p95_ms=float(np.percentile(times, 95)),
        mesh_collisions=sum(bool(r.mesh_collided) for r in refereed) if refereed else None,
        mesh_min_distance=min(float(r.mesh_min_distance) for r in refereed) if refereed else None,  # type: ignore[arg-type]
        reaches=len(arrivals),
        reach_rate=len(arrivals) / n,
        time_to_goal_median=float(np.median(arrivals)) if arrivals else None,
        time_to_goal_max=max(arrivals) if arrivals else None,
        contact_collisions=sum(bool(r.contact_collided) for r in contacts) if contacts else None,
        contact_min_distance=min(float(r.contact_min_distance) for r in contacts) if contacts else None,  # type: ignore[arg-type]
        self_collisions=sum(bool(r.self_collided) for r in checked) if checked else None,
        self_min_distance=min(float(r.self_min_distance) for r in checked) if checked else None,  # type: ignore[arg-type]
        mesh_self_collisions=sum(bool(r.mesh_self_collided) for r in meshes) if meshes else None,
        mesh_self_min_distance=(min(float(r.mesh_self_min_distance) for r in meshes)  # type: ignore[arg-type]
                                if meshes else None),
    )


@dataclass(frozen=True)
class StudyResult:
    """Everything the study produced."""

    scenario: ArmScenario
    initial_states: np.ndarray
    trials: dict[str, list[TrialResult]]
    summaries: dict[str, MethodSummary]
    braking_torque_margin_min: float
    braking_box_margin_min: float = math.inf
    value_notes: dict[str, str] = field(default_factory=dict)
    goal_reach: GoalReach | None = None  # the goal's verdict (reachable with a witness, or why not)
    plant: str = "svmpc"  # PLANTS: the plant the closed loops ran on
    plant_description: str = "pinocchio ABA"  # what that plant is (its dynamics, integrator, version)

    def paired_cost(self, method: str, reference: str = "sv-mpc-braking") -> dict[str, float] | None:
        """Trial-by-trial cost of ``method`` against ``reference`` over the trials both succeed in."""
        if method not in self.trials or reference not in self.trials or method == reference:
            return None
        pairs = [(a.cost, b.cost) for a, b in zip(self.trials[method], self.trials[reference]) if a.success and b.success]
        if not pairs:
            return None
        diff = np.array([a - b for a, b in pairs])
        return {"pairs": len(pairs), "lower_cost_share": float(np.mean(diff < -1e-6)),
                "mean_cost_difference": float(diff.mean()), "median_cost_difference": float(np.median(diff))}

    @property
    def results(self) -> dict:
        """results.json's content."""
        return results_payload(self)

    @property
    def table(self) -> str:
        """table.md's content."""
        return format_table(self)

    def write(self, out: Path) -> list[Path]:
        """results.json and table.md in ``out`` (the figures: :func:`svmpc.plots.arm_figures.write_figures`)."""
        return write_outputs(self, out)


@dataclass(frozen=True)
class ArmStudyConfig:
    """What an arm study runs: trials (default: the scenario's), SV-MPC's value, the plant and the judges."""

    trials: int | None = None  # initial states (default: the scenario's [initial_states] count)
    value: str = "braking"  # SV-MPC's value (svmpc.studies.arm_values); "none": the baseline only
    steps: int | None = None  # the task's timeout in steps (default: the task's)
    friction: PlantError | None = None  # what the plant has that the model lacks
    workers: int = 1
    referee: str = "mesh"  # "mesh": the URDF's collision meshes also judge every substep; "none"
    torque_observer: bool = False  # a joint-torque observer between the controller and the plant
    plant: str = "svmpc"  # the closed loops' plant (PLANTS)
    baseline: bool = True  # also run the baseline
    starts: str = "uniform"  # ARM_STARTS: the scenario's box, or its states pushed into the boundary band
    record_replay: bool = False  # keep trial 0's joint path and plans (for a replay)

    def __post_init__(self) -> None:
        if self.referee not in REFEREES:
            raise ConfigError(f"referee must be one of {', '.join(REFEREES)}, got {self.referee!r}")
        if self.plant not in PLANTS:
            raise ConfigError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.starts not in ARM_STARTS:
            raise ConfigError(f"starts must be one of {', '.join(ARM_STARTS)} for an arm, got {self.starts!r}")
        if not self.baseline and self.value == "none":
            raise ConfigError("value 'none' runs the baseline only; it cannot be left out as well")
        if self.trials is not None:
            check_trials(self.trials)
        if self.workers < 1:
            raise ConfigError(f"workers must be >= 1, got {self.workers}")


class ArmStudy:
    """The arm kind of :mod:`svmpc.studies.study_engine`: the baseline (unless left out) and SV-MPC (unless
    ``value == "none"``) from the same initial states, on the arm's plant.

    Any value other than braking runs beside SV-MPC with the braking set, so the
    table compares the two on the same states.
    Each trial is a pure function of its job, so the results are the same on any executor.
    ``referee`` "mesh" also judges every plant substep by the URDF's collision meshes
    (:class:`~svmpc.geometry.mesh_referee.MeshReferee`; success stays the spheres'), "none" does not.
    ``starts`` "band" draws the initial states in the braking set's boundary band
    (:func:`~svmpc.studies.arm_trial.initial_states`).
    ``plant`` "svmpc" runs the closed loops on :class:`ArmPlant`, "mujoco" in MuJoCo
    (:class:`~svmpc.studies.arm_plants.MujocoArmPlant`; the trials also carry MuJoCo's contact verdicts).
    """

    def __init__(self, scenario: ArmScenario, config: ArmStudyConfig, settings: MpcSettings | None = None):
        if config.steps is not None:
            scenario = scenario.with_task(scenario.task.with_steps(config.steps))
        self.scenario, self.config = scenario, config
        self.robot = build_arm(scenario)
        self.settings = settings or arm_settings(scenario)
        self.braking = braking_value_function(scenario, self.robot)
        self.x0s = np.zeros((0, 0))
        self.methods: dict[str, SafetyValueFunction | None] = {}
        self.plant_text = ""

    def trials(self) -> StudyTrials:
        scenario, robot, config = self.scenario, self.robot, self.config
        self.x0s = initial_states(scenario, robot, self.braking, config.trials, config.starts)
        self.plant_text = describe_plant(config.plant, scenario, robot)  # MuJoCo's: its model is built (and checked) here first
        self.methods = study_value_functions(config.value, scenario, robot, self.braking, config.baseline)
        friction = None if config.friction is None or config.friction.is_zero else config.friction
        workload = ArmStudyWorkload(scenario, config.value, self.settings, friction, config.record_replay,
                                    config.referee, config.torque_observer, config.plant, config.baseline,
                                    config.starts)
        jobs = [(method, i, x0) for method in self.methods for i, x0 in enumerate(self.x0s)]
        batch = JobBatch(run_arm_trial, workload, "arm trials",
                         local_context=ArmTrialContext(workload, robot, self.methods),
                         check=ArmTrialCheck(robot, scenario.task.steps, config.record_replay, config.referee != "none",
                                             scenario.task.time_step, contacts=config.plant == "mujoco",
                                             self_collision=scenario.self_collision, movers=bool(scenario.movers)))
        return StudyTrials(batch, jobs, workload.fingerprint_description(len(self.x0s)))

    def report(self, run: StudyRun, log: Callable[[str], None]) -> "StudyResult":
        scenario, robot, braking, x0s = self.scenario, self.robot, self.braking, self.x0s
        done: list[TrialResult] = run.results
        results = {method: done[k * len(x0s):(k + 1) * len(x0s)] for k, method in enumerate(self.methods)}
        summaries = {m: summarise(m, r) for m, r in results.items()}
        notes = {m: vf.describe() for m, vf in self.methods.items() if vf is not None and hasattr(vf, "describe")}
        if scenario.movers:
            margins = initial_mover_margins(scenario, braking, x0s)
            below = int(np.sum(margins < 0.0))
            verdict = ("every start is certified" if below == 0 else
                       f"{below} of {len(margins)} starts are outside the certified set against their movers")
            notes["movers"] = (f"the braking certificate against each trial's movers at its start, min W(x0; 0) = "
                               f"{float(np.min(margins)):+.3f} m ({verdict})")
        torque_margin = min(braking.torque_margin(x) for x in x0s)
        box_margin = min(braking.box_margin(x, np.array(scenario.acceleration_lower),
                                            np.array(scenario.acceleration_upper)) for x in x0s)
        return StudyResult(scenario, x0s, results, summaries, torque_margin, box_margin, notes,
                           study_goal_reach(scenario, robot, braking, self.settings.value_margin), self.config.plant,
                           self.plant_text)


def run_study(
    scenario: ArmScenario | None = None,
    trials: int | None = None,
    value: str = "braking",
    settings: MpcSettings | None = None,
    steps: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    record_replay: bool = False,
    friction: PlantError | None = None,
    workers: int = 1,
    executor: Executor | None = None,
    record: RecordSettings | None = None,
    log: Callable[[str], None] = print,
    referee: str = "mesh",
    torque_observer: bool = False,
    plant: str = "svmpc",
    baseline: bool = True,
    starts: str = "uniform",
) -> StudyResult:
    """:class:`ArmStudy` (default: the shipped iiwa, ``kuka``) on the study engine, its options as keywords
    (``progress("arm trials", done, total)``).

    The trials are one :class:`~svmpc.execution.JobBatch`: ``executor`` runs them
    (default: a local pool of ``workers``, this process for one), ``record`` keeps
    the finished ones as they complete (``--resume`` skips them)."""
    config = ArmStudyConfig(trials, value, steps, friction, workers, referee, torque_observer, plant, baseline,
                            starts, record_replay)
    if scenario is None:
        from svmpc.scenarios.shipped import load_shipped

        scenario = load_shipped("kuka")  # the paper's iiwa, checked whole
    report = None if progress is None else (lambda done, total: progress("arm trials", done, total))
    result = run_study_kind(ArmStudy(scenario, config, settings), executor=executor, workers=workers, record=record,
                            progress=False, log=log, on_complete=report)
    assert isinstance(result, StudyResult)
    return result


def study_goal_reach(scenario: ArmScenario, robot: FixedBaseArm, braking: SafetyValueFunction,
                     level: float) -> GoalReach:
    """The study's goal's verdict: a rest configuration at it in {V_b >= level} (seeded from the posture)."""
    return goal_witness(robot, braking, scenario.task.goal, scenario.task.arrival_radius, level,
                        np.array(scenario.initial_states.posture), seed=scenario.initial_states.seed)


def results_payload(result: StudyResult) -> dict:
    """The study as JSON-compatible data (results.json)."""
    return {
        "scenario": result.scenario.to_dict(),
        "plant": {"name": result.plant, "description": result.plant_description},
        "initial_states": result.initial_states.tolist(),
        "braking_torque_margin_min_Nm": result.braking_torque_margin_min,
        "braking_box_margin_min_rad_s2": result.braking_box_margin_min,
        "summaries": {m: _without_unchecked_self(asdict(s)) for m, s in result.summaries.items()},
        "value_notes": result.value_notes,
        "goal": {"position": list(result.scenario.task.goal), "arrival_radius_m": result.scenario.task.arrival_radius,
                 "arrival_speed_rad_s": result.scenario.task.arrival_speed, "timeout_s": result.scenario.task.duration,
                 **({} if result.goal_reach is None else result.goal_reach.to_dict())},
        "paired_cost_vs_braking": {m: p for m in result.summaries if (p := result.paired_cost(m))},
        "trials": {
            m: [_without_unchecked_self({k: v for k, v in asdict(r).items()
                                         if k not in ("solve_times", "joint_path", "plan_paths")})
                for r in rs]
            for m, rs in result.trials.items()
        },
    }


def write_outputs(result: StudyResult, out: Path) -> list[Path]:
    """results.json and table.md in ``out`` (the figures: :func:`svmpc.plots.arm_figures.write_figures`)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "table.md"]
    write_text_atomic(paths[0], json.dumps(results_payload(result), indent=1) + "\n")
    write_text_atomic(paths[1], format_table(result))
    return paths


SELF_FIELDS = ("self_collided", "self_min_distance", "mesh_self_collided", "mesh_self_min_distance",
               "self_collisions", "mesh_self_collisions")


def _without_unchecked_self(fields: dict) -> dict:
    """``fields`` less the self-collision ones that are None (not checked): a scenario without
    ``[collision] self`` writes the results.json it wrote before."""
    return {k: v for k, v in fields.items() if not (k in SELF_FIELDS and v is None)}


def self_cells(summary: MethodSummary, refereed: bool) -> str:
    """The self-collision cells of a table row: ``0 | +0.0123 |`` (and the meshes' when refereed)."""
    def cells(count: int | None, clearance: float | None) -> str:
        return " - | - |" if count is None or clearance is None else f" {count} | {clearance:+.4f} |"

    return cells(summary.self_collisions, summary.self_min_distance) + (
        cells(summary.mesh_self_collisions, summary.mesh_self_min_distance) if refereed else "")


def reach_cells(summary: MethodSummary) -> str:
    """The reach and time-to-goal cells of a table row: ``9/10 (90%) | 0.84 / 1.20``."""
    times = ("-" if summary.time_to_goal_median is None or summary.time_to_goal_max is None
             else f"{summary.time_to_goal_median:.2f} / {summary.time_to_goal_max:.2f}")
    return f"{summary.reaches}/{summary.trials} ({100 * summary.reach_rate:.0f}%) | {times}"


def format_table(result: StudyResult) -> str:
    """The summary table as Markdown (with the mesh referee's columns when the trials were refereed)."""
    refereed = any(s.mesh_collisions is not None for s in result.summaries.values())
    contacts = any(s.contact_collisions is not None for s in result.summaries.values())
    mesh_header = " mesh collisions | min mesh clearance (m) |" if refereed else ""
    mesh_header += " MuJoCo contact collisions | min contact distance (m) |" if contacts else ""
    checked = any(s.self_collisions is not None for s in result.summaries.values())
    self_header = ((" self-collisions (spheres) | min self clearance (m) |"
                    + (" mesh self-collisions | min mesh self clearance (m) |" if refereed else "")) if checked else "")
    lines = [
        "| method | success | reach | time to goal, median / max (s) | mean cost | collisions | joint-limit viol. "
        "| accel-viol. steps (max excess, rad/s^2) | fallbacks | solve median / p95 (ms) |" + mesh_header + self_header,
        "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if refereed else "") + ("---|---|" if contacts else "")
        + (("---|---|" * (2 if refereed else 1)) if checked else ""),
    ]
    for s in result.summaries.values():
        mesh = ""
        if refereed:
            mesh = (" - | - |" if s.mesh_collisions is None or s.mesh_min_distance is None
                    else f" {s.mesh_collisions} | {s.mesh_min_distance:+.4f} |")
        if contacts:
            mesh += (" - | - |" if s.contact_collisions is None or s.contact_min_distance is None
                     else f" {s.contact_collisions} | {s.contact_min_distance:+.4f} |")
        lines.append(
            f"| {s.method} | {s.successes}/{s.trials} ({100 * s.success_rate:.0f}%) | {reach_cells(s)} | "
            f"{s.mean_cost:.3f} | "
            f"{s.collisions} | {s.joint_limit_violations} | {s.acceleration_violation_steps} "
            f"({s.max_acceleration_excess:.2f}) | "
            f"{s.fallbacks} | {s.solve_time_median_ms:.2f} / {s.solve_time_p95_ms:.2f} |" + mesh
            + (self_cells(s, refereed) if checked else "")
        )
    lines.append("")
    task = result.scenario.task
    lines.append(f"Reach: trials that arrived -- the end effector within {task.arrival_radius:g} m of the goal with "
                 f"every joint slower than {task.arrival_speed:g} rad/s -- with no collision and no limit left, "
                 f"within the {task.duration:g} s timeout; the time to goal is over those trials.")
    if result.goal_reach is not None:
        verdict = result.goal_reach
        lines.append(f"Goal {list(task.goal)}: {verdict.status.upper() if not verdict.reachable else verdict.status} "
                     f"({verdict.note})" + ("" if verdict.reachable else
                                            "; no method can arrive, so its reach rate says nothing of SV-MPC") + ".")
    if refereed:
        lines.append("Collisions and success are judged by the controller's collision model (its spheres or point); "
                     "mesh collisions count the trials in which a URDF collision mesh touched an obstacle at some plant "
                     "substep (the mesh referee, coal's distances), and the clearance is the smallest signed "
                     "mesh-obstacle distance over the trials (negative: in contact).")
    if result.plant != "svmpc":
        lines.append(f"Plant: {result.plant_description}.")
    if contacts:
        lines.append("MuJoCo contact collisions count the trials in which one of MuJoCo's robot-obstacle contacts "
                     "(a link's collision geometry, meshes as their convex hulls) had a negative distance after some "
                     "MuJoCo step; the distance is the smallest over the trials, capped at the 0.05 m detection gap.")
    if checked:
        lines.append("Self-collisions ([collision] self = true): trials in which two of the arm's collision spheres on "
                     "links that can touch overlapped at some plant substep (a failure: success counts them); "
                     + ("mesh self-collisions: trials in which two of the URDF's collision meshes of such links met "
                        "(the mesh self referee, coal; its clearance is <= 0 in contact: 0 between two meshes, as "
                        "coal reports no depth there). " if refereed else "")
                     + "Which pairs: docs/arms.md, Self-collision.")
    bounds = [r.friction_acceleration_bound for rs in result.trials.values() for r in rs]
    if max(bounds, default=0.0) > 0.0:
        lines.append(f"Unmodelled plant friction can change an acceleration by at most {max(bounds):.2f} rad/s^2 "
                     f"(sup over the visited states of max_i sum_j |M^-1_ij| (damping |v_j| + coulomb)); the MPC's model has "
                     f"no friction, so the plant's excess over the box is bounded by this less the rows' back-off.")
    for method in result.summaries:
        paired = result.paired_cost(method)
        if paired:
            lines.append(f"{method} vs sv-mpc-braking, over the {paired['pairs']} trials both succeed in: lower cost in "
                         f"{100 * paired['lower_cost_share']:.0f}%, mean cost difference {paired['mean_cost_difference']:+.4f} "
                         f"(median {paired['median_cost_difference']:+.4f}).")
    for method, note in result.value_notes.items():
        lines.append(f"{method}: {note}")
    if result.scenario.movers:

        lines.append(mover_table(result))
    lines.append(f"Braking soundness: min torque margin over the initial states' braking trajectories "
                 f"{result.braking_torque_margin_min:.1f} N·m (>= 0 means the torque limits realise braking); "
                 f"min acceleration-box margin of the braking rollouts {result.braking_box_margin_min:.2f} rad/s^2 "
                 f"(braking at {result.scenario.braking_fraction:g} of the box; >= 0 means braking keeps the coffee).")
    return "\n".join(lines) + "\n"


def _verdicts(rs: list, collided: str, at_rest: str, closest: str) -> list[str]:
    """One judge's cells: trials with a collision while moving, with a contact at rest, the closest while moving."""
    moving = [getattr(r, closest) for r in rs if getattr(r, closest) is not None]
    return [str(sum(bool(getattr(r, collided)) for r in rs)), str(sum(bool(getattr(r, at_rest)) for r in rs)),
            f"{min(moving):+.3f}" if moving else "-"]


def mover_table(result: StudyResult) -> str:
    """The movers' columns: collisions while moving and contacts at rest (spheres; meshes; MuJoCo's contacts on
    its plant), the closest approach while moving, protective stops."""
    trials = result.trials
    refereed = any(r.mesh_mover_collided is not None for rs in trials.values() for r in rs)
    mujoco = any(r.contact_mover_collided is not None for rs in trials.values() for r in rs)
    header = ("| method | collisions while moving (spheres) | contacts at rest (spheres) | "
              "min clearance while moving (m) |" + (" collisions while moving (meshes) | contacts at rest (meshes) | "
                                                    "min mesh clearance while moving (m) |" if refereed else "")
              + (" MuJoCo contacts while moving | MuJoCo contacts at rest | min MuJoCo contact while moving (m) |"
                 if mujoco else "")
              + " protective stops (trials) | stop steps |")
    lines = ["", "People (moving obstacles):", "", header, "|" + "---|" * (header.count("|") - 1)]
    for method, rs in trials.items():
        cells = [method] + _verdicts(rs, "mover_collided", "mover_rest_contact", "mover_moving_min_distance")
        if refereed:
            cells += _verdicts(rs, "mesh_mover_collided", "mesh_mover_rest_contact", "mesh_mover_moving_min_distance")
        if mujoco:
            cells += _verdicts(rs, "contact_mover_collided", "contact_mover_rest_contact",
                               "contact_mover_moving_min_distance")
        cells += [f"{sum(r.protective_stops for r in rs)} ({sum(r.protective_stops > 0 for r in rs)})",
                  str(sum(r.protective_stop_steps for r in rs))]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"A collision is a contact with a mover at a plant substep while some joint moves faster than "
                 f"{REST_SPEED:g} rad/s; a contact at rest (a person walking into the standing arm) is counted apart. "
                 "Success and reach also require no collision with a mover; the collisions column above counts the "
                 "static obstacles." + (" MuJoCo's columns: its own robot-mover distance (mj_geomDistance, meshes as "
                                        "convex hulls) at every step; the movers take part in no contact, so their "
                                        "push on the arm is in neither plant." if mujoco else ""))
    return "\n".join(lines) + "\n"
