"""SV-MPC with the robust value against SV-MPC with the nominal value and the baseline, under disturbance.

A scenario with a ``[disturbance]`` table has two values: the *robust* one,
solved against the bounded rate disturbance (it minimises V), and the
*nominal* one, solved without it.  For every disturbance scale s (the plant's
bound is s times the scenario's) and every trial, the three controllers start
from the same state, drawn from the robust value's certified set (or
{V_robust >= 0}), and meet the same disturbance draws:

- ``worst-case``: d = argmin grad V_robust(x) . d over the scaled box, the
  adversary the robust value was solved against, applied to every controller;
- ``random``: a fresh uniform draw every control period (same stream per trial);
- ``constant``: one vertex of the box per trial.

Each rollout lasts the task's duration; success means the plant never
entered the failure set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings, StagedFile
from svmpc.execution.result_checks import expect_equal, expect_type, expect_vector
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.disturbance_models import DISTURBANCE_MODES, DisturbanceDraw, check_disturbance_levels
from svmpc.simulation.metrics import percentiles_ms, referee_cell, referee_verdict, success_rate
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import (
    MAX_TRIALS,
    Method,
    ScenarioSource,
    build_controller,
    draw_initial_states,
    goal_distance_cost,
    initial_set_description,
    study_executor,
)

# (key, table name, uses the value, which value)
CONTROLLERS = (
    ("svmpc-robust", "SV-MPC, robust value", True, "robust"),
    ("svmpc-nominal", "SV-MPC, nominal value", True, "nominal"),
    ("baseline", "Baseline (state constraints)", False, None),
)


@dataclass(frozen=True)
class RobustnessConfig:
    """Trials per scale, the MPC horizon, the disturbance scales and model, seed and workers."""

    trials: int = 30
    horizon: int = 20
    scales: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5)
    mode: str = "worst-case"
    seed: int = 0
    workers: int = 2

    def __post_init__(self) -> None:
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ConfigError(f"--trials must be in [1, {MAX_TRIALS}], got {self.trials}")
        if self.horizon < 2:
            raise ConfigError(f"--horizon must be >= 2, got {self.horizon}")
        check_disturbance_levels(tuple(self.scales), "--scales")
        if self.mode not in DISTURBANCE_MODES:
            raise ConfigError(f"--mode must be one of {', '.join(DISTURBANCE_MODES)}, got {self.mode!r}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")


@dataclass(frozen=True)
class RobustnessOutcome:
    """One rollout of one controller at one disturbance scale."""

    trial: int
    controller: str
    scale: float
    failed: bool
    min_margin: float
    cost: float
    fallback_steps: int
    solve_times: np.ndarray
    # the plant's referee (l along the continuous path between samples; None: not refereed)
    referee_min_margin: float | None = None
    referee_failure_step: int | None = None

    def summary(self) -> dict[str, Any]:
        return {"trial": self.trial, "controller": self.controller, "scale": self.scale,
                "success": not self.failed, "min_margin": self.min_margin, "cost": self.cost,
                "fallback_steps": self.fallback_steps, "referee_min_margin": self.referee_min_margin,
                "referee_failure_step": self.referee_failure_step}


# ---------------------------------------------------------------- worker side
@dataclass(frozen=True)
class RobustnessWorkload:
    """What every rollout shares: the scenario's source, both value artifacts' bytes, the config."""

    source: ScenarioSource
    robust: StagedFile
    nominal: StagedFile
    config: RobustnessConfig

    def build(self) -> "RobustnessContext":
        from svmpc.safety.scenario_value import load_value

        scenario = self.source.scenario
        with self.robust.local_copy() as robust, self.nominal.local_copy() as nominal:
            values = {"robust": load_value(robust, scenario), "nominal": load_value(nominal, scenario.nominal())}
        return RobustnessContext(scenario, values, self.config)


class RobustnessContext:
    """A worker's scenario, both values, the config, and one controller per key (reset before each rollout)."""

    def __init__(self, scenario: Scenario, values: dict[str, GridValueFunction], config: RobustnessConfig):
        self.scenario, self.values, self.config = scenario, values, config
        self.controllers: dict[str, Any] = {}


def run_robustness_job(context: RobustnessContext, job: tuple[int, str, int, np.ndarray]) -> RobustnessOutcome:
    """One rollout of controller ``key`` at scale ``scale_index`` (a pure function of the job)."""
    trial, key, scale_index, initial_state = job
    scenario, config, values = context.scenario, context.config, context.values
    _, _, uses_value, which = next(c for c in CONTROLLERS if c[0] == key)
    if key not in context.controllers:
        value = values[which] if uses_value else values["robust"]
        context.controllers[key] = build_controller(scenario, Method(uses_value, config.horizon), value)
    scale = config.scales[scale_index]
    draw = DisturbanceDraw(scenario.disturbance.scaled(scale), config.mode, (config.seed, trial, scale_index))
    plant = scenario_plant(scenario, draw=draw, adversary=values["robust"])
    result = run_closed_loop(context.controllers[key], plant, initial_state, scenario.task.steps,
                             running_cost=goal_distance_cost(scenario), stop_on_failure=True)
    return RobustnessOutcome(trial, key, scale, result.failed, result.min_margin, result.cost,
                             result.fallback_count, np.array([r.solve_time for r in result.records]),
                             result.referee_min_margin, result.referee_failure_step)


def check_robustness_job(job: tuple[int, str, int, np.ndarray], outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not one of ``job``'s (``--resume``)."""
    expect_type(outcome, RobustnessOutcome)
    expect_equal("trial", outcome.trial, job[0])
    expect_equal("controller", outcome.controller, job[1])
    expect_vector("solve_times", outcome.solve_times, kind="f")


# ---------------------------------------------------------------- driver side
def run_robustness_study(
    source: ScenarioSource,
    robust_path: str,
    nominal_path: str,
    config: RobustnessConfig,
    progress: bool = True,
    log: Callable[[str], None] = print,
    executor: Executor | None = None,
    record: RecordSettings | None = None,
) -> dict[str, Any]:
    """Every controller at every scale from the same seeded states; the results as JSON-compatible data.

    ``executor`` runs the rollouts (default: a local pool of ``config.workers``);
    ``record`` keeps the finished rollouts as they complete (``--resume`` skips them).
    """
    from svmpc.safety.scenario_value import load_value

    scenario = source.scenario
    if not scenario.robust:
        raise ConfigError(f"scenario '{scenario.name}' has no [disturbance] table (or every bound is 0)")
    robust = load_value(robust_path, scenario)
    nominal = load_value(nominal_path, scenario.nominal())
    initial_states = draw_initial_states(scenario, robust, config.trials, config.seed)
    jobs = [(trial, key, s, initial_states[trial]) for s in range(len(config.scales))
            for key, *_ in CONTROLLERS for trial in range(config.trials)]
    runner = study_executor(source, min(config.workers, len(jobs)), executor, log)
    workload = RobustnessWorkload(source, StagedFile.read(robust_path), StagedFile.read(nominal_path), config)
    batch = JobBatch(run_robustness_job, workload, "rollouts",
                     local_context=RobustnessContext(scenario, {"robust": robust, "nominal": nominal}, config),
                     check=check_robustness_job)
    description = {"study": "robustness", "scenario": scenario.to_dict(), "robust_sha256": workload.robust.sha256,
                   "nominal_sha256": workload.nominal.sha256, "trials": config.trials, "horizon": config.horizon,
                   "scales": list(config.scales), "mode": config.mode, "seed": config.seed}
    start = time.perf_counter()
    outcomes = runner.run(batch, jobs, progress=progress, log=log,
                          record=None if record is None else record.open(description, len(jobs)))
    wall = time.perf_counter() - start
    outcomes.sort(key=lambda o: (o.scale, o.controller, o.trial))
    log(f"{len(jobs)} rollouts of {scenario.task.steps} steps in {wall:.1f} s on {runner.description}")
    return {
        "study": "robustness",
        "scenario": scenario.to_dict(),
        "disturbance_bounds": scenario.disturbance_description(),
        "config": {"trials": config.trials, "horizon": config.horizon, "scales": list(config.scales),
                   "mode": config.mode, "seed": config.seed, "workers": config.workers},
        "values": {"robust": _value_record(robust), "nominal": _value_record(nominal)},
        "initial_states_from": initial_set_description(robust) + " of the robust value",
        "adversary": "worst case against the robust value's gradient" if config.mode == "worst-case" else None,
        "plant": scenario_plant(scenario).description + "; disturbance held over each control period",
        "cost_definition": "sum over executed steps of dt * ||position - goal|| (m*s)",
        "wall_time_s": wall,
        "table": _table(outcomes, config),
        "initial_states": initial_states.tolist(),
        "trials": [o.summary() for o in outcomes],
    }


def _value_record(vf: GridValueFunction) -> dict[str, Any]:
    convergence = vf.metadata.get("convergence", {})
    certificate = vf.metadata.get("certificate") or {}
    return {"safety_hash": vf.metadata.get("safety_hash"), "safe_fraction": convergence.get("safe_fraction"),
            "certified_level": certificate.get("level"),
            "disturbance": (vf.metadata.get("solver") or {}).get("disturbance")}


def _table(outcomes: list[RobustnessOutcome], config: RobustnessConfig) -> list[dict[str, Any]]:
    rows = []
    for scale in config.scales:
        for key, name, _, _ in CONTROLLERS:
            rollouts = [o for o in outcomes if o.controller == key and o.scale == scale]
            failed = [o.failed for o in rollouts]
            successful = [o.cost for o in rollouts if not o.failed]
            times = np.concatenate([o.solve_times for o in rollouts]) if rollouts else np.zeros(0)
            referee_failures, referee_clearance = referee_verdict(rollouts)
            rows.append({"scale": scale, "controller": key, "name": name, "trials": len(rollouts),
                         "failures": int(sum(failed)), "success_rate": success_rate(failed),
                         "referee_failures": referee_failures, "referee_min_clearance": referee_clearance,
                         "mean_cost_successful": float(np.mean(successful)) if successful else None,
                         "fallback_steps": int(sum(o.fallback_steps for o in rollouts)),
                         "solve_ms": percentiles_ms(times)})
    return rows


def robustness_table_markdown(results: dict[str, Any]) -> str:
    """The table as Markdown: one row per scale and controller."""
    bounds = ", ".join(f"|d_{k}| <= {v:g}" for k, v in (results["disturbance_bounds"] or {}).items())
    config = results["config"]
    lines = [f"Disturbance {config['mode']}, bound = scale x ({bounds}); {config['trials']} trials per scale, "
             f"horizon {config['horizon']}, seed {config['seed']}; initial states from "
             f"{results['initial_states_from']}.", "",
             "| scale | controller | success | failures | referee: collisions / min clearance | mean cost (successful) "
             "| fallback steps | solve ms median |",
             "|---|---|---|---|---|---|---|---|"]
    for row in results["table"]:
        cost = "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.2f}"
        referee = referee_cell(row.get("referee_failures"), row.get("referee_min_clearance"))
        lines.append(f"| {row['scale']:g} | {row['name']} | {100 * row['success_rate']:.0f}% | {row['failures']} | "
                     f"{referee} | {cost} | {row['fallback_steps']} | {row['solve_ms']['median']:.2f} |")
    return "\n".join(lines) + "\n"
