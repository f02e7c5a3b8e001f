"""``svmpc sweep --scenario F``: the planar scenario study over a grid of horizons, disturbance bounds and model mismatch."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import sweep_app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option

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
    from svmpc.atomic_files import write_json_atomic, write_text_atomic
    from svmpc.errors import ConfigError
    from svmpc.plots.sweep_figures import sweep_figure
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.scenario_study import ScenarioSource
    from svmpc.studies.scenario_sweep import SWEEP_CONTROLLERS, SweepConfig, run_sweep, sweep_markdown

    from svmpc.cli.option_values import parse_sweep_grid
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_seed, check_trials, resolve_workers

    cells = parse_sweep_grid(grid)
    check_trials(trials)
    check_seed(seed)
    check_output_dir(out)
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
    table = sweep_markdown(results)
    write_json_atomic(out / "results.json", results)
    write_text_atomic(out / "table.md", table)
    sweep_figure(results, out / "sweep.png")
    typer.echo(table)
    typer.echo(f"wrote {out / 'results.json'}, {out / 'table.md'}, {out / 'sweep.png'}")
