"""The 4D Dubins-car study (the paper's Table I and Figure 1).

Initial states are drawn (seeded) from the safe set {V_s >= 0} inside the
arena, and the same states are used for every method and horizon.  Each
rollout lasts the task horizon; success means the simulated state never
entered the failure set (checked after every control period).  Rollouts run in
parallel over worker processes; results are deterministic for a seed (solve
times aside).
"""

from __future__ import annotations

import multiprocessing
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario, arena_state_bounds
from svmpc.errors import ConfigError
from svmpc.progress_report import ProgressReport
from svmpc.safety.dubins_value import load_value_function
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.metrics import higher_cost_share, percentiles_ms, success_rate
from svmpc.studies.dubins_methods import (
    Method,
    build_controller,
    scenario_plant,
    goal_distance_cost,
    study_methods,
)

REFERENCE = Method(True, 20)


@dataclass(frozen=True)
class DubinsStudyConfig:
    """What to run: trials, horizons, seed, parallelism."""

    trials: int = 100
    horizons: tuple[int, ...] = (10, 20, 40)
    seed: int = 0
    workers: int = 2

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"--trials must be >= 1, got {self.trials}")
        if not self.horizons or min(self.horizons) < 2:
            raise ConfigError(f"--horizons must be integers >= 2, got {self.horizons}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")


@dataclass(frozen=True)
class TrialOutcome:
    """One rollout of one method from one initial state."""

    trial: int
    method: str
    failed: bool
    failure_step: int | None
    min_margin: float
    cost: float
    fallback_steps: int
    rejected_plan: bool
    solve_times: np.ndarray
    qp_iterations: np.ndarray
    states: np.ndarray

    def summary(self) -> dict[str, Any]:
        timing = percentiles_ms(self.solve_times)
        return {
            "trial": self.trial, "method": self.method, "success": not self.failed,
            "failure_step": self.failure_step, "min_margin": self.min_margin, "cost": self.cost,
            "fallback_steps": self.fallback_steps, "rejected_plan": self.rejected_plan,
            "solve_ms_median": timing["median"], "solve_ms_max": timing["max"],
            "qp_iterations_median": float(np.median(self.qp_iterations)) if self.qp_iterations.size else 0.0,
        }


def draw_initial_states(
    scenario: DubinsScenario, vf: GridValueFunction, count: int, seed: int
) -> np.ndarray:
    """``count`` states uniform in the arena x headings x speeds, restricted to V_s >= 0."""
    lower, upper = arena_state_bounds(scenario)
    return sample_superlevel_set(vf, count, 0.0, np.random.default_rng(seed), np.array(lower), np.array(upper))


# ---------------------------------------------------------------- worker side
_WORKER: dict[str, Any] = {}


def _init_worker(scenario: DubinsScenario, value_path: str) -> None:
    _WORKER.clear()
    _WORKER["scenario"] = scenario
    _WORKER["value_function"] = load_value_function(value_path, scenario)
    _WORKER["controllers"] = {}


def _run_one(job: tuple[int, Method, np.ndarray]) -> TrialOutcome:
    trial, method, initial_state = job
    scenario: DubinsScenario = _WORKER["scenario"]
    controllers = _WORKER["controllers"]
    if method not in controllers:
        controllers[method] = build_controller(scenario, method, _WORKER["value_function"])
    controller = controllers[method]
    result = run_closed_loop(
        controller, scenario_plant(scenario), initial_state, scenario.task.steps,
        running_cost=goal_distance_cost(scenario), stop_on_failure=True,
    )
    records = result.records
    return TrialOutcome(
        trial=trial, method=method.key, failed=result.failed, failure_step=result.failure_step,
        min_margin=result.min_margin, cost=result.cost, fallback_steps=result.fallback_count,
        rejected_plan=result.fallback_count > 0,
        solve_times=np.array([r.solve_time for r in records]),
        qp_iterations=np.array([r.qp_iterations for r in records]),
        states=result.states,
    )


# ---------------------------------------------------------------- driver side
def run_dubins_study(
    scenario: DubinsScenario,
    value_path: Path,
    config: DubinsStudyConfig,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> tuple[dict[str, Any], list[TrialOutcome]]:
    """Run every method on the same initial states; return the results and the outcomes."""
    vf = load_value_function(value_path, scenario)
    initial_states = draw_initial_states(scenario, vf, config.trials, config.seed)
    methods = study_methods(config.horizons)
    jobs = [(trial, method, initial_states[trial]) for method in methods for trial in range(config.trials)]
    outcomes: list[TrialOutcome] = []
    start = time.perf_counter()
    with ProgressReport("rollouts", len(jobs), enabled=progress, log=log) as bar:
        if config.workers == 1:
            _init_worker(scenario, str(value_path))
            for job in jobs:
                outcomes.append(_run_one(job))
                bar.advance()
        else:
            context = multiprocessing.get_context("spawn")
            with context.Pool(config.workers, _init_worker, (scenario, str(value_path))) as pool:
                for outcome in pool.imap_unordered(_run_one, jobs, chunksize=1):
                    outcomes.append(outcome)
                    bar.advance()
    wall = time.perf_counter() - start
    outcomes.sort(key=lambda o: (o.method, o.trial))
    log(f"{len(jobs)} rollouts of {scenario.task.steps} steps in {wall:.1f} s on {config.workers} worker(s)")
    return assemble_results(scenario, vf, config, methods, initial_states, outcomes, wall), outcomes


def assemble_results(
    scenario: DubinsScenario, vf: GridValueFunction, config: DubinsStudyConfig,
    methods: list[Method], initial_states: np.ndarray, outcomes: list[TrialOutcome], wall: float,
) -> dict[str, Any]:
    """The table and every trial's outcome as JSON-compatible data."""
    by_method = {m.key: sorted((o for o in outcomes if o.method == m.key), key=lambda o: o.trial) for m in methods}
    reference = by_method.get(REFERENCE.key)
    rows = []
    for method in methods:
        rollouts = by_method[method.key]
        failed = [o.failed for o in rollouts]
        costs = [o.cost for o in rollouts]
        row: dict[str, Any] = {
            "method": method.name, "key": method.key, "horizon": method.horizon,
            "uses_value_function": method.uses_value,
            "success_rate": success_rate(failed),
            "successes": int(len(failed) - sum(failed)), "trials": len(failed),
        }
        if reference is not None and method != REFERENCE:
            share, count = higher_cost_share(
                costs, failed, [o.cost for o in reference], [o.failed for o in reference])
            row["higher_cost_than_reference"] = share
            row["jointly_successful_trials"] = count
        else:
            row["higher_cost_than_reference"] = None
            row["jointly_successful_trials"] = None
        successful_costs = [c for c, f in zip(costs, failed) if not f]
        row["mean_cost_successful"] = float(np.mean(successful_costs)) if successful_costs else None
        timing = percentiles_ms(np.concatenate([o.solve_times for o in rollouts]))
        row["solve_ms"] = timing
        row["fallback_steps"] = int(sum(o.fallback_steps for o in rollouts))
        row["trials_with_rejected_plan"] = int(sum(o.rejected_plan for o in rollouts))
        rows.append(row)
    return {
        "study": "dubins",
        "scenario": scenario.to_dict(),
        "scenario_source": scenario.source,
        "safety_hash": scenario.safety_hash(),
        "value_function": {"convergence": vf.metadata.get("convergence"),
                           "created": vf.metadata.get("created")},
        "config": {"trials": config.trials, "horizons": list(config.horizons), "seed": config.seed,
                   "workers": config.workers, "reference": REFERENCE.name},
        "plant": scenario_plant(scenario).description,
        "cost_definition": "sum over executed steps of dt * ||(px, py) - goal|| (m*s)",
        "wall_time_s": wall,
        "table": rows,
        "initial_states": initial_states.tolist(),
        "trials": [o.summary() for o in outcomes],
    }
