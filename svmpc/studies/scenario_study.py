"""The study of any scenario: SV-MPC against the state-constrained baseline over seeded trials.

Initial states are drawn (seeded) from {V_s >= 0} inside the scenario's
sampling box, and the same states serve every method and horizon.  A rollout
lasts the task's duration; success means the plant never entered the failure
set (checked after every control period).  The referee (``referee="continuous"``,
the default) also checks l along the plant's continuous path between those
samples; its verdict and the smallest clearance are columns of the table.  Rollouts run in worker processes
when the scenario can be rebuilt there (a scenario file); a scenario built
in code runs in this process.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.config.input_files import parse_toml_text, read_text_file
from svmpc.config.limits import MAX_SCENARIO_FILE_BYTES, MAX_TRIALS
from svmpc.control import MpcController
from svmpc.control.scenario_controller import controller_for_scenario
from svmpc.errors import ConfigError
from svmpc.geometry.planar_shapes import shape_corners
from svmpc.execution import Executor, JobBatch, RecordSettings, StagedFile
from svmpc.execution.result_checks import expect_equal, expect_failure_step, expect_states, expect_type, expect_vector
from svmpc.safety.grid_certificate import DEFAULT_BAND, certificate_of, certified_level
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.scenario_approach import epsilon_bound
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.scenarios.scenario import Scenario
from svmpc.scenarios.scenario_file import parse_scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.metrics import higher_cost_share, percentiles_ms, referee_verdict, success_rate
from svmpc.simulation.system_plant import check_referee, scenario_plant
from svmpc.studies.mover_trials import reach_columns, run_mover_trial
from svmpc.studies.planar_outcome import TrialOutcome, outcome_of
from svmpc.studies.study_engine import StudyRun, StudyTrials, run_study_kind

CLOSED_LOOP_BETA = 1e-6  # confidence 1 - beta of the study's closed-loop scenario bound (as verify's default)
STARTS = ("uniform", "band", "corner")  # where a study's initial states are drawn (StudyConfig.starts)
CORNER_RADIUS = 0.25  # "corner" starts: the position within delta + this of an obstacle's corner (l's unit)


@dataclass(frozen=True)
class Method:
    """One row of a study table: SV-MPC or the baseline at a planning horizon."""

    uses_value: bool
    horizon: int

    @property
    def name(self) -> str:
        return f"{'SV-MPC' if self.uses_value else 'Baseline'} ({self.horizon})"

    @property
    def key(self) -> str:
        return f"{'svmpc' if self.uses_value else 'baseline'}-{self.horizon}"


def study_methods(horizons: tuple[int, ...], baseline: bool = True) -> list[Method]:
    """SV-MPC at every horizon, then (``baseline``) the baseline at every horizon (the paper's row order)."""
    return [Method(True, h) for h in horizons] + ([Method(False, h) for h in horizons] if baseline else [])


@dataclass(frozen=True)
class StudyConfig:
    """What to run: trials, horizons, seed, parallelism, and the reference method of the cost column."""

    trials: int = 20
    horizons: tuple[int, ...] = (10, 20)
    seed: int = 0
    workers: int = 2
    reference_horizon: int | None = None  # SV-MPC at this horizon (default: the middle horizon)
    referee: str = "continuous"  # the second judge (svmpc.simulation.system_plant.REFEREES)
    starts: str = "uniform"  # "uniform" in {V >= delta}; "band": in {delta <= V < delta + DEFAULT_BAND};
    # "corner": in {V >= delta} with the position within delta + CORNER_RADIUS of an obstacle's corner
    baseline: bool = True  # also run the baseline (False: SV-MPC alone, e.g. a long run of the referee)

    def __post_init__(self) -> None:
        check_referee(self.referee)
        if self.starts not in STARTS:
            raise ConfigError(f"--starts must be one of {', '.join(STARTS)}, got {self.starts!r}")
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ConfigError(f"--trials must be in [1, {MAX_TRIALS}], got {self.trials}")
        if not self.horizons or min(self.horizons) < 2 or len(set(self.horizons)) != len(self.horizons):
            raise ConfigError(f"--horizons must be distinct integers >= 2, got {self.horizons}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")

    @property
    def reference(self) -> Method:
        horizon = self.reference_horizon or sorted(self.horizons)[len(self.horizons) // 2]
        return Method(True, horizon)


class ScenarioSource:
    """How a worker process rebuilds the scenario and loads its value (the scenario file's text)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.path = Path(scenario.source) if scenario.system_table is not None else None
        if self.path is not None and not self.path.is_file():
            self.path = None
        # The file's text travels with the source: a worker on another machine needs no copy of it.
        self.text = None if self.path is None else read_text_file(self.path, "scenario file",
                                                                   MAX_SCENARIO_FILE_BYTES, ConfigError)
        if self.text is not None and self._rebuilt().safety_hash() != scenario.safety_hash():
            self.path = self.text = None  # changed in code after loading: the file no longer describes it

    def _rebuilt(self) -> Scenario:
        return parse_scenario(parse_toml_text(self.text, str(self.path), ConfigError), str(self.path))

    @property
    def rebuildable(self) -> bool:
        return self.path is not None

    def __getstate__(self) -> dict[str, Any]:
        if not self.rebuildable:
            raise ConfigError("this scenario was built in code: run it with workers=1")
        return {"path": self.path, "text": self.text}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.path, self.text = state["path"], state["text"]
        self.scenario = self._rebuilt()

    def load_value(self, path: str | Path) -> GridValueFunction:
        from svmpc.safety.scenario_value import load_value

        return load_value(path, self.scenario)


def draw_initial_states(scenario: Scenario, vf: GridValueFunction, count: int, seed: int,
                        level: float | None = None, band: float | None = None,
                        corner_radius: float | None = None) -> np.ndarray:
    """``count`` states uniform in the scenario's sampling box, restricted to V_s >= ``level``.

    The default level is the value's certified level (``svmpc verify``), else 0.  With ``band`` the
    states lie in the boundary band level <= V_s < level + band (where SV-MPC's plans end); with
    ``corner_radius`` their position lies within level + corner_radius of an obstacle's corner (V >= level
    keeps a state about level from every obstacle; a corner is where a coarse grid's interpolated V
    reaches furthest into the obstacle).
    """
    if level is None:
        level = certified_level(vf) or 0.0
    lower, upper = scenario.sampling_box()
    below = None if band is None else level + band
    near = None
    if corner_radius is not None:
        planar = scenario.planar_geometry
        corners = (np.zeros((0, 2)) if planar is None else
                   np.concatenate([shape_corners(shape) for shape in planar.obstacles] + [np.zeros((0, 2))]))
        if not len(corners):
            raise ConfigError(f"scenario '{scenario.name}': --starts corner needs an obstacle with corners "
                              "(a box or a polygon)")
        near = (corners, tuple(scenario.system.position_axes), float(level + corner_radius))
    return sample_superlevel_set(vf, count, level, np.random.default_rng(seed), lower, upper, below=below,
                                 near=near)


def build_controller(scenario: Scenario, method: Method, value_function: Any,
                     builder: Any | None = None) -> MpcController:
    """The MPC of ``method`` (the value function is used by SV-MPC only): :func:`controller_for_scenario`."""
    return controller_for_scenario(scenario, value_function if method.uses_value else None, method.horizon,
                                   builder)


def goal_distance_cost(scenario: Scenario) -> Callable[[np.ndarray, np.ndarray], float]:
    """The paper's running cost r(x) = ||position - goal||, times dt (cost in m*s)."""
    gx, gy = scenario.task.goal
    a0, a1 = scenario.system.position_axes
    dt = scenario.task.time_step

    def cost(x: np.ndarray, u: np.ndarray) -> float:
        return dt * float(np.hypot(x[a0] - gx, x[a1] - gy))

    return cost


# ---------------------------------------------------------------- worker side
@dataclass(frozen=True)
class StudyWorkload:
    """What every rollout of a study shares: the scenario's source and the value artifact's bytes."""

    source: ScenarioSource
    value: StagedFile
    referee: str = "continuous"

    def build(self) -> "StudyContext":
        with self.value.local_copy() as path:
            return StudyContext(self.source.scenario, self.source.load_value(path), self.referee)


class StudyContext:
    """A worker's scenario and value, and one controller per method (reset before every rollout)."""

    def __init__(self, scenario: Scenario, value_function: Any, referee: str = "continuous"):
        self.scenario, self.value_function, self.referee = scenario, value_function, referee
        self._controllers: dict[Method, MpcController] = {}

    def controller(self, method: Method) -> MpcController:
        if method not in self._controllers:
            self._controllers[method] = build_controller(self.scenario, method, self.value_function)
        return self._controllers[method]


def run_trial(context: StudyContext, job: tuple[int, Method, np.ndarray]) -> TrialOutcome:
    """One rollout of ``method`` from ``initial_state``: a pure function of the job (and the workload)."""
    trial, method, initial_state = job
    scenario = context.scenario
    if scenario.mover is not None:
        return run_mover_trial(context, job)
    result = run_closed_loop(context.controller(method), scenario_plant(scenario, referee=context.referee),
                             initial_state, scenario.task.steps, running_cost=goal_distance_cost(scenario),
                             stop_on_failure=True)
    return outcome_of(result, trial, method)


def check_trial(job: tuple[int, Method, np.ndarray], outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not one of ``job``'s (``--resume``)."""
    trial, method, initial_state = job
    expect_type(outcome, TrialOutcome)
    expect_equal("trial", outcome.trial, trial)
    expect_equal("method", outcome.method, method.key)
    rows = expect_states(outcome.states, initial_state, len(initial_state))
    expect_failure_step(outcome.failed, outcome.failure_step, rows)
    expect_vector("solve_times", outcome.solve_times, rows - 1, "f")
    expect_vector("qp_iterations", outcome.qp_iterations, rows - 1, "iu")


# ---------------------------------------------------------------- driver side
@dataclass(frozen=True)
class PlanarStudyReport:
    """A planar study's report: ``results`` (results.json), the rollouts' ``outcomes``, ``table`` and ``write``."""

    results: dict[str, Any]
    outcomes: list[TrialOutcome]

    @property
    def table(self) -> str:
        from svmpc.studies.study_report import markdown_table

        return markdown_table(self.results)

    def write(self, out: Path) -> list[Path]:
        """results.json and table.md in ``out``."""
        from svmpc.studies.study_report import write_results

        return list(write_results(self.results, out))


class PlanarStudy:
    """The planar kind of :mod:`svmpc.studies.study_engine`: starts drawn from the certified set of a grid
    value, SV-MPC and the baseline at every horizon, rollouts on the scenario's RK4 plant (the referee
    judging the continuous path)."""

    def __init__(self, source: ScenarioSource, value_path: Path, config: StudyConfig, study_name: str = "study"):
        self.source, self.value_path, self.config, self.study_name = source, Path(value_path), config, study_name
        self.value_function = source.load_value(value_path)
        self.methods = study_methods(config.horizons, config.baseline)
        self.initial_states = np.zeros((0, 0))

    def trials(self) -> StudyTrials:
        scenario, vf, config = self.source.scenario, self.value_function, self.config
        self.initial_states = draw_initial_states(
            scenario, vf, config.trials, config.seed, band=DEFAULT_BAND if config.starts == "band" else None,
            corner_radius=CORNER_RADIUS if config.starts == "corner" else None)
        jobs = [(trial, method, self.initial_states[trial]) for method in self.methods
                for trial in range(config.trials)]
        batch = JobBatch(run_trial, StudyWorkload(self.source, StagedFile.read(self.value_path), config.referee),
                         "rollouts", local_context=StudyContext(scenario, vf, config.referee), check=check_trial)
        description = {"study": self.study_name, "scenario": scenario.to_dict(),
                       "safety_hash": vf.metadata.get("safety_hash"), "value_sha256": batch.workload.value.sha256,
                       "trials": config.trials, "horizons": list(config.horizons), "seed": config.seed,
                       "referee": config.referee}
        if config.starts != "uniform":  # a uniform study's fingerprint is what it was before starts existed
            description["starts"] = config.starts
        if not config.baseline:
            description["baseline"] = False
        return StudyTrials(batch, jobs, description, in_process=not self.source.rebuildable)

    def report(self, run: StudyRun, log: Callable[[str], None]) -> PlanarStudyReport:
        scenario = self.source.scenario
        outcomes: list[TrialOutcome] = sorted(run.results, key=lambda o: (o.method, o.trial))
        log(f"{len(run.results)} rollouts of {scenario.task.steps} steps in {run.wall:.1f} s on {run.where}")
        results = assemble_results(scenario, self.value_function, self.config, self.methods, self.initial_states,
                                   outcomes, run.wall, self.study_name)
        return PlanarStudyReport(results, outcomes)


def run_study(
    source: ScenarioSource,
    value_path: Path,
    config: StudyConfig,
    progress: bool = True,
    log: Callable[[str], None] = print,
    study_name: str = "study",
    executor: Executor | None = None,
    record: RecordSettings | None = None,
) -> tuple[dict[str, Any], list[TrialOutcome]]:
    """Run every method on the same seeded initial states; return the results and the outcomes
    (:class:`PlanarStudy` on the study engine; ``svmpc.run_study`` takes either kind).

    ``executor`` runs the rollouts (default: a local pool of ``config.workers``);
    ``record`` keeps the finished rollouts as they complete (``--resume`` skips them).
    """
    report = run_study_kind(PlanarStudy(source, value_path, config, study_name), executor=executor,
                            workers=config.workers, record=record, progress=progress, log=log)
    assert isinstance(report, PlanarStudyReport)
    return report.results, report.outcomes


def assemble_results(
    scenario: Scenario, vf: GridValueFunction, config: StudyConfig, methods: list[Method],
    initial_states: np.ndarray, outcomes: list[TrialOutcome], wall: float, study_name: str = "study",
) -> dict[str, Any]:
    """The table and every trial's outcome as JSON-compatible data."""
    reference_method = config.reference
    by_method = {m.key: sorted((o for o in outcomes if o.method == m.key), key=lambda o: o.trial) for m in methods}
    reference = by_method.get(reference_method.key)
    rows = []
    for method in methods:
        rollouts = by_method[method.key]
        failed = [o.failed for o in rollouts]
        costs = [o.cost for o in rollouts]
        row: dict[str, Any] = {
            "method": method.name, "key": method.key, "horizon": method.horizon,
            "uses_value_function": method.uses_value, "success_rate": success_rate(failed),
            "successes": int(len(failed) - sum(failed)), "trials": len(failed),
        }
        if reference is not None and method != reference_method:
            share, count = higher_cost_share(costs, failed, [o.cost for o in reference],
                                             [o.failed for o in reference])
            row["higher_cost_than_reference"], row["jointly_successful_trials"] = share, count
        else:
            row["higher_cost_than_reference"], row["jointly_successful_trials"] = None, None
        successful = [c for c, f in zip(costs, failed) if not f]
        row["mean_cost_successful"] = float(np.mean(successful)) if successful else None
        row["solve_ms"] = percentiles_ms(np.concatenate([o.solve_times for o in rollouts]))
        row["fallback_steps"] = int(sum(o.fallback_steps for o in rollouts))
        row["trials_with_rejected_plan"] = int(sum(o.rejected_plan for o in rollouts))
        row["referee_collisions"], row["referee_min_margin"] = referee_verdict(rollouts)
        # the trials are a scenario-approach sample of the closed loop itself: N uniform starts of the initial
        # set, k referee collisions -> a bound on the failure probability of a start drawn the same way
        row["closed_loop_eps_bound"] = (float(epsilon_bound(len(rollouts), row["referee_collisions"],
                                                            CLOSED_LOOP_BETA))
                                        if row["referee_collisions"] is not None else None)
        if scenario.mover is not None:
            row.update(reach_columns(rollouts))
        rows.append(row)
    return {
        "study": study_name,
        "scenario": scenario.to_dict(),
        "scenario_source": scenario.source,
        "safety_hash": vf.metadata.get("safety_hash"),
        "value_function": {"convergence": vf.metadata.get("convergence"), "created": vf.metadata.get("created")},
        "config": {"trials": config.trials, "horizons": list(config.horizons), "seed": config.seed,
                   "workers": config.workers, "reference": reference_method.name, "referee": config.referee,
                   "starts": config.starts, "baseline": config.baseline},
        "plant": _plant(scenario, "none").description,
        "referee": _plant(scenario, config.referee).referee or None,
        "closed_loop_beta": CLOSED_LOOP_BETA,
        "cost_definition": "sum over executed steps of dt * ||position - goal|| (m*s)",
        "wall_time_s": wall,
        "table": rows,
        "initial_states": initial_states.tolist(),
        "initial_states_from": initial_set_description(vf) + (
            f"; starts in its boundary band {{delta <= V < delta + {DEFAULT_BAND:g}}}" if config.starts == "band" else
            f"; starts within delta + {CORNER_RADIUS:g} of an obstacle's corner" if config.starts == "corner" else ""),
        "trials": [o.summary() for o in outcomes],
    }


def _plant(scenario: Scenario, referee: str) -> Any:
    """The plant a study's rollouts run on (a trial's among a mover: its description is the same for all)."""
    if scenario.mover is None:
        return scenario_plant(scenario, referee=referee)
    from svmpc.simulation.mover_plant import MoverPlant

    return MoverPlant(scenario, 0, np.zeros(scenario.system.state_dim), referee).plant()


def initial_set_description(vf: GridValueFunction) -> str:
    """Where the initial states were drawn from, in words."""
    certificate = certificate_of(vf)
    if certificate is None:
        return "{V >= 0} (the value carries no certificate)"
    return (f"the certified set {{V >= {certificate.level:g}}} (eps {certificate.eps:g}, beta {certificate.beta:g}, "
            f"N = {certificate.samples}); SV-MPC demands V(x_h) >= max(value_margin, {certificate.level:g})")


def run_rollout(scenario: Scenario, value_function: GridValueFunction, initial_state: Any,
                horizon: int = 20, steps: int | None = None, uses_value: bool = True):
    """One closed-loop rollout of SV-MPC (``uses_value``) or the baseline on the scenario's plant.

    Returns a :class:`~svmpc.simulation.closed_loop.RolloutResult` (states, controls, per-step
    records, ``failed``, ``min_margin``, ``cost`` = sum of dt * distance to the goal).
    ``svmpc.run_rollout`` (:func:`~svmpc.studies.study_kinds.run_any_rollout`) also takes an arm scenario.
    """
    x0 = scenario.check_state(initial_state)
    controller = build_controller(scenario, Method(uses_value, horizon), value_function)
    return run_closed_loop(controller, scenario_plant(scenario), x0, steps or scenario.task.steps,
                           running_cost=goal_distance_cost(scenario))


def compare_methods(scenario: Scenario, value_function: GridValueFunction, start: Any = None, seed: int = 0,
                    horizon: int = 20, log: Callable[[str], None] = print) -> dict[str, Any]:
    """SV-MPC and the baseline from one state (default: seeded, drawn from the safe set), one line each.

    Returns ``{"svmpc-H": RolloutResult, "baseline-H": RolloutResult}``.
    """
    x0 = draw_initial_states(scenario, value_function, 1, seed)[0] if start is None else start
    results = {}
    for uses_value in (True, False):
        method = Method(uses_value, horizon)
        result = run_rollout(scenario, value_function, x0, horizon=horizon, uses_value=uses_value)
        results[method.key] = result
        log(f"{method.name}: {'FAILED at step ' + str(result.failure_step) if result.failed else 'safe'}, "
            f"min margin {result.min_margin:.3f}, cost {result.cost:.2f}, {result.fallback_count} fallback steps")
    return results
