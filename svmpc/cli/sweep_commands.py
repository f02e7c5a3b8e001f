"""``svmpc sweep --scenario F``: the study over a grid: a planar file's horizons, disturbance bounds and model
mismatch (:mod:`svmpc.studies.scenario_sweep`), an arm file's horizons and value margins
(:mod:`svmpc.studies.arm_sweep`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import sweep_app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.option_values import check_run_options, parse_sweep_grid
from svmpc.cli.output_paths import write_results

GRID_HELP = ("NAME=V1,V2,... items: horizon (MPC steps), disturbance (B x the \\[disturbance] table), mismatch "
             "(K: control box x (1 - 0.1 K)); e.g. 'horizon=10,20 disturbance=0,0.1' (docs/scale.md).")


@sweep_app.command("planar", hidden=True)  # reached as 'svmpc sweep --scenario F' for a [system] file
def sweep(
    scenario: Path = typer.Option(..., "--scenario", help="Planar scenario TOML (examples/*.toml)."),
    grid: str = typer.Option(..., "--grid", help=GRID_HELP),
    trials: int = typer.Option(20, "--trials", help="Seeded initial states, the same in every cell."),
    mode: str = typer.Option("worst-case", "--mode", help="Disturbance: worst-case, random or constant."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the disturbance draws."),
    out: Path = typer.Option(Path("runs/sweep"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC against the baseline in every cell of a parameter grid: results.json, table.md, sweep.png."""
    from svmpc.errors import ConfigError
    from svmpc.plots.sweep_figures import sweep_figure
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.scenario_study import ScenarioSource
    from svmpc.studies.scenario_sweep import SWEEP_CONTROLLERS, SweepConfig, run_sweep, sweep_markdown

    from svmpc.config.limits import resolve_workers

    cells = parse_sweep_grid(grid)
    check_run_options(out, trials=trials, seed=seed)
    loaded = load_scenario(scenario)
    if any(b > 0.0 for b in cells.disturbances) and not loaded.robust:
        raise ConfigError(f"{scenario}: no [disturbance] table, which defines the unit of --grid disturbance: "
                          f"sweep disturbance=0 only")
    count = len(cells.cells())
    config = SweepConfig(cells, trials, mode, seed,
                         resolve_workers(workers, count * len(SWEEP_CONTROLLERS) * trials, typer.echo))
    typer.echo(f"scenario '{loaded.name}': {count} cells ({grid.strip()}) x {len(SWEEP_CONTROLLERS)} methods x "
               f"{trials} trials, {mode} disturbance, seed {seed}")
    with batch_executor(cluster, config.workers) as executor:
        _, value_path = resolve_value(loaded, value, cache, log=typer.echo)
        results = run_sweep(ScenarioSource(loaded), str(value_path), config, log=typer.echo, executor=executor,
                            record=job_record(out, resume))
    write_results(out, results, sweep_markdown(results), sweep_figure, "sweep.png")


ARM_GRID_HELP = ("NAME=V1,V2,... items: horizon (MPC steps), margin (SV-MPC's V_b(x_h) >= margin, m); "
                 "e.g. 'horizon=10,15,20 margin=0,0.01'.")


@sweep_app.command("arm", hidden=True)  # reached as 'svmpc sweep --scenario F' for a [robot] file
def sweep_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    grid: str = typer.Option("horizon=10,15,20", "--grid", help=ARM_GRID_HELP),
    trials: int = typer.Option(10, "--trials", help="Seeded initial states, the same in every cell."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Shorten the task to N MPC steps."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    out: Path = typer.Option(Path("runs/sweep"), "--out", help="Output directory."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC against the baseline in every cell of a horizon x margin grid: results.json, table.md, sweep.png;
    the rollouts on the local pool or Ray (--cluster), recorded in OUT/jobs.jsonl (--resume skips the finished
    ones)."""
    from svmpc.plots.arm_sweep_figures import arm_sweep_figure
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.studies.arm_compare import arm_run_scenario
    from svmpc.studies.arm_sweep import ArmSweepConfig, arm_sweep_markdown, parse_arm_sweep_grid, run_arm_sweep

    from svmpc.config.limits import resolve_workers

    cells = parse_arm_sweep_grid(grid)
    check_run_options(out, trials=trials, seed=seed, steps=steps)
    loaded = arm_run_scenario(load_arm_scenario(scenario), steps=steps)
    rollouts = len(cells.horizons) * (len(cells.margins) + 1) * trials
    config = ArmSweepConfig(cells, trials, seed, resolve_workers(workers, rollouts, typer.echo))
    typer.echo(f"arm scenario '{loaded.name}': {len(cells.cells())} cells ({grid.strip()}), {trials} trials, "
               f"{rollouts} rollouts of {loaded.task.steps} steps, seed {seed}")
    with batch_executor(cluster, config.workers) as executor:
        results = run_arm_sweep(loaded, config, log=typer.echo, executor=executor, record=job_record(out, resume))
    write_results(out, results, arm_sweep_markdown(results), arm_sweep_figure, "sweep.png")
