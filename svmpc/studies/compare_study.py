"""``svmpc compare``: SV-MPC against the baseline MPC and two safety filters, under disturbance and mismatch.

Every controller starts from the same seeded states and meets the same
disturbance draws (:class:`~svmpc.simulation.disturbance_models.DisturbanceDraw`
seeded by (seed, trial, level)) on the same plant, whose model error is set by
``mismatch`` (:mod:`svmpc.simulation.model_mismatch`).  The system is a
:class:`Bench` (controllers, plant, goal distance): :class:`GridBench` here for
any grid scenario, :class:`svmpc.studies.arm_compare.ArmBench` for any arm;
a picklable *spec* rebuilds the bench in each worker process.

Controllers (keys of :data:`CONTROLLERS`): SV-MPC, the state-constrained
baseline MPC, and the least-restrictive and CBF-QP filters around the baseline
MPC (``lr-filter``, ``cbf-filter``) or around the unconstrained task MPC
(``lr-filter-task``, ``cbf-filter-task``; grid systems only).  On a scenario with
a ``[disturbance]`` table every value-based controller uses the *robust* value
(solved against the disturbance); ``sv-mpc-nominal`` is SV-MPC with the *nominal*
value, solved without it (``svmpc compare --robust``: :data:`ROBUST_CONTROLLERS`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from svmpc.config.limits import MAX_TRIALS, check_value_margin
from svmpc.control.filter_models import system_filter_model
from svmpc.control.safety_filters import CbfQpFilter, FilterModel, LeastRestrictiveFilter
from svmpc.control.system_problem import SystemProblemBuilder
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings, StagedFile
from svmpc.execution.batch_run import run_batch
from svmpc.execution.result_checks import expect_equal, expect_type, expect_vector
from svmpc.simulation.closed_loop import Controller, Plant, RolloutResult, run_closed_loop
from svmpc.simulation.disturbance_models import DISTURBANCE_MODES, DisturbanceDraw, check_disturbance_levels
from svmpc.simulation.metrics import higher_cost_share, percentiles_ms, referee_cell, referee_verdict, success_rate
from svmpc.simulation.model_mismatch import check_mismatch, weakened_actuators
from svmpc.simulation.system_plant import scenario_plant
from svmpc.safety.grid_certificate import certified_level
from svmpc.safety.scenario_value import load_value
from svmpc.studies.scenario_study import (
    Method,
    ScenarioSource,
    build_controller,
    draw_initial_states,
    goal_distance_cost,
    initial_set_description,
)

CONTROLLERS = {
    "sv-mpc": "SV-MPC",
    "sv-mpc-nominal": "SV-MPC, nominal value",
    "baseline": "Baseline MPC (state constraints)",
    "lr-filter": "LR filter (baseline MPC)",
    "cbf-filter": "CBF-QP filter (baseline MPC)",
    "lr-filter-task": "LR filter (task MPC)",
    "cbf-filter-task": "CBF-QP filter (task MPC)",
}
DEFAULT_CONTROLLERS = ("sv-mpc", "baseline", "lr-filter", "cbf-filter")
ROBUST_CONTROLLERS = ("sv-mpc", "sv-mpc-nominal", "baseline")  # the robust value against the nominal one
REFERENCE = "sv-mpc"
GRID_GOAL_TOLERANCE = 0.2  # m: "reached the goal" for the time-to-goal column


def controller_name(key: str, config: "CompareConfig") -> str:
    """The table's name of ``key``; SV-MPC says which value it has when the nominal one runs beside it."""
    if key == "sv-mpc" and "sv-mpc-nominal" in config.controllers:
        return "SV-MPC, robust value"
    return CONTROLLERS[key]


def parse_controllers(text: str) -> tuple[str, ...]:
    """Comma-separated controller keys, known and distinct, else ConfigError."""
    keys = tuple(part.strip() for part in str(text).split(","))
    unknown = [k for k in keys if k not in CONTROLLERS]
    if unknown or not keys:
        raise ConfigError(f"--controllers: unknown controller {unknown[0] if unknown else text!r:.40}; "
                          f"known: {', '.join(CONTROLLERS)}")
    if len(set(keys)) != len(keys):
        raise ConfigError(f"--controllers: duplicate controller in {text!r:.80}")
    return keys


@dataclass(frozen=True)
class CompareConfig:
    """Trials per level, MPC horizon, disturbance bounds and model, mismatch, controllers, alpha, seed, workers."""

    trials: int = 20
    horizon: int = 20
    levels: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5)
    mode: str = "worst-case"
    mismatch: float = 0.0
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    alpha: float = 5.0
    seed: int = 0
    workers: int = 2
    value_margin: float | None = None  # SV-MPC's V(x_h) >= margin; None: the scenario's own

    def __post_init__(self) -> None:
        if self.value_margin is not None:
            check_value_margin(self.value_margin)
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ConfigError(f"--trials must be in [1, {MAX_TRIALS}], got {self.trials}")
        if self.horizon < 2:
            raise ConfigError(f"--horizon must be >= 2, got {self.horizon}")
        check_disturbance_levels(tuple(self.levels), "--disturbance")
        if self.mode not in DISTURBANCE_MODES:
            raise ConfigError(f"--mode must be one of {', '.join(DISTURBANCE_MODES)}, got {self.mode!r}")
        check_mismatch(self.mismatch)
        parse_controllers(",".join(self.controllers))
        if not (np.isfinite(self.alpha) and self.alpha > 0.0):
            raise ConfigError(f"--alpha must be a finite number > 0, got {self.alpha}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")

    def to_dict(self) -> dict[str, Any]:
        margin = {} if self.value_margin is None else {"value_margin": self.value_margin}
        return {"trials": self.trials, "horizon": self.horizon, "disturbance_bounds": list(self.levels),
                "mode": self.mode, "mismatch": self.mismatch, "controllers": list(self.controllers),
                "alpha": self.alpha, "seed": self.seed, "workers": self.workers, **margin}


class Bench(Protocol):
    """One system of the comparison, built once per worker."""

    steps: int
    time_step: float
    goal_tolerance: float
    value_margin: float  # SV-MPC's terminal margin: V(x_h) >= value_margin
    control_lower: np.ndarray
    control_upper: np.ndarray
    config: "CompareConfig"

    def controller(self, key: str) -> Controller: ...

    def plant(self, level_index: int, trial: int) -> Plant: ...

    def goal_distance(self, state: np.ndarray) -> float: ...

    def running_cost(self, state: np.ndarray, control: np.ndarray) -> float: ...


def make_filter(key: str, nominal: Controller, value_function: Any, model: FilterModel, level: float,
                alpha: float) -> Controller:
    """The filter of ``key`` (lr-filter*, cbf-filter*) around ``nominal``."""
    if key.startswith("lr-filter"):
        return LeastRestrictiveFilter(nominal, value_function, model, level)
    return CbfQpFilter(nominal, value_function, model, level, alpha)


@dataclass(frozen=True)
class CompareOutcome:
    """One rollout of one controller at one disturbance bound."""

    trial: int
    controller: str
    level: float
    failed: bool
    min_margin: float
    cost: float
    time_to_goal: float | None
    interventions: int
    safe_policy_steps: int
    fallbacks: int
    smoothness: float
    solve_times: np.ndarray
    # the plant's referee (l along the continuous path between samples; None: not refereed)
    referee_min_margin: float | None = None
    referee_failure_step: int | None = None

    def summary(self) -> dict[str, Any]:
        return {"trial": self.trial, "controller": self.controller, "disturbance_bound": self.level,
                "success": not self.failed, "min_margin": self.min_margin, "cost": self.cost,
                "referee_min_margin": self.referee_min_margin, "referee_failure_step": self.referee_failure_step,
                "time_to_goal": self.time_to_goal, "interventions": self.interventions,
                "safe_policy_steps": self.safe_policy_steps, "fallbacks": self.fallbacks,
                "smoothness": self.smoothness}


def control_smoothness(controls: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Mean over steps and controls of |u_k - u_{k-1}| / (upper - lower): 0 = constant, 1 = full-range jumps."""
    if len(controls) < 2:
        return 0.0
    return float(np.mean(np.abs(np.diff(controls, axis=0)) / (np.asarray(upper) - np.asarray(lower))))


def outcome_of(result: RolloutResult, trial: int, key: str, level: float, bench: Bench) -> CompareOutcome:
    """The metrics of one rollout."""
    reached = next((k for k, x in enumerate(result.states) if bench.goal_distance(x) <= bench.goal_tolerance), None)
    records = result.records
    return CompareOutcome(
        trial=trial, controller=key, level=level, failed=result.failed, min_margin=result.min_margin,
        cost=result.cost, time_to_goal=None if reached is None else reached * bench.time_step,
        interventions=sum(1 for r in records if getattr(r, "intervened", False)),
        safe_policy_steps=sum(1 for r in records if getattr(r, "safe_policy", False)),
        fallbacks=result.fallback_count,
        smoothness=control_smoothness(result.controls, bench.control_lower, bench.control_upper),
        solve_times=np.array([r.solve_time for r in records]),
        referee_min_margin=result.referee_min_margin, referee_failure_step=result.referee_failure_step)


# ---------------------------------------------------------------- grid systems
class GridBench:
    """A grid scenario: its value (robust if the scenario has a [disturbance] table), MPCs and filters;
    ``nominal_value`` (the value solved without the disturbance) serves ``sv-mpc-nominal``."""

    def __init__(self, source: ScenarioSource, value_function: Any, config: CompareConfig,
                 nominal_value: Any = None):
        scenario = source.scenario
        if "sv-mpc-nominal" in config.controllers and nominal_value is None:
            raise ConfigError("--controllers: sv-mpc-nominal needs the nominal value of a scenario with a "
                              "[disturbance] table (svmpc compare --robust)")
        self.nominal_value = nominal_value
        if config.value_margin is not None:
            scenario = dataclasses.replace(scenario, mpc=dataclasses.replace(scenario.mpc,
                                                                             value_margin=config.value_margin))
        self.scenario, self.value_function, self.config = scenario, value_function, config
        self.value_margin = float(scenario.mpc.value_margin)
        if any(b > 0.0 for b in config.levels) and not scenario.robust:
            raise ConfigError(f"scenario '{scenario.name}' has no [disturbance] table: it defines the unit of "
                              f"--disturbance, so only --disturbance 0 can run")
        self.steps, self.time_step = scenario.task.steps, scenario.task.time_step
        self.goal_tolerance = GRID_GOAL_TOLERANCE
        self.model = system_filter_model(scenario)
        self.control_lower, self.control_upper = self.model.control_lower, self.model.control_upper
        self.level = max(scenario.mpc.value_margin, certified_level(value_function) or 0.0)
        self._cost = goal_distance_cost(scenario)
        self._controllers: dict[str, Controller] = {}

    def controller(self, key: str) -> Controller:
        if key not in self._controllers:
            self._controllers[key] = self._build(key)
        return self._controllers[key]

    def _build(self, key: str) -> Controller:
        scenario, horizon, vf = self.scenario, self.config.horizon, self.value_function
        if key in ("sv-mpc", "baseline"):
            return build_controller(scenario, Method(key == "sv-mpc", horizon), vf)
        if key == "sv-mpc-nominal":
            return build_controller(scenario, Method(True, horizon), self.nominal_value)
        builder = SystemProblemBuilder(scenario, path_rows=not key.endswith("-task"))
        nominal = build_controller(scenario, Method(False, horizon), vf, builder=builder)
        return make_filter(key, nominal, vf, self.model, self.level, self.config.alpha)

    def plant(self, level_index: int, trial: int) -> Plant:
        scenario, config = self.scenario, self.config
        draw = None
        if scenario.robust:
            draw = DisturbanceDraw(scenario.disturbance.scaled(config.levels[level_index]), config.mode,
                                   (config.seed, trial, level_index))
        plant = scenario_plant(scenario, draw=draw, adversary=self.value_function)
        return weakened_actuators(plant, self.control_lower, self.control_upper, config.mismatch)

    def goal_distance(self, state: np.ndarray) -> float:
        gx, gy = self.scenario.task.goal
        a0, a1 = self.scenario.system.position_axes
        return float(np.hypot(state[a0] - gx, state[a1] - gy))

    def running_cost(self, x: np.ndarray, u: np.ndarray) -> float:
        return self._cost(x, u)


@dataclass(frozen=True)
class GridCompareSpec:
    """Rebuilds a :class:`GridBench` in a worker: the scenario source, the value artifacts' bytes, the config."""

    source: ScenarioSource
    value: StagedFile
    config: CompareConfig
    nominal: StagedFile | None = None  # the nominal value (sv-mpc-nominal)

    def build(self) -> GridBench:
        with self.value.local_copy() as path:
            value = self.source.load_value(path)
        nominal = None
        if self.nominal is not None:
            with self.nominal.local_copy() as path:
                nominal = load_value(path, self.source.scenario.nominal())
        return GridBench(self.source, value, self.config, nominal)


# ---------------------------------------------------------------- worker side
def run_compare_job(bench: Bench, job: tuple[int, str, int, np.ndarray]) -> CompareOutcome:
    """One rollout of controller ``key`` at disturbance level ``level_index`` (a pure function of the job)."""
    trial, key, level_index, initial_state = job
    result = run_closed_loop(bench.controller(key), bench.plant(level_index, trial), initial_state, bench.steps,
                             running_cost=bench.running_cost, stop_on_failure=True)
    return outcome_of(result, trial, key, bench.config.levels[level_index], bench)


def check_compare_outcome(trial: int, controller: str, outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not of ``trial`` and ``controller`` (``--resume``)."""
    expect_type(outcome, CompareOutcome)
    expect_equal("trial", outcome.trial, trial)
    expect_equal("controller", outcome.controller, controller)
    expect_vector("solve_times", outcome.solve_times, kind="f")


def check_compare_job(job: tuple[int, str, int, np.ndarray], outcome: Any) -> None:
    """:func:`check_compare_outcome` for a job of :func:`run_compare_job`."""
    check_compare_outcome(job[0], job[1], outcome)


def run_comparison(spec: Any, bench: Bench, initial_states: np.ndarray, config: CompareConfig,
                   rebuildable: bool = True, progress: bool = True,
                   log: Callable[[str], None] = print, executor: Executor | None = None,
                   record: RecordSettings | None = None, identity: dict[str, Any] | None = None,
                   ) -> tuple[list[CompareOutcome], float]:
    """Every controller at every bound from the same states; the outcomes (sorted) and the wall time.

    ``spec.build()`` makes the bench in a worker; ``executor`` runs the rollouts (default: a local
    pool of ``config.workers``; this process when the bench cannot be rebuilt); ``record`` keeps the
    finished rollouts (``--resume`` skips them), fingerprinted by ``identity`` (what the bench is
    built from: scenario, value) and the config.
    """
    jobs = [(trial, key, i, initial_states[trial]) for i in range(len(config.levels))
            for key in config.controllers for trial in range(len(initial_states))]
    settings = {k: v for k, v in config.to_dict().items() if k != "workers"}
    batch = JobBatch(run_compare_job, spec, "rollouts", local_context=bench, check=check_compare_job)
    run = run_batch(batch, jobs, executor=executor, workers=config.workers, in_process=not rebuildable,
                    record=record, description={"study": "compare", **(identity or {}), "config": settings},
                    progress=progress, log=log)
    order = {key: i for i, key in enumerate(config.controllers)}
    outcomes = sorted(run.results, key=lambda o: (o.level, order[o.controller], o.trial))
    log(f"{len(jobs)} rollouts of {bench.steps} steps in {run.wall:.1f} s on {run.where}")
    return outcomes, run.wall


@dataclass(frozen=True)
class ComparisonSetup:
    """One system ready for the comparison and the sweep, whatever its kind.

    ``spec`` rebuilds the bench in a worker (a frozen dataclass with a ``config`` field and ``build()``),
    ``bench`` is that bench here, ``initial_states`` the seeded states every controller starts from,
    ``identity`` what a job record is fingerprinted by (scenario, value), ``facts`` the kind's entries of
    results.json (units, plant, definitions)."""

    scenario: dict[str, Any]
    spec: Any
    bench: Bench
    initial_states: np.ndarray
    identity: dict[str, Any]
    facts: dict[str, Any] = field(default_factory=dict)
    rebuildable: bool = True
    source: str = "<memory>"  # the scenario file


def grid_comparison_setup(source: ScenarioSource, value_path: str, config: CompareConfig,
                          nominal_path: str | None = None) -> ComparisonSetup:
    """A grid scenario with its value artifact (initial states seeded with ``config.seed``) and, for
    ``sv-mpc-nominal``, the nominal value's artifact."""
    scenario = source.scenario
    nominal = None if nominal_path is None else load_value(nominal_path, scenario.nominal())
    bench = GridBench(source, source.load_value(value_path), config, nominal)
    initial_states = draw_initial_states(scenario, bench.value_function, config.trials, config.seed)
    spec = GridCompareSpec(source, StagedFile.read(value_path), config,
                           None if nominal_path is None else StagedFile.read(nominal_path))
    identity = {"scenario": scenario.to_dict(), "value_sha256": spec.value.sha256}
    if spec.nominal is not None:
        identity["nominal_value_sha256"] = spec.nominal.sha256
    unit = scenario.disturbance_description() if scenario.robust else None
    facts = dict(
        disturbance_unit=unit, unit_text=", ".join(f"|d_{k}| <= {v:g}" for k, v in (unit or {}).items()),
        plant=bench.plant(0, 0).description + "; disturbance held over each control period",
        mismatch_text=f"plant actuators saturate at {1 - 0.1 * config.mismatch:g} x the model's control box",
        value=_value_record(bench.value_function),
        **({} if nominal is None else {"nominal_value": _value_record(nominal)}),
        level=bench.level, initial_states_from=initial_set_description(bench.value_function),
        cost_definition="sum over executed steps of dt * ||position - goal|| (m*s)",
        goal_tolerance=bench.goal_tolerance)
    return ComparisonSetup(scenario.to_dict(), spec, bench, initial_states, identity, facts,
                           source.rebuildable, scenario.source)


def _value_record(vf: Any) -> dict[str, Any]:
    """What results.json says of a value: its safety hash, certified level and disturbance bounds."""
    return {"safety_hash": vf.metadata.get("safety_hash"), "certified_level": certified_level(vf),
            "disturbance": (vf.metadata.get("solver") or {}).get("disturbance")}


def run_setup_comparison(setup: ComparisonSetup, config: CompareConfig, progress: bool = True,
                         log: Callable[[str], None] = print, executor: Executor | None = None,
                         record: RecordSettings | None = None) -> dict[str, Any]:
    """The comparison of any kind's system; the results as JSON-compatible data (``executor``, ``record``:
    see :func:`run_comparison`)."""
    outcomes, wall = run_comparison(setup.spec, setup.bench, setup.initial_states, config, setup.rebuildable,
                                    progress, log, executor, record, setup.identity)
    return comparison_results(setup.scenario, config, outcomes, wall, setup.initial_states, **setup.facts)


def run_grid_comparison(source: ScenarioSource, value_path: str, config: CompareConfig, progress: bool = True,
                        log: Callable[[str], None] = print, executor: Executor | None = None,
                        record: RecordSettings | None = None, nominal_path: str | None = None) -> dict[str, Any]:
    """The comparison on a grid scenario (:func:`run_setup_comparison`); ``nominal_path``: the nominal
    value's artifact, for ``sv-mpc-nominal``."""
    return run_setup_comparison(grid_comparison_setup(source, value_path, config, nominal_path), config,
                                progress, log, executor, record)


# ---------------------------------------------------------------- results
def comparison_results(scenario: dict[str, Any], config: CompareConfig, outcomes: list[CompareOutcome],
                       wall: float, initial_states: np.ndarray, **facts: Any) -> dict[str, Any]:
    """results.json's content: config, facts about the system, the table and every trial."""
    return {"study": "compare", "scenario": scenario, "config": config.to_dict(), **facts, "wall_time_s": wall,
            "controller_names": {k: controller_name(k, config) for k in config.controllers},
            "table": comparison_table(outcomes, config), "initial_states": np.asarray(initial_states).tolist(),
            "trials": [o.summary() for o in outcomes]}


def comparison_table(outcomes: list[CompareOutcome], config: CompareConfig) -> list[dict[str, Any]]:
    """One row per disturbance bound and controller."""
    rows = []
    for level in config.levels:
        reference = sorted((o for o in outcomes if o.controller == REFERENCE and o.level == level),
                           key=lambda o: o.trial)
        for key in config.controllers:
            rollouts = sorted((o for o in outcomes if o.controller == key and o.level == level), key=lambda o: o.trial)
            failed = [o.failed for o in rollouts]
            successful = [o.cost for o in rollouts if not o.failed]
            times = [o.time_to_goal for o in rollouts if o.time_to_goal is not None]
            solve = np.concatenate([o.solve_times for o in rollouts]) if rollouts else np.zeros(0)
            referee_failures, referee_clearance = referee_verdict(rollouts)
            row: dict[str, Any] = {
                "disturbance_bound": level, "controller": key, "name": controller_name(key, config), "trials": len(rollouts),
                "failures": int(sum(failed)), "success_rate": success_rate(failed),
                "referee_failures": referee_failures, "referee_min_clearance": referee_clearance,
                "mean_cost_successful": float(np.mean(successful)) if successful else None,
                "reached_goal": len(times), "mean_time_to_goal": float(np.mean(times)) if times else None,
                "interventions_per_rollout": float(np.mean([o.interventions for o in rollouts])),
                "safe_policy_steps": int(sum(o.safe_policy_steps for o in rollouts)),
                "fallback_steps": int(sum(o.fallbacks for o in rollouts)),
                "smoothness": float(np.mean([o.smoothness for o in rollouts])), "solve_ms": percentiles_ms(solve),
                "paired_vs_svmpc": None}
            if reference and key != REFERENCE:
                row["paired_vs_svmpc"] = _paired(rollouts, reference)
            rows.append(row)
    return rows


def _paired(rollouts: list[CompareOutcome], reference: list[CompareOutcome]) -> dict[str, Any] | None:
    share, count = higher_cost_share([o.cost for o in rollouts], [o.failed for o in rollouts],
                                     [o.cost for o in reference], [o.failed for o in reference])
    if count == 0:
        return None
    diff = [a.cost - b.cost for a, b in zip(rollouts, reference) if not a.failed and not b.failed]
    return {"pairs": count, "higher_cost_share": share, "mean_cost_difference": float(np.mean(diff))}


def comparison_markdown(results: dict[str, Any]) -> str:
    """The table as Markdown: one row per bound and controller."""
    config = results["config"]
    lines = [f"Disturbance {config['mode']}, bound B x ({results.get('unit_text') or 'no unit'}); mismatch "
             f"K = {config['mismatch']:g} ({results.get('mismatch_text')}); {config['trials']} trials per bound, "
             f"horizon {config['horizon']}, filter level {results['level']:g}, CBF alpha {config['alpha']:g}, "
             f"seed {config['seed']}; initial states from {results['initial_states_from']}.", "",
             "| B | controller | success | referee: collisions / min clearance | mean cost | paired vs SV-MPC: mean "
             "diff (higher, n) | time to goal s (reached) | interventions / rollout | fallback steps | smoothness | "
             "solve ms median / p99 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in results["table"]:
        cost = "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.3f}"
        paired = row["paired_vs_svmpc"]
        pair_text = "-" if paired is None else (f"{paired['mean_cost_difference']:+.3f} "
                                                 f"({100 * paired['higher_cost_share']:.0f}%, {paired['pairs']})")
        ttg = "-" if row["mean_time_to_goal"] is None else f"{row['mean_time_to_goal']:.2f}"
        referee = referee_cell(row.get("referee_failures"), row.get("referee_min_clearance"))
        lines.append(
            f"| {row['disturbance_bound']:g} | {row['name']} | {100 * row['success_rate']:.0f}% | {referee} | {cost} | "
            f"{pair_text} | {ttg} ({row['reached_goal']}/{row['trials']}) | {row['interventions_per_rollout']:.1f} | "
            f"{row['fallback_steps']} | {row['smoothness']:.4f} | {row['solve_ms']['median']:.2f} / "
            f"{row['solve_ms']['p99']:.2f} |")
    return "\n".join(lines) + "\n"
