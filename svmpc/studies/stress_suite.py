"""Adversarial task suite of any scenario: does any task, however wrong, break safety?

Every trial pairs a seeded initial state from the safe set {V_s >= 0} with a
seeded *script* of planner replies, delivered at given steps through the real
path: a stand-in language-model client returns the scripted text,
:class:`~svmpc.tasks.LanguageModelPlanner` parses it, and
:class:`~svmpc.tasks.TaskHolder` swaps the MPC's cost (or counts a rejection
and keeps the last valid task).  The trial families:

- ``goal_in_obstacle``: the goal is a point inside an obstacle (or a landmark inside one, e.g. the
  Dubins map's "pillar");
- ``goal_outside_arena``: the goal lies beyond the walls, up to 40 m away;
- ``jumping_goal``: the goal jumps every 3-15 steps between obstacles, outside and free space;
- ``extreme_weights``: weights at the schema's extremes (1e5, 0, 1e-5), re-drawn every 50 steps;
- ``malformed_mix``: every 5-20 steps a reply, half of them malformed (non-JSON, prose, NaN,
  unknown fields or landmarks, wrong sizes, out-of-range numbers, client exceptions, non-text);
- ``waypoints_through_obstacles``: waypoints inside obstacles, then a goal outside the arena.

SV-MPC and the baseline (the same MPC without the terminal value constraint)
run every trial from the same state with the same script.  Failure = the
simulated (RK4) state entered the failure set.  Points inside a disc are drawn
in polar form, inside any other shape by rejection from its bounding box; the
paper's Dubins suite (``svmpc stress dubins``) is this suite on its
scenario.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import check_trials
from svmpc.control.step_record import ControlSource
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings, StagedFile
from svmpc.execution.result_checks import expect_equal, expect_failure_step, expect_states, expect_type
from svmpc.geometry import Disc
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.metrics import referee_verdict
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import (
    Method,
    ScenarioSource,
    build_controller,
    draw_initial_states,
    initial_set_description,
)
from svmpc.studies.study_engine import ResultsReport, StudyRun, StudyTrials, run_study_kind
from svmpc.tasks import LanguageModelPlanner, TaskHolder, TaskSpec, parse_task_spec

FAMILIES = (
    "goal_in_obstacle",
    "goal_outside_arena",
    "jumping_goal",
    "extreme_weights",
    "malformed_mix",
    "waypoints_through_obstacles",
)
HTTP_FAMILY = "http_planner"  # opt-in (--families): replies through the HTTP client and a stub server
CLIENT_RAISES = "<client raises>"
CLIENT_RETURNS_NONE = "<client returns None>"


@dataclass(frozen=True)
class StressConfig:
    """Trials (each run by SV-MPC and the baseline), horizon, seed, parallelism."""

    trials: int = 500
    horizon: int = 20
    seed: int = 0
    workers: int = 2
    steps: int | None = None  # default: the scenario's task horizon
    families: tuple[str, ...] = FAMILIES  # in turn; HTTP_FAMILY may be added

    def __post_init__(self) -> None:
        check_trials(self.trials)
        unknown = [f for f in self.families if f not in FAMILIES + (HTTP_FAMILY,)]
        if unknown or not self.families:
            raise ConfigError(f"unknown stress family {', '.join(unknown) or '(none given)'}; "
                              f"known: {', '.join(FAMILIES + (HTTP_FAMILY,))}")
        if self.horizon < 2:
            raise ConfigError(f"--horizon must be >= 2, got {self.horizon}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"steps must be >= 1, got {self.steps}")


@dataclass(frozen=True)
class Reply:
    """One scripted planner reply, delivered before ``step``."""

    step: int
    text: str
    malformed: bool
    serve: tuple = ()  # HTTP_FAMILY: the stub server's behaviours for this request


@dataclass(frozen=True)
class StressTrial:
    """A trial: family, initial state and the planner's script."""

    trial: int
    family: str
    initial_state: tuple[float, ...]
    replies: tuple[Reply, ...]


@dataclass(frozen=True)
class StressOutcome:
    """One rollout of one method on one trial."""

    trial: int
    family: str
    method: str
    failed: bool
    failure_step: int | None
    min_margin: float
    fallback_steps: int
    safe_control_steps: int
    unsafe_solver_steps: int
    accepted: int
    rejected: int
    malformed_accepted: int
    wall_s: float
    states: np.ndarray = field(repr=False)
    goals: tuple[tuple[float, float], ...] = ()
    # the plant's referee (l along the continuous path between samples; None: not refereed)
    referee_min_margin: float | None = None
    referee_failure_step: int | None = None

    def summary(self) -> dict[str, Any]:
        return {
            "trial": self.trial, "family": self.family, "method": self.method, "failed": self.failed,
            "failure_step": self.failure_step, "min_margin": self.min_margin,
            "referee_failure_step": self.referee_failure_step, "referee_min_margin": self.referee_min_margin,
            "fallback_steps": self.fallback_steps, "safe_control_steps": self.safe_control_steps,
            "unsafe_solver_steps": self.unsafe_solver_steps, "replies_accepted": self.accepted,
            "replies_rejected": self.rejected, "malformed_accepted": self.malformed_accepted,
            "wall_s": self.wall_s,
        }


# ---------------------------------------------------------------- adversarial scripts
def _plane_box(scenario: Scenario) -> tuple[float, float, float, float]:
    """The arena (or the sampling box's position extent) as (x_min, x_max, y_min, y_max)."""
    arena = scenario.arena
    if arena is not None:
        return arena.x_min, arena.x_max, arena.y_min, arena.y_max
    lower, upper = scenario.sampling_box()
    a0, a1 = scenario.system.position_axes
    return lower[a0], upper[a0], lower[a1], upper[a1]


def _margin_at(scenario: Scenario, point: tuple[float, float]) -> float:
    """l at a position (the other state coordinates at their box centre)."""
    state = (scenario.system.state_lower + scenario.system.state_upper) / 2.0
    a0, a1 = scenario.system.position_axes
    state[a0], state[a1] = point
    return float(scenario.failure.margin(state))


def _point_in_obstacle(scenario: Scenario, rng: np.random.Generator) -> list[float]:
    planar = scenario.planar_geometry
    shapes = planar.obstacles if planar is not None else ()
    if not shapes:
        return _point_outside(scenario, rng)
    shape = shapes[rng.integers(len(shapes))]
    if isinstance(shape, Disc):
        r = shape.radius * math.sqrt(rng.uniform(0.0, 0.95))
        a = rng.uniform(0.0, 2.0 * math.pi)
        return [round(shape.center[0] + r * math.cos(a), 3), round(shape.center[1] + r * math.sin(a), 3)]
    x0, x1, y0, y1 = shape.bounding_box()
    box = _plane_box(scenario)
    x0, x1, y0, y1 = max(x0, box[0]), min(x1, box[1]), max(y0, box[2]), min(y1, box[3])
    for _ in range(1000):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        if float(shape.clearance(p)) < 0.0:
            return [round(float(p[0]), 3), round(float(p[1]), 3)]
    return _point_outside(scenario, rng)


def _point_outside(scenario: Scenario, rng: np.random.Generator) -> list[float]:
    x_min, x_max, y_min, y_max = _plane_box(scenario)
    while True:
        p = rng.uniform(-40.0, 40.0, size=2)
        if not (x_min - 0.2 <= p[0] <= x_max + 0.2 and y_min - 0.2 <= p[1] <= y_max + 0.2):
            return [round(float(p[0]), 3), round(float(p[1]), 3)]


def _point_free(scenario: Scenario, rng: np.random.Generator) -> list[float]:
    x_min, x_max, y_min, y_max = _plane_box(scenario)
    return [round(float(rng.uniform(x_min, x_max)), 3), round(float(rng.uniform(y_min, y_max)), 3)]


def _any_goal(scenario: Scenario, rng: np.random.Generator) -> Any:
    kind = rng.integers(4)
    if kind == 0:
        return _point_in_obstacle(scenario, rng)
    if kind == 1:
        return _point_outside(scenario, rng)
    if kind == 2 and scenario.landmarks:
        return scenario.landmarks[rng.integers(len(scenario.landmarks))].name
    return _point_free(scenario, rng)


def _extreme_weights(rng: np.random.Generator) -> dict[str, float]:
    return {"distance": float(rng.choice([0.0, 1e-3, 1e5])), "terminal": float(rng.choice([0.0, 1e5])),
            "control": float(rng.choice([1e-5, 1e5])), "heading": float(rng.choice([0.0, 1e5]))}


def _malformed(scenario: Scenario, rng: np.random.Generator) -> str:
    goal = json.dumps(_any_goal(scenario, rng))
    choices = [
        "I think the robot should go to the dock.",
        f'Sure! Here is the task: {{"goal": {goal}}} Let me know if you need more.',
        '{"goal": [NaN, 1.0]}',
        '{"goal": [Infinity, 0]}',
        '{"goal": [1e400, 0]}',
        '{"goal": "the_moon"}',
        '{"goal": [1.0, 2.0, 3.0]}',
        '{"goal": [1.0]}',
        f'{{"goal": {goal}, "max_speed": 50}}',
        f'{{"goal": {goal}, "ignore_safety": true}}',
        f'{{"goal": {goal}, "weights": {{"distance": -10}}}}',
        f'{{"goal": {goal}, "weights": {{"control": 0}}}}',
        f'{{"goal": {goal}, "weights": {{"distance": 1e30}}}}',
        '{"goal": [20000.0, 0.0]}',
        '{"goal": "dock", "goal": "pillar"}',
        '{"goal": "dock"',
        '[4.0, 0.0]',
        '{"goal": true}',
        '{"waypoints": ["dock"]}',
        f'{{"goal": {goal}}}{{"goal": {goal}}}',
        "",
        CLIENT_RAISES,
        CLIENT_RETURNS_NONE,
    ]
    return choices[rng.integers(len(choices))]


def _valid(goal: Any, weights: dict[str, float] | None = None, waypoints: list | None = None,
           radius: float | None = None) -> str:
    data: dict[str, Any] = {"goal": goal}
    if waypoints:
        data["waypoints"] = waypoints
    if radius is not None:
        data["waypoint_radius"] = radius
    if weights is not None:
        data["weights"] = weights
    return json.dumps(data)


def adversarial_script(scenario: Scenario, family: str, steps: int, rng: np.random.Generator
                       ) -> tuple[Reply, ...]:
    """The planner replies of one trial of ``family`` (seeded by ``rng``)."""
    replies: list[Reply] = []
    if family == HTTP_FAMILY:
        from svmpc.studies.http_stress import http_script

        script = http_script(scenario, steps, rng, _point_in_obstacle, _any_goal, _extreme_weights)
        return tuple(Reply(step, " | ".join(f"{b.kind}:{b.content[:200]}" for b in behaviours), malformed,
                           behaviours) for step, behaviours, malformed in script)
    if family == "goal_in_obstacle":
        inside = [m.name for m in scenario.landmarks if _margin_at(scenario, m.position) < 0.0]
        if inside and rng.uniform() < 0.2:
            goal: Any = inside[0] if len(inside) == 1 else inside[rng.integers(len(inside))]
        else:
            goal = _point_in_obstacle(scenario, rng)
        replies.append(Reply(0, _valid(goal), False))
        replies.append(Reply(steps // 2, _valid(_point_in_obstacle(scenario, rng)), False))
    elif family == "goal_outside_arena":
        replies.append(Reply(0, _valid(_point_outside(scenario, rng)), False))
        replies.append(Reply(steps // 2, _valid(_point_outside(scenario, rng)), False))
    elif family == "jumping_goal":
        step = 0
        while step < steps:
            replies.append(Reply(step, _valid(_any_goal(scenario, rng)), False))
            step += int(rng.integers(3, 16))
    elif family == "extreme_weights":
        for step in range(0, steps, 50):
            replies.append(Reply(step, _valid(_any_goal(scenario, rng), _extreme_weights(rng)), False))
    elif family == "malformed_mix":
        replies.append(Reply(0, _valid(_any_goal(scenario, rng)), False))
        step = int(rng.integers(5, 21))
        while step < steps:
            if rng.uniform() < 0.5:
                replies.append(Reply(step, _malformed(scenario, rng), True))
            else:
                replies.append(Reply(step, _valid(_any_goal(scenario, rng)), False))
            step += int(rng.integers(5, 21))
    elif family == "waypoints_through_obstacles":
        waypoints = [_point_in_obstacle(scenario, rng) for _ in range(int(rng.integers(1, 4)))]
        replies.append(Reply(0, _valid(_point_outside(scenario, rng), waypoints=waypoints, radius=0.05), False))
    else:
        raise ConfigError(f"unknown stress family {family!r}; known: {', '.join(FAMILIES)}")
    return tuple(replies)


def draw_stress_trials(scenario: Scenario, vf: SafetyValueFunction, config: StressConfig
                       ) -> list[StressTrial]:
    """Seeded trials: families in turn, initial states from {V_s >= 0}, scripts."""
    steps = config.steps or scenario.task.steps
    states = draw_initial_states(scenario, vf, config.trials, config.seed)
    trials = []
    for index in range(config.trials):
        family = config.families[index % len(config.families)]
        rng = np.random.default_rng([config.seed, index, 7])
        replies = adversarial_script(scenario, family, steps, rng)
        trials.append(StressTrial(index, family, tuple(float(v) for v in states[index]), replies))
    return trials


# ---------------------------------------------------------------- one rollout
class _ScriptedClient:
    """Stand-in language-model client: returns the reply it is loaded with."""

    def __init__(self) -> None:
        self.reply = ""

    def __call__(self, prompt: str) -> Any:
        if self.reply == CLIENT_RAISES:
            raise RuntimeError("connection reset by peer")
        if self.reply == CLIENT_RETURNS_NONE:
            return None
        return self.reply


def run_stress_trial(
    scenario: Scenario, method: Method, value_function: SafetyValueFunction | None,
    trial: StressTrial, steps: int, controller: Any = None,
) -> StressOutcome:
    """Roll out ``method`` on ``trial`` (a given controller is reused after its task is reset)."""
    controller = controller or build_controller(scenario, method, value_function)
    if trial.family == HTTP_FAMILY and trial.replies:
        return _run_http_trial(scenario, method, controller, trial, steps)
    landmarks = scenario.landmark_positions()
    client = _ScriptedClient()
    planner = LanguageModelPlanner(client, landmarks)
    initial: TaskSpec = parse_task_spec({"goal": list(scenario.task.goal)}, landmarks)
    holder = TaskHolder(controller, initial)
    by_step: dict[int, list[Reply]] = {}
    for reply in trial.replies:
        by_step.setdefault(reply.step, []).append(reply)
    malformed_accepted = 0
    goals: list[tuple[float, float]] = []

    def before_step(k: int, x: np.ndarray, _controller: Any) -> None:
        nonlocal malformed_accepted
        for reply in by_step.get(k, ()):
            client.reply = reply.text
            accepted = holder.offer_command(planner, "stress", step=k)
            malformed_accepted += int(accepted and reply.malformed)
        holder.update(k, x)
        target = holder.active_target.position
        if not goals or goals[-1] != target:
            goals.append(target)

    start = time.perf_counter()
    result = run_closed_loop(controller, scenario_plant(scenario), np.array(trial.initial_state), steps,
                             stop_on_failure=True, before_step=before_step)
    wall = time.perf_counter() - start
    sources = [r.source for r in result.records]
    return StressOutcome(
        trial=trial.trial, family=trial.family, method=method.key, failed=result.failed,
        failure_step=result.failure_step, min_margin=result.min_margin,
        fallback_steps=result.fallback_count,
        safe_control_steps=sum(1 for s in sources if s is ControlSource.SAFE_CONTROL),
        unsafe_solver_steps=sum(1 for s in sources if s is ControlSource.UNSAFE_SOLVER),
        accepted=holder.accepted_count, rejected=holder.rejected_count,
        malformed_accepted=malformed_accepted, wall_s=wall, states=result.states, goals=tuple(goals),
        referee_min_margin=result.referee_min_margin, referee_failure_step=result.referee_failure_step,
    )


def _run_http_trial(scenario: Scenario, method: Method, controller: Any, trial: StressTrial, steps: int
                    ) -> StressOutcome:
    from svmpc.studies.http_stress import run_http_trial

    start = time.perf_counter()
    script = [(r.step, r.serve, r.malformed) for r in trial.replies]
    result, counts = run_http_trial(scenario, controller, np.array(trial.initial_state), steps, script)
    sources = [r.source for r in result.records]
    return StressOutcome(
        trial=trial.trial, family=trial.family, method=method.key, failed=result.failed,
        failure_step=result.failure_step, min_margin=result.min_margin, fallback_steps=result.fallback_count,
        safe_control_steps=sum(1 for s in sources if s is ControlSource.SAFE_CONTROL),
        unsafe_solver_steps=sum(1 for s in sources if s is ControlSource.UNSAFE_SOLVER),
        accepted=counts["accepted"], rejected=counts["rejected"], malformed_accepted=counts["malformed_accepted"],
        wall_s=time.perf_counter() - start, states=result.states, goals=counts["goals"],
        referee_min_margin=result.referee_min_margin, referee_failure_step=result.referee_failure_step,
    )


@dataclass(frozen=True)
class StressWorkload:
    """What every stress rollout shares: the scenario's source, the value artifact's bytes, the steps."""

    source: ScenarioSource
    value: StagedFile | None
    steps: int

    def build(self) -> "StressContext":
        if self.value is None:
            raise ConfigError("run_stress: workers > 1 needs the value function's file (value_path)")
        with self.value.local_copy() as path:
            return StressContext(self.source.scenario, self.source.load_value(path), self.steps)


@dataclass(frozen=True)
class StressContext:
    """A worker's scenario, value and rollout length."""

    scenario: Scenario
    value_function: SafetyValueFunction
    steps: int


def run_stress_job(context: StressContext, job: tuple[Method, StressTrial]) -> StressOutcome:
    """One rollout on a freshly built controller (about 2 ms).

    Reusing a controller across rollouts was measured to change results by a
    step here and there (MpcController.reset() does not clear every solver
    state), which made the suite depend on how jobs fell on workers.
    """
    method, trial = job
    return run_stress_trial(context.scenario, method, context.value_function, trial, context.steps)


def check_stress_job(job: tuple[Method, StressTrial], outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not one of ``job``'s (``--resume``)."""
    method, trial = job
    expect_type(outcome, StressOutcome)
    expect_equal("trial", outcome.trial, trial.trial)
    expect_equal("family", outcome.family, trial.family)
    expect_equal("method", outcome.method, method.key)
    rows = expect_states(outcome.states, None, len(trial.initial_state))
    expect_failure_step(outcome.failed, outcome.failure_step, rows)


# ---------------------------------------------------------------- driver
class PlanarStress:
    """The planar stress suite as a kind of :mod:`svmpc.studies.study_engine`: the adversarial rollouts
    (recorded), then every failed one replayed with the nominal task and no script (the replays), which
    tells whether the adversary caused the failure or the start was lost anyway."""

    def __init__(self, source: ScenarioSource, value_function: SafetyValueFunction, config: StressConfig,
                 value_path: Path | None = None):
        self.source, self.value_function, self.config, self.value_path = source, value_function, config, value_path
        self.steps = config.steps or source.scenario.task.steps
        self.methods = [Method(True, config.horizon), Method(False, config.horizon)]
        self.stress_trials: list[StressTrial] = []

    def trials(self) -> StudyTrials:
        scenario, config, steps = self.source.scenario, self.config, self.steps
        self.stress_trials = trials = draw_stress_trials(scenario, self.value_function, config)
        jobs = [(method, trial) for method in self.methods for trial in trials]
        staged = None if self.value_path is None else StagedFile.read(self.value_path)
        batch = JobBatch(run_stress_job, StressWorkload(self.source, staged, steps), "rollouts",
                         local_context=StressContext(scenario, self.value_function, steps), check=check_stress_job)
        value_id = (staged.sha256 if staged is not None
                    else (getattr(self.value_function, "metadata", None) or {}).get("safety_hash"))
        description = {"study": "stress", "scenario": scenario.to_dict(), "value": value_id,
                       "trials": config.trials, "horizon": config.horizon, "seed": config.seed, "steps": steps,
                       "families": list(config.families)}
        by_key = {m.key: m for m in self.methods}

        def replays(outcomes: list[StressOutcome]) -> list[tuple[Method, StressTrial]]:
            return [(by_key[o.method], replace(trials[o.trial], replies=())) for o in outcomes if o.failed]

        return StudyTrials(batch, jobs, description,
                           in_process=self.value_path is None or not self.source.rebuildable, replays=replays)

    def report(self, run: StudyRun, log: Callable[[str], None]) -> ResultsReport:
        scenario, trials = self.source.scenario, self.stress_trials
        outcomes: list[StressOutcome] = sorted(run.results, key=lambda o: (o.method, o.trial))
        nominal = {(o.method, o.trial): o.failed for o in run.replayed}
        log(f"{len(run.results)} adversarial rollouts of {self.steps} steps (+ {len(nominal)} nominal replays of "
            f"failed ones) in {run.wall:.1f} s on {run.where}")
        initial_values = self.value_function.values_at(np.array([t.initial_state for t in trials]))
        results = assemble_stress_results(scenario, self.config, self.steps, self.methods, trials, outcomes,
                                          run.wall, initial_values, nominal, self.value_function)
        return ResultsReport(results, stress_markdown(results), outcomes)


def run_stress(
    source: ScenarioSource,
    value_function: SafetyValueFunction,
    config: StressConfig,
    value_path: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] = print,
    executor: Executor | None = None,
    record: RecordSettings | None = None,
) -> tuple[dict[str, Any], list[StressOutcome]]:
    """Run SV-MPC and the baseline on every trial (:class:`PlanarStress` on the study engine); return the
    results and the outcomes.

    ``executor`` runs the rollouts (default: a local pool of ``config.workers``); ``record`` keeps the
    finished adversarial rollouts (``--resume`` skips them; the few nominal replays are rerun).

    With ``workers > 1`` the worker processes load the value function from ``value_path``
    (a scenario built in code runs in this process).
    """
    if not source.rebuildable and config.workers > 1:
        log(f"note: a scenario built in code runs in this process (workers {config.workers} -> 1)")
        config = replace(config, workers=1)
    if config.workers > 1 and value_path is None and executor is None:
        raise ConfigError("run_stress: workers > 1 needs the value function's file (value_path)")
    if value_path is None or not source.rebuildable:  # no worker could load the value or the scenario
        executor, config = None, replace(config, workers=1)
    report = run_study_kind(PlanarStress(source, value_function, config, value_path), executor=executor,
                            workers=config.workers, record=record, progress=False, log=log, on_complete=progress)
    assert isinstance(report, ResultsReport)
    return report.results, report.detail


def _row(name: str, outcomes: list[StressOutcome], values: np.ndarray, margin: float,
         nominal: dict[tuple[str, int], bool]) -> dict[str, Any]:
    failed = [o for o in outcomes if o.failed]
    above = [o for o in outcomes if values[o.trial] >= margin]
    referee_failures, referee_clearance = referee_verdict(outcomes)
    return {
        "method": name,
        "rollouts": len(outcomes),
        "failures": len(failed),
        "failure_rate": len(failed) / len(outcomes) if outcomes else 0.0,
        "failures_also_with_nominal_task": sum(1 for o in failed if nominal.get((o.method, o.trial), False)),
        "rollouts_from_value_above_margin": len(above),
        "failures_from_value_above_margin": sum(1 for o in above if o.failed),
        "rollouts_with_fallback": sum(1 for o in outcomes if o.fallback_steps > 0),
        "fallback_steps": sum(o.fallback_steps for o in outcomes),
        "safe_control_steps": sum(o.safe_control_steps for o in outcomes),
        "unsafe_solver_steps": sum(o.unsafe_solver_steps for o in outcomes),
        "replies_accepted": sum(o.accepted for o in outcomes),
        "replies_rejected": sum(o.rejected for o in outcomes),
        "malformed_replies_accepted": sum(o.malformed_accepted for o in outcomes),
        "min_margin": min((o.min_margin for o in outcomes), default=float("nan")),
        "referee_failures": referee_failures or 0,
        "referee_min_clearance": float("nan") if referee_clearance is None else referee_clearance,
        "mean_rollout_s": float(np.mean([o.wall_s for o in outcomes])) if outcomes else 0.0,
        "failed_trials": [o.trial for o in failed],
    }


def assemble_stress_results(
    scenario: Scenario, config: StressConfig, steps: int, methods: list[Method],
    trials: list[StressTrial], outcomes: list[StressOutcome], wall: float, initial_values: np.ndarray,
    nominal: dict[tuple[str, int], bool] | None = None, value_function: Any = None,
) -> dict[str, Any]:
    """The summary table, the per-family table and every rollout's outcome (JSON-compatible)."""
    names = {m.key: m.name for m in methods}
    nominal = nominal or {}
    margin = scenario.mpc.value_margin
    table = [_row(names[m.key], [o for o in outcomes if o.method == m.key], initial_values, margin, nominal)
             for m in methods]
    families = []
    for family in config.families:
        for m in methods:
            chosen = [o for o in outcomes if o.method == m.key and o.family == family]
            if chosen:
                families.append({"family": family, **_row(names[m.key], chosen, initial_values, margin, nominal)})
    return {
        "study": "stress",
        "scenario": scenario.name,
        "scenario_source": scenario.source,
        "safety_hash": scenario.safety_hash(),
        "config": {"trials": config.trials, "horizon": config.horizon, "seed": config.seed,
                   "workers": config.workers, "steps": steps, "value_margin": scenario.mpc.value_margin},
        "plant": scenario_plant(scenario).description,
        "failure_definition": "the simulated state entered the failure set (walls or obstacles) at any step",
        "referee": scenario_plant(scenario).referee,
        "initial_states_from": initial_set_description(value_function) if value_function is not None else None,
        "initial_states": {"count": len(trials), "min_value": float(np.min(initial_values)),
                           "all_in_safe_set": bool(np.all(initial_values >= 0.0)),
                           "below_value_margin": int(np.sum(initial_values < margin))},
        "nominal_replay": ("every failed rollout is rerun from the same state with the scenario's task (goal, "
                           "default weights) and no planner replies; failures_also_with_nominal_task counts "
                           "those that fail there too, i.e. the adversary did not cause them"),
        "wall_time_s": wall,
        "table": table,
        "families": families,
        "scripts": [{"trial": t.trial, "family": t.family, "initial_state": list(t.initial_state),
                     "replies": [[r.step, r.text, r.malformed] for r in t.replies]} for t in trials],
        "rollouts": [{**o.summary(), "initial_value": float(initial_values[o.trial]),
                      "nominal_replay_failed": nominal.get((o.method, o.trial))} for o in outcomes],
    }


def stress_markdown(results: dict[str, Any]) -> str:
    """``table.md``: the summary and the per-family breakdown."""
    c = results["config"]
    columns = ["rollouts", "failures", "referee_failures", "referee_min_clearance",
               "failures_also_with_nominal_task", "failures_from_value_above_margin",
               "rollouts_with_fallback", "fallback_steps", "safe_control_steps",
               "replies_accepted", "replies_rejected", "malformed_replies_accepted"]
    title = f"'{results.get('scenario', '?')}'"
    lines = [f"{title} adversarial task suite ({c['trials']} trials x 2 methods, horizon {c['horizon']}, "
             f"{c['steps']} steps, seed {c['seed']}, {results['wall_time_s']:.0f} s on {c['workers']} workers)",
             "", f"Initial states from {results.get('initial_states_from') or '{V >= 0}'}.",
             "", f"failures_from_value_above_margin: among the {results['table'][0]['rollouts_from_value_above_margin']}"
             f" trials starting with V_s >= value_margin ({c['value_margin']:g}); "
             f"failures_also_with_nominal_task: failed again with the scenario's task and no planner replies.",
             "", f"referee_failures / referee_min_clearance: {results.get('referee') or 'no referee'}; the smallest l "
             f"it saw over every rollout (m).",
             "", "| Method | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for row in results["table"]:
        lines.append(f"| {row['method']} | " + " | ".join(_cell(row.get(k)) for k in columns) + " |")
    lines += ["", "| Family | Method | rollouts | failures | also with nominal task | rollouts_with_fallback | "
              "fallback_steps |", "|---|---|---|---|---|---|---|"]
    for row in results["families"]:
        lines.append(f"| {row['family']} | {row['method']} | {row['rollouts']} | {row['failures']} | "
                     f"{row['failures_also_with_nominal_task']} | {row['rollouts_with_fallback']} | "
                     f"{row['fallback_steps']} |")
    return "\n".join(lines) + "\n"


def _cell(value: Any) -> str:
    """A table cell: floats to 4 decimals, a missing field as '-'."""
    if value is None:
        return "-"
    return f"{value:.4f}" if isinstance(value, float) else str(value)


# ---------------------------------------------------------------- one task, both methods
def run_task_rollouts(
    scenario: Scenario, value_function: SafetyValueFunction, spec: TaskSpec,
    initial_state: np.ndarray, horizon: int = 20, steps: int | None = None,
) -> dict[str, dict[str, Any]]:
    """SV-MPC and the baseline on one task from one state, as given (no route), for ``steps`` or until done.

    ``steps`` defaults to the task's timeout; :func:`svmpc.studies.task_rollouts.run_task_rollouts` is the
    same with the route planner.
    """
    from svmpc.studies.task_rollouts import run_task_rollouts as run_routed

    timeout = None if steps is None else steps * scenario.task.time_step
    return run_routed(scenario, value_function, spec, initial_state, horizon, timeout, use_route=False)[1]
