"""``svmpc sweep --scenario ARM``: the arm study (SV-MPC against the baseline) over horizons and value margins.

Every cell (MPC horizon h, SV-MPC's value margin m: V_b(x_h) >= m) runs the
arm study's rollout (:func:`svmpc.studies.arm_study.run_trial`, its plant and
its collision check) from the same seeded initial states.  The baseline has no
value, so it runs once per horizon (its rows have no margin).  Each rollout
counts as a success when no collision sphere entered an obstacle and no joint
left its range or speed limit, at any plant substep.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import (
    MAX_SWEEP_CELLS,
    MAX_VALUE_MARGIN,
    check_horizon,
    check_trials,
)
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, LocalExecutor, RecordSettings
from svmpc.execution.result_checks import expect_equal, expect_type
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import build_arm
from svmpc.studies.arm_compare import arm_run_scenario
from svmpc.studies.arm_run_identity import arm_run_identity
from svmpc.studies.arm_study import TrialResult, initial_states, run_trial
from svmpc.studies.sweep_grid import split_grid

ARM_SWEEP_PARAMETERS = {
    "horizon": "the MPC planning horizon (steps) of SV-MPC and the baseline",
    "margin": "SV-MPC's value margin m: the terminal constraint V_b(x_h) >= m (m, the braking value's unit)",
}
DEFAULT_MARGIN = 0.01  # the arm MPC's value margin (svmpc.control.arm_controllers.arm_settings)
METHODS = ("sv-mpc", "baseline")


@dataclass(frozen=True)
class ArmSweepGrid:
    """The horizons and SV-MPC's value margins of the sweep."""

    horizons: tuple[int, ...]
    margins: tuple[float, ...] = (DEFAULT_MARGIN,)

    def __post_init__(self) -> None:
        for horizon in self.horizons:
            check_horizon(horizon, "--grid horizon")
        if not self.horizons or len(set(self.horizons)) != len(self.horizons):
            raise ConfigError(f"--grid horizon: expected distinct horizons, got {list(self.horizons)}")
        for margin in self.margins:
            if not (np.isfinite(margin) and 0.0 <= margin <= MAX_VALUE_MARGIN):
                raise ConfigError(f"--grid margin: each margin must be in [0, {MAX_VALUE_MARGIN:g}] m, got {margin}")
        if not self.margins or len(set(self.margins)) != len(self.margins):
            raise ConfigError(f"--grid margin: expected distinct margins, got {list(self.margins)}")
        count = len(self.horizons) * len(self.margins)
        if count > MAX_SWEEP_CELLS:
            raise ConfigError(f"--grid: {count} cells, more than the {MAX_SWEEP_CELLS} a sweep may have; "
                              f"split it into several sweeps")

    def cells(self) -> list[tuple[int, float]]:
        """Every (horizon, margin), horizon slowest."""
        return [(h, m) for h in self.horizons for m in self.margins]

    def to_dict(self) -> dict[str, list[float]]:
        return {"horizon": list(self.horizons), "margin": list(self.margins)}


def _numbers(listed: str, option: str) -> tuple[float, ...]:
    parts = [part.strip() for part in listed.split(",")]
    if any(not part for part in parts):
        raise ConfigError(f"{option}: empty item in {listed!r:.60}")
    try:
        return tuple(float(part) for part in parts)
    except ValueError:
        raise ConfigError(f"{option}: expected comma-separated numbers, got {listed!r:.60}") from None


def _integers(listed: str, option: str) -> tuple[int, ...]:
    values = _numbers(listed, option)
    if any(not float(v).is_integer() for v in values):
        raise ConfigError(f"{option}: expected integers, got {listed!r:.60}")
    return tuple(int(v) for v in values)


def parse_arm_sweep_grid(text: str, option: str = "--grid") -> ArmSweepGrid:
    """``'horizon=10,15,20 margin=0,0.01'``: space-separated NAME=V1,V2,... items, each parameter once."""
    values = split_grid(text, option, ARM_SWEEP_PARAMETERS, "horizon=10,15,20 margin=0,0.01", " for an arm")
    if "horizon" not in values:
        raise ConfigError(f"{option}: needs horizon=H1,H2,... (an arm sweeps the horizon, and optionally margin)")
    fields: dict[str, Any] = {"horizons": _integers(values["horizon"], f"{option} horizon")}
    if "margin" in values:
        fields["margins"] = _numbers(values["margin"], f"{option} margin")
    return ArmSweepGrid(**fields)


@dataclass(frozen=True)
class ArmSweepConfig:
    """The grid, trials per cell, seed and workers."""

    grid: ArmSweepGrid
    trials: int = 10
    seed: int = 0
    workers: int = 1

    def __post_init__(self) -> None:
        check_trials(self.trials)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")


def sweep_jobs(config: ArmSweepConfig, states: np.ndarray) -> list[tuple[int, float | None, str, int, np.ndarray]]:
    """(horizon, margin, method, trial, x0): SV-MPC in every cell, the baseline once per horizon (margin None)."""
    jobs: list[tuple[int, float | None, str, int, np.ndarray]] = []
    for horizon in config.grid.horizons:
        for margin in config.grid.margins:
            jobs += [(horizon, margin, "sv-mpc", i, x0) for i, x0 in enumerate(states)]
        jobs += [(horizon, None, "baseline", i, x0) for i, x0 in enumerate(states)]
    return jobs


class ArmSweepContext:
    """A worker's arm and braking value."""

    def __init__(self, scenario: ArmScenario):
        self.scenario = scenario
        self.robot = build_arm(scenario)
        self.braking = braking_value_function(scenario, self.robot)


@dataclass(frozen=True)
class ArmSweepWorkload:
    """Rebuilds an :class:`ArmSweepContext` in a worker."""

    scenario: ArmScenario

    def build(self) -> ArmSweepContext:
        return ArmSweepContext(self.scenario)


def run_arm_sweep_job(context: ArmSweepContext, job: tuple[int, float | None, str, int, np.ndarray]) -> TrialResult:
    """One rollout of the arm study at (horizon, margin)."""
    horizon, margin, method, trial, x0 = job
    settings = arm_settings(context.scenario, horizon=horizon,
                            **({} if margin is None else {"value_margin": margin}))
    vf = context.braking if method == "sv-mpc" else None
    return run_trial(method, trial, np.asarray(x0), context.scenario, context.robot, vf, settings)


def check_arm_sweep_job(job: tuple[int, float | None, str, int, np.ndarray], outcome: Any) -> None:
    """Refuse (ValueError) a result that is not of ``job``'s method and trial."""
    expect_type(outcome, TrialResult)
    expect_equal("method", outcome.method, job[2])
    expect_equal("trial", outcome.trial, job[3])


def _row(horizon: int, margin: float | None, method: str, results: list[TrialResult]) -> dict[str, Any]:
    times = np.concatenate([np.array(r.solve_times) for r in results]) * 1e3
    successful = [r.cost for r in results if r.success]
    return {
        "horizon": horizon, "margin": margin, "method": method, "trials": len(results),
        "successes": sum(r.success for r in results), "success_rate": sum(r.success for r in results) / len(results),
        "collisions": sum(r.collided for r in results),
        "limit_violations": sum(r.joint_limits_violated for r in results),
        "fallbacks": sum(r.fallbacks for r in results),
        "mean_cost_successful": float(np.mean(successful)) if successful else None,
        "min_distance": min(r.min_distance for r in results),
        "solve_ms_median": float(np.median(times)) if times.size else float("nan"),
        "solve_ms_p95": float(np.percentile(times, 95)) if times.size else float("nan"),
    }


def run_arm_sweep(scenario: ArmScenario, config: ArmSweepConfig, progress: bool = True,
                  log: Callable[[str], None] = print, executor: Executor | None = None,
                  record: RecordSettings | None = None) -> dict[str, Any]:
    """Every cell's rollouts as one batch (the recipe seeded with ``config.seed``); the results as JSON data.

    ``record`` keeps the finished rollouts (``--resume`` skips them), fingerprinted by the scenario, its
    safety hash, its URDF's SHA-256, the grid, the trials and the seed (not the workers)."""
    scenario = arm_run_scenario(scenario, seed=config.seed)
    context = ArmSweepContext(scenario)
    states = initial_states(scenario, context.robot, context.braking, config.trials)
    jobs = sweep_jobs(config, states)
    batch = JobBatch(run_arm_sweep_job, ArmSweepWorkload(scenario), "rollouts", local_context=context,
                     check=check_arm_sweep_job)
    runner = executor if executor is not None else LocalExecutor(min(config.workers, len(jobs)))
    description = {"study": "arm-sweep", **arm_run_identity(scenario), "grid": config.grid.to_dict(),
                   "trials": config.trials, "seed": config.seed}
    start = time.perf_counter()
    outcomes = runner.run(batch, jobs, progress=progress, log=log,
                          record=None if record is None else record.open(description, len(jobs)))
    wall = time.perf_counter() - start
    log(f"{len(jobs)} rollouts ({len(config.grid.cells())} cells) of {scenario.task.steps} steps in {wall:.1f} s "
        f"on {runner.description}")
    groups: dict[tuple[int, float | None, str], list[TrialResult]] = {}
    for (horizon, margin, method, _, _), result in zip(jobs, outcomes):
        groups.setdefault((horizon, margin, method), []).append(result)
    table = [_row(h, m, method, rs) for (h, m, method), rs in groups.items()]
    return {
        "study": "arm-sweep", "scenario": scenario.to_dict(), "scenario_source": scenario.source,
        "grid": config.grid.to_dict(), "parameters": ARM_SWEEP_PARAMETERS,
        "config": {"trials": config.trials, "seed": config.seed, "workers": config.workers,
                   "steps": scenario.task.steps, "methods": list(METHODS)},
        "success_definition": "no collision sphere inside an obstacle and no joint out of range or over its speed "
                              "limit at any plant substep (the arm study's check, svmpc.studies.arm_study.ArmPlant)",
        "initial_states_from": "the scenario's [initial_states] recipe within {V_b >= 0}, seeded with --seed",
        "cost_definition": "sum over steps of dt * ||FK(q) - goal|| plus the final distance (m*s + m)",
        "wall_time_s": wall, "table": table, "initial_states": states.tolist(),
        "trials": [{"horizon": h, "margin": m, "method": method, "trial": r.trial, "success": r.success,
                    "collided": r.collided, "joint_limits_violated": r.joint_limits_violated,
                    "min_distance": r.min_distance, "cost": r.cost, "fallbacks": r.fallbacks}
                   for (h, m, method, _, _), r in zip(jobs, outcomes)],
    }


def arm_sweep_markdown(results: dict[str, Any]) -> str:
    """``table.md``: one row per cell and method (the baseline once per horizon)."""
    c = results["config"]
    lines = [f"Sweep of '{results['scenario']['name']}': {c['trials']} trials per cell, {c['steps']} steps, seed "
             f"{c['seed']}; initial states from {results['initial_states_from']}. Success: "
             f"{results['success_definition']}.", "",
             "| horizon | margin | method | success | collisions | limit viol. | fallbacks | mean cost (successful) "
             "| min distance m | solve ms median / p95 |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in results["table"]:
        margin = "-" if row["margin"] is None else f"{row['margin']:g}"
        cost = "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.3f}"
        lines.append(f"| {row['horizon']} | {margin} | {row['method']} | {row['successes']}/{row['trials']} | "
                     f"{row['collisions']} | {row['limit_violations']} | {row['fallbacks']} | {cost} | "
                     f"{row['min_distance']:.4f} | {row['solve_ms_median']:.2f} / {row['solve_ms_p95']:.2f} |")
    return "\n".join(lines) + "\n"
