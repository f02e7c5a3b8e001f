"""``svmpc sweep``: the scenario study (SV-MPC against the baseline) over a grid of parameters.

Every cell (horizon, disturbance bound B, mismatch K) runs both methods from
the same seeded initial states, and meets the same disturbance draws, seeded
by (seed, trial, index of B): a cell differs from another only in its
parameters.  The disturbance and the mismatch are those of ``svmpc compare``
(:class:`~svmpc.studies.compare_study.GridBench`): B scales the scenario's
``[disturbance]`` table (so B > 0 needs one), K weakens the plant's actuators.
All cells' rollouts form one batch of the executor, recorded as they finish.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import check_trials
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings, StagedFile
from svmpc.simulation.disturbance_models import DISTURBANCE_MODES
from svmpc.studies.compare_study import (
    CONTROLLERS,
    CompareConfig,
    CompareOutcome,
    GridBench,
    check_compare_outcome,
    comparison_table,
    run_compare_job,
)
from svmpc.safety.grid_certificate import certified_level
from svmpc.studies.scenario_study import (
    ScenarioSource,
    draw_initial_states,
    initial_set_description,
    study_executor,
)
from svmpc.studies.sweep_grid import SWEEP_PARAMETERS, SweepCell, SweepGrid

SWEEP_CONTROLLERS = ("sv-mpc", "baseline")


@dataclass(frozen=True)
class SweepConfig:
    """The grid, trials per cell, disturbance model, seed and workers."""

    grid: SweepGrid
    trials: int = 20
    mode: str = "worst-case"
    seed: int = 0
    workers: int = 2

    def __post_init__(self) -> None:
        check_trials(self.trials)
        if self.mode not in DISTURBANCE_MODES:
            raise ConfigError(f"--mode must be one of {', '.join(DISTURBANCE_MODES)}, got {self.mode!r}")
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {self.workers}")

    def bench_config(self, horizon: int, mismatch: float) -> CompareConfig:
        """The comparison settings of the cells at ``horizon`` and ``mismatch`` (every disturbance bound)."""
        return CompareConfig(trials=self.trials, horizon=horizon, levels=tuple(self.grid.disturbances),
                             mode=self.mode, mismatch=mismatch, controllers=SWEEP_CONTROLLERS, seed=self.seed,
                             workers=1)


@dataclass(frozen=True)
class SweepWorkload:
    """What every rollout of the sweep shares: the scenario's source, the value artifact's bytes, the config."""

    source: ScenarioSource
    value: StagedFile
    config: SweepConfig

    def build(self) -> "SweepContext":
        with self.value.local_copy() as path:
            return SweepContext(self.source, self.source.load_value(path), self.config)


class SweepContext:
    """A worker's scenario and value, and one bench (controllers, plants) per (horizon, mismatch)."""

    def __init__(self, source: ScenarioSource, value_function: Any, config: SweepConfig):
        self.source, self.value_function, self.config = source, value_function, config
        self.cells = config.grid.cells()
        self._benches: dict[tuple[int, float], GridBench] = {}

    def bench(self, cell: SweepCell) -> GridBench:
        key = (cell.horizon, cell.mismatch)
        if key not in self._benches:
            self._benches[key] = GridBench(self.source, self.value_function,
                                           self.config.bench_config(cell.horizon, cell.mismatch))
        return self._benches[key]


def run_sweep_job(context: SweepContext, job: tuple[int, str, int, np.ndarray]) -> CompareOutcome:
    """One rollout of ``controller`` in cell ``cell_index`` (a pure function of the job)."""
    cell_index, controller, trial, initial_state = job
    cell = context.cells[cell_index]
    level_index = context.config.grid.disturbances.index(cell.disturbance)
    return run_compare_job(context.bench(cell), (trial, controller, level_index, initial_state))


def check_sweep_job(job: tuple[int, str, int, np.ndarray], outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not one of ``job``'s (``--resume``)."""
    check_compare_outcome(job[2], job[1], outcome)


def run_sweep(source: ScenarioSource, value_path: str, config: SweepConfig, progress: bool = True,
              log: Callable[[str], None] = print, executor: Executor | None = None,
              record: RecordSettings | None = None) -> dict[str, Any]:
    """Every cell's study as one batch; the results as JSON-compatible data."""
    scenario = source.scenario
    if any(b > 0.0 for b in config.grid.disturbances) and not scenario.robust:
        raise ConfigError(f"scenario '{scenario.name}' has no [disturbance] table, which defines the unit of "
                          f"--grid disturbance: sweep disturbance=0 only")
    vf = source.load_value(value_path)
    initial_states = draw_initial_states(scenario, vf, config.trials, config.seed)
    cells = config.grid.cells()
    jobs = [(c, key, trial, initial_states[trial]) for c in range(len(cells)) for key in SWEEP_CONTROLLERS
            for trial in range(config.trials)]
    workload = SweepWorkload(source, StagedFile.read(value_path), config)
    batch = JobBatch(run_sweep_job, workload, "rollouts", local_context=SweepContext(source, vf, config),
                     check=check_sweep_job)
    runner = study_executor(source, min(config.workers, len(jobs)), executor, log)
    description = {"study": "sweep", "scenario": scenario.to_dict(), "value_sha256": workload.value.sha256,
                   "grid": config.grid.to_dict(), "trials": config.trials, "mode": config.mode, "seed": config.seed}
    start = time.perf_counter()
    outcomes = runner.run(batch, jobs, progress=progress, log=log,
                          record=None if record is None else record.open(description, len(jobs)))
    wall = time.perf_counter() - start
    log(f"{len(jobs)} rollouts ({len(cells)} cells) of {scenario.task.steps} steps in {wall:.1f} s on "
        f"{runner.description}")
    rows, trials = [], []
    for index, cell in enumerate(cells):
        mine = [o for (c, *_), o in zip(jobs, outcomes) if c == index]
        cell_config = replace(config.bench_config(cell.horizon, cell.mismatch), levels=(cell.disturbance,))
        rows += [{**cell.to_dict(), **row} for row in comparison_table(mine, cell_config)]
        trials += [{**cell.to_dict(), **o.summary()} for o in mine]
    return {
        "study": "sweep", "scenario": scenario.to_dict(), "scenario_source": scenario.source,
        "grid": config.grid.to_dict(), "parameters": SWEEP_PARAMETERS,
        "config": {"trials": config.trials, "mode": config.mode, "seed": config.seed, "workers": config.workers,
                   "controllers": list(SWEEP_CONTROLLERS)},
        "disturbance_unit": scenario.disturbance_description() if scenario.robust else None,
        "value": {"safety_hash": vf.metadata.get("safety_hash"), "certified_level": certified_level(vf)},
        "initial_states_from": initial_set_description(vf),
        "cost_definition": "sum over executed steps of dt * ||position - goal|| (m*s)",
        "controller_names": {k: CONTROLLERS[k] for k in SWEEP_CONTROLLERS},
        "wall_time_s": wall, "table": rows, "initial_states": initial_states.tolist(), "trials": trials,
    }


def sweep_markdown(results: dict[str, Any]) -> str:
    """``table.md``: one row per cell and controller."""
    config = results["config"]
    lines = [f"Sweep of '{results['scenario']['name']}': {config['trials']} trials per cell, {config['mode']} "
             f"disturbance, seed {config['seed']}; initial states from {results['initial_states_from']}.", "",
             "| horizon | B | K | controller | success | failures | mean cost | paired vs SV-MPC: mean diff "
             "(higher, n) | fallback steps | solve ms median |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in results["table"]:
        cost = "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.3f}"
        paired = row["paired_vs_svmpc"]
        pair_text = "-" if paired is None else (f"{paired['mean_cost_difference']:+.3f} "
                                                 f"({100 * paired['higher_cost_share']:.0f}%, {paired['pairs']})")
        lines.append(f"| {row['horizon']} | {row['disturbance']:g} | {row['mismatch']:g} | {row['name']} | "
                     f"{100 * row['success_rate']:.0f}% | {row['failures']} | {cost} | {pair_text} | "
                     f"{row['fallback_steps']} | {row['solve_ms']['median']:.2f} |")
    return "\n".join(lines) + "\n"
