"""Commands of the Dubins-car study: ``svmpc value dubins`` and ``svmpc dubins``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.app import app, bench_app, value_app


@value_app.command("dubins")
def value_dubins(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .npz (default: the cache the main job reuses)."),
    allow_unconverged: bool = typer.Option(
        False, "--allow-unconverged", help="Save even if the residual is above tolerance (marked converged=false)."
    ),
) -> None:
    """Compute the converged HJ safety value function of a Dubins-car scenario."""
    from svmpc.config import load_dubins_scenario
    from svmpc.safety.dubins_value import cached_value_path, compute_dubins_value
    from svmpc.safety.value_artifact import save_value_function

    loaded = load_dubins_scenario(scenario)
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}), grid {loaded.value_grid.shape}, "
               f"accuracy '{loaded.value_grid.accuracy}'")

    def report(result) -> None:
        line = result.summary()
        if not result.converged:
            typer.secho(f"WARNING: {line}", fg=typer.colors.RED, bold=True, err=True)
        else:
            typer.echo(line)

    vf = compute_dubins_value(loaded, progress=True, allow_unconverged=allow_unconverged, report_to=report)
    path = save_value_function(vf, out or cached_value_path(loaded))
    typer.echo(f"saved {path}")


def _parse_horizons(text: str) -> tuple[int, ...]:
    from svmpc.errors import ConfigError

    try:
        horizons = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise ConfigError(f"--horizons: expected comma-separated integers, got {text!r}") from None
    if not horizons:
        raise ConfigError("--horizons: give at least one horizon")
    return horizons


@app.command("dubins")
def dubins(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    trials: int = typer.Option(100, "--trials", help="Number of random initial states (the paper: 100)."),
    horizons: str = typer.Option("10,20,40", "--horizons", help="Planning horizons, comma separated."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    out: Path = typer.Option(Path("runs/dubins"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
) -> None:
    """Reproduce the Dubins-car study (the paper's Table I and Figure 1)."""
    import os

    from rich.console import Console
    from rich.table import Table

    from svmpc.config import load_dubins_scenario
    from svmpc.plots.dubins_figures import rollouts_figure
    from svmpc.safety.dubins_value import cached_value_path, load_or_compute_dubins_value
    from svmpc.studies.dubins_figure_data import example_rollouts, pick_example_trial, rollouts_of
    from svmpc.studies.dubins_methods import study_methods
    from svmpc.studies.dubins_report import table_rows, write_results
    from svmpc.studies.dubins_study import REFERENCE, DubinsStudyConfig, run_dubins_study

    loaded = load_dubins_scenario(scenario)
    config = DubinsStudyConfig(trials=trials, horizons=_parse_horizons(horizons), seed=seed,
                               workers=workers or (os.cpu_count() or 1))
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}); {config.trials} trials x "
               f"{2 * len(config.horizons)} methods, seed {config.seed}, {config.workers} workers")
    vf = load_or_compute_dubins_value(loaded, cache, progress=True, log=typer.echo)
    results, outcomes = run_dubins_study(loaded, cached_value_path(loaded, cache), config, log=typer.echo)
    json_path, table_path = write_results(results, out)
    names = {m.key: m.name for m in study_methods(config.horizons)}
    example = pick_example_trial(outcomes, REFERENCE.key)
    shortest = min(config.horizons)
    shown = [f"svmpc-{shortest}", f"baseline-{shortest}"]  # the baseline is most myopic there
    figure_path = out / "rollouts.png"
    rollouts_figure(loaded, vf, example_rollouts(outcomes, example), example, rollouts_of(outcomes, shown),
                    names, figure_path)
    header, rows = table_rows(results)
    short = ["Method", "Success", f"Higher cost than {REFERENCE.name}", "Mean cost", "Solve ms med/p95",
             "Fallback steps", "Rejected-plan trials", "Paper"]
    table = Table(title=f"Dubins study ({config.trials} trials, seed {config.seed})")
    for column in short:
        table.add_column(column)
    for row in rows:
        table.add_row(*row)
    Console().print(table)
    typer.echo(f"wrote {json_path}, {table_path}, {figure_path}")


@bench_app.command("mpc")
def bench_mpc(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    rollouts: int = typer.Option(8, "--rollouts", help="Closed-loop rollouts per method and horizon."),
    steps: int = typer.Option(0, "--steps", help="Steps per rollout (0: the task horizon)."),
    horizons: str = typer.Option("10,20,40", "--horizons", help="Planning horizons, comma separated."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the figures as JSON."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
) -> None:
    """Per-step solve time of SV-MPC and the baseline (median, p95, p99, max)."""
    import json

    from svmpc.config import load_dubins_scenario
    from svmpc.safety.dubins_value import load_or_compute_dubins_value
    from svmpc.studies.dubins_report import write_text_atomic
    from svmpc.studies.dubins_solve_time import format_benchmark, run_mpc_benchmark

    loaded = load_dubins_scenario(scenario)
    vf = load_or_compute_dubins_value(loaded, cache, progress=True, log=typer.echo)
    result = run_mpc_benchmark(loaded, vf, _parse_horizons(horizons), rollouts, steps or None, seed)
    typer.echo(format_benchmark(result))
    if json_out is not None:
        write_text_atomic(json_out, json.dumps(result, indent=2) + "\n")
