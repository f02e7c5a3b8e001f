"""``svmpc sweep --scenario F``: SV-MPC against the baseline over a grid of horizons, disturbance bounds, model
mismatch and value margins, on a planar or an arm file (one engine: :mod:`svmpc.studies.scenario_sweep`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

import typer

from svmpc.cli.verbs import sweep_app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.option_values import check_run_options, parse_sweep_grid
from svmpc.cli.output_paths import write_results
from svmpc.cli.verify_commands import certify_option, ensure_certified

GRID_HELP = ("NAME=V1,V2,... items: horizon (MPC steps), disturbance (B: x the \\[disturbance] table; on an arm "
             "B rad/s^2 per joint), mismatch (K: control box x (1 - 0.1 K); on an arm masses x (1 + 0.1 K)), "
             "margin (SV-MPC's V(x_h) >= m); e.g. 'horizon=10,20 disturbance=0,0.1' (docs/scale.md).")


def _run(out: Path, grid: str, trials: int, mode: str, workers: int, seed: int, cluster: Optional[str],
         resume: bool, name: str, setup_of: Callable[[Any], Any]) -> None:
    """The sweep of ``setup_of(bench config)``'s system: checks, the batch, results.json, table.md, sweep.png."""
    from svmpc.config.limits import resolve_workers
    from svmpc.plots.sweep_figures import sweep_figure
    from svmpc.studies.scenario_sweep import SweepConfig, cell_controllers, run_sweep, sweep_markdown

    cells = parse_sweep_grid(grid)
    check_run_options(out, trials=trials, seed=seed)
    rollouts = sum(len(cell_controllers(cells, cell)) for cell in cells.cells()) * trials
    config = SweepConfig(cells, trials, mode, seed, resolve_workers(workers, rollouts, typer.echo))
    typer.echo(f"{name}: {len(cells.cells())} cells ({grid.strip()}), {trials} trials, {rollouts} rollouts, "
               f"{mode} disturbance, seed {seed}")
    with batch_executor(cluster, config.workers) as executor:
        results = run_sweep(setup_of(config.bench_config()), config, log=typer.echo, executor=executor,
                            record=job_record(out, resume))
    write_results(out, results, sweep_markdown(results), sweep_figure, "sweep.png")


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
    certify: bool = certify_option(),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC against the baseline in every cell of a parameter grid: results.json, table.md, sweep.png."""
    from svmpc.errors import ConfigError
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.compare_study import grid_comparison_setup
    from svmpc.studies.scenario_study import ScenarioSource

    loaded = load_scenario(scenario).refuse_mover("sweep")
    if any(b > 0.0 for b in parse_sweep_grid(grid).disturbances) and not loaded.robust:
        raise ConfigError(f"{scenario}: no [disturbance] table, which defines the unit of --grid disturbance: "
                          f"sweep disturbance=0 only")

    def setup_of(config: Any) -> Any:
        vf, value_path = resolve_value(loaded, value, cache, log=typer.echo)
        if certify:
            ensure_certified(loaded, vf, value_path)
        return grid_comparison_setup(ScenarioSource(loaded), str(value_path), config)

    _run(out, grid, trials, mode, workers, seed, cluster, resume, f"scenario '{loaded.name}'", setup_of)


@sweep_app.command("arm", hidden=True)  # reached as 'svmpc sweep --scenario F' for a [robot] file
def sweep_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    grid: str = typer.Option("horizon=10,15,20", "--grid", help=GRID_HELP),
    trials: int = typer.Option(10, "--trials", help="Seeded initial states, the same in every cell."),
    mode: str = typer.Option("worst-case", "--mode", help="Disturbance: worst-case, random or constant."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Shorten the task to N MPC steps."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the disturbance draws."),
    out: Path = typer.Option(Path("runs/sweep"), "--out", help="Output directory."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC against the baseline in every cell of a parameter grid: results.json, table.md, sweep.png;
    the rollouts on the local pool or Ray (--cluster), recorded in OUT/jobs.jsonl (--resume skips the finished
    ones)."""
    from svmpc.config.limits import check_steps
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.studies.arm_compare import arm_comparison_setup, arm_run_scenario

    if steps is not None:
        check_steps(steps, allow_zero=False)
    loaded = arm_run_scenario(load_arm_scenario(scenario), steps=steps)
    _run(out, grid, trials, mode, workers, seed, cluster, resume,
         f"arm scenario '{loaded.name}' ({loaded.task.steps} steps)", lambda config: arm_comparison_setup(loaded, config))
