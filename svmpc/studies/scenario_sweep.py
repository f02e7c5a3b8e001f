"""``svmpc sweep``: SV-MPC against the baseline over a grid of parameters, for any scenario kind.

Every cell (horizon h, disturbance bound B, model error K, SV-MPC's value
margin m) runs both controllers of ``svmpc compare`` from the same seeded
initial states, and meets the same disturbance draws, seeded by (seed, trial,
index of B): a cell differs from another only in its parameters.  The system is
a :class:`~svmpc.studies.compare_study.ComparisonSetup` -- a planar scenario
with its grid value (:func:`~svmpc.studies.compare_study.grid_comparison_setup`)
or an arm with its braking value
(:func:`~svmpc.studies.arm_compare.arm_comparison_setup`) -- so B, K and the
failure check are those of the comparison on that kind.  The baseline has no
value: it runs once per (h, B, K), at the first margin, and its rows have none.
All cells' rollouts form one batch of the executor, recorded as they finish.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from svmpc.config.limits import check_trials
from svmpc.errors import ConfigError
from svmpc.execution import Executor, JobBatch, RecordSettings
from svmpc.execution.batch_run import run_batch
from svmpc.simulation.disturbance_models import DISTURBANCE_MODES
from svmpc.simulation.metrics import referee_cell
from svmpc.studies.compare_study import (
    CONTROLLERS,
    Bench,
    CompareConfig,
    CompareOutcome,
    ComparisonSetup,
    check_compare_outcome,
    comparison_table,
    run_compare_job,
)
from svmpc.studies.sweep_grid import SWEEP_PARAMETERS, SweepCell, SweepGrid

SWEEP_CONTROLLERS = ("sv-mpc", "baseline")
#: the setup's facts that results.json keeps (the others describe the comparison's filters)
KIND_FACTS = ("disturbance_unit", "plant", "value", "initial_states_from", "cost_definition",
              "failure_definition")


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

    def bench_config(self, cell: SweepCell | None = None) -> CompareConfig:
        """The comparison settings of ``cell`` (every disturbance bound; default: the first cell)."""
        cell = cell or self.grid.cells()[0]
        return CompareConfig(trials=self.trials, horizon=cell.horizon, levels=tuple(self.grid.disturbances),
                             mode=self.mode, mismatch=cell.mismatch, controllers=SWEEP_CONTROLLERS,
                             seed=self.seed, workers=1, value_margin=cell.margin)


class SweepContext:
    """A worker's benches: one per (horizon, mismatch, margin), rebuilt from the setup's spec."""

    def __init__(self, spec: Any, config: SweepConfig, built: Bench | None = None):
        self.spec, self.config = spec, config
        self.cells = config.grid.cells()
        self._benches: dict[tuple, Bench] = {}
        if built is not None:
            self._benches[self._key(self.cells[0])] = built

    @staticmethod
    def _key(cell: SweepCell) -> tuple:
        return cell.horizon, cell.mismatch, cell.margin

    def bench(self, cell: SweepCell) -> Bench:
        key = self._key(cell)
        if key not in self._benches:
            self._benches[key] = dataclasses.replace(self.spec, config=self.config.bench_config(cell)).build()
        return self._benches[key]


@dataclass(frozen=True)
class SweepWorkload:
    """Rebuilds a :class:`SweepContext` in a worker."""

    spec: Any
    config: SweepConfig

    def build(self) -> SweepContext:
        return SweepContext(self.spec, self.config)


def run_sweep_job(context: SweepContext, job: tuple[int, str, int, np.ndarray]) -> CompareOutcome:
    """One rollout of ``controller`` in cell ``cell_index`` (a pure function of the job)."""
    cell_index, controller, trial, initial_state = job
    cell = context.cells[cell_index]
    level_index = context.config.grid.disturbances.index(cell.disturbance)
    return run_compare_job(context.bench(cell), (trial, controller, level_index, initial_state))


def check_sweep_job(job: tuple[int, str, int, np.ndarray], outcome: Any) -> None:
    """Refuse (ValueError) a recorded outcome that is not one of ``job``'s (``--resume``)."""
    check_compare_outcome(job[2], job[1], outcome)


def cell_controllers(grid: SweepGrid, cell: SweepCell) -> tuple[str, ...]:
    """The controllers run in ``cell``: the baseline only at the first margin (it has no value)."""
    return SWEEP_CONTROLLERS if cell.margin == grid.margins[0] else ("sv-mpc",)


def run_sweep(setup: ComparisonSetup, config: SweepConfig, progress: bool = True,
              log: Callable[[str], None] = print, executor: Executor | None = None,
              record: RecordSettings | None = None) -> dict[str, Any]:
    """Every cell's rollouts as one batch; the results as JSON-compatible data.

    ``setup`` is built with ``config.bench_config()``; ``record`` keeps the finished rollouts
    (``--resume`` skips them), fingerprinted by the setup's identity, the grid, the trials, the
    disturbance model and the seed (not the workers)."""
    states = setup.initial_states
    cells = config.grid.cells()
    jobs = [(c, key, trial, states[trial]) for c, cell in enumerate(cells)
            for key in cell_controllers(config.grid, cell) for trial in range(config.trials)]
    batch = JobBatch(run_sweep_job, SweepWorkload(setup.spec, config), "rollouts",
                     local_context=SweepContext(setup.spec, config, setup.bench), check=check_sweep_job)
    description = {"study": "sweep", **setup.identity, "grid": config.grid.to_dict(), "trials": config.trials,
                   "mode": config.mode, "seed": config.seed}
    run = run_batch(batch, jobs, executor=executor, workers=config.workers, in_process=not setup.rebuildable,
                    record=record, description=description, progress=progress, log=log)
    outcomes, wall = run.results, run.wall
    steps = setup.bench.steps
    log(f"{len(jobs)} rollouts ({len(cells)} cells) of {steps} steps in {wall:.1f} s on {run.where}")
    rows, trials = [], []
    for index, cell in enumerate(cells):
        mine = [o for (c, *_), o in zip(jobs, outcomes) if c == index]
        cell_config = dataclasses.replace(config.bench_config(cell), levels=(cell.disturbance,),
                                          controllers=cell_controllers(config.grid, cell))
        margin = setup.bench.value_margin if cell.margin is None else cell.margin
        for row in comparison_table(mine, cell_config):
            rows.append({**cell.to_dict(), **row, "margin": margin if row["controller"] == "sv-mpc" else None})
        trials += [{**cell.to_dict(), **o.summary()} for o in mine]
    return {
        "study": "sweep", "scenario": setup.scenario, "scenario_source": setup.source,
        "grid": config.grid.to_dict(), "parameters": SWEEP_PARAMETERS,
        "config": {"trials": config.trials, "mode": config.mode, "seed": config.seed, "workers": config.workers,
                   "steps": steps, "controllers": list(SWEEP_CONTROLLERS)},
        **{k: setup.facts[k] for k in KIND_FACTS if k in setup.facts},
        "controller_names": {k: CONTROLLERS[k] for k in SWEEP_CONTROLLERS},
        "wall_time_s": wall, "table": rows, "initial_states": np.asarray(states).tolist(), "trials": trials,
    }


def sweep_markdown(results: dict[str, Any]) -> str:
    """``table.md``: one row per cell and controller (the baseline once per horizon, B and K)."""
    config = results["config"]
    failure = f" Failure: {results['failure_definition']}." if results.get("failure_definition") else ""
    lines = [f"Sweep of '{results['scenario']['name']}': {config['trials']} trials per cell, {config['steps']} "
             f"steps, {config['mode']} disturbance, seed {config['seed']}; initial states from "
             f"{results['initial_states_from']}.{failure}", "",
             "| horizon | B | K | margin | controller | success | failures | referee: collisions / min clearance | "
             "mean cost | paired vs SV-MPC: mean diff (higher, n) | fallback steps | solve ms median / p99 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in results["table"]:
        cost = "-" if row["mean_cost_successful"] is None else f"{row['mean_cost_successful']:.3f}"
        paired = row["paired_vs_svmpc"]
        pair_text = "-" if paired is None else (f"{paired['mean_cost_difference']:+.3f} "
                                                 f"({100 * paired['higher_cost_share']:.0f}%, {paired['pairs']})")
        margin = "-" if row["margin"] is None else f"{row['margin']:g}"
        referee = referee_cell(row.get("referee_failures"), row.get("referee_min_clearance"))
        lines.append(f"| {row['horizon']} | {row['disturbance']:g} | {row['mismatch']:g} | {margin} | {row['name']} | "
                     f"{100 * row['success_rate']:.0f}% | {row['failures']} | {referee} | {cost} | {pair_text} | "
                     f"{row['fallback_steps']} | {row['solve_ms']['median']:.2f} / {row['solve_ms']['p99']:.2f} |")
    return "\n".join(lines) + "\n"
