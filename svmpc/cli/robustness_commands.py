"""``svmpc robustness --scenario F``: robust value vs nominal value vs baseline under disturbance."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.app import app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option

SCALES_HELP = "Disturbance scales: the plant's bound is scale x the scenario's [disturbance] bound."


@app.command("robustness")
def robustness(
    scenario: Path = typer.Option(..., "--scenario", help="Scenario TOML with a [disturbance] table."),
    trials: int = typer.Option(30, "--trials", help="Seeded initial states per scale."),
    horizon: int = typer.Option(20, "--horizon", help="MPC planning horizon (steps)."),
    scales: str = typer.Option("0,0.5,1,1.5", "--scales", help=SCALES_HELP),
    mode: str = typer.Option("worst-case", "--mode", help="worst-case, random or constant."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the disturbance draws."),
    out: Path = typer.Option(Path("runs/robustness"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC with the robust value against the nominal value and the baseline, under bounded disturbances."""
    from svmpc.atomic_files import write_json_atomic, write_text_atomic
    from svmpc.errors import ConfigError
    from svmpc.plots.robustness_figures import robustness_figure
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.simulation.disturbance_models import parse_disturbance_levels
    from svmpc.studies.robustness_study import RobustnessConfig, robustness_table_markdown, run_robustness_study
    from svmpc.studies.scenario_study import ScenarioSource

    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_horizon, check_seed, check_trials, resolve_workers

    chosen = parse_disturbance_levels(scales, "--scales")
    check_trials(trials)
    check_seed(seed)
    check_horizon(horizon)
    check_output_dir(out)
    loaded = load_scenario(scenario)
    if not loaded.robust:
        raise ConfigError(f"{scenario}: no [disturbance] table (or every bound is 0): nothing to be robust to")
    config = RobustnessConfig(trials=trials, horizon=horizon, scales=chosen, mode=mode, seed=seed,
                              workers=resolve_workers(workers, 3 * len(chosen) * trials, typer.echo))
    typer.echo(f"scenario '{loaded.name}': disturbance {loaded.disturbance_description()}, {config.mode}, scales "
               f"{list(config.scales)}, {config.trials} trials x 3 controllers per scale, seed {config.seed}")
    with batch_executor(cluster, config.workers) as executor:
        _, robust_path = resolve_value(loaded, None, cache, log=lambda line: typer.echo(f"robust {line}"))
        _, nominal_path = resolve_value(loaded.nominal(), None, cache,
                                        log=lambda line: typer.echo(f"nominal {line}"))
        results = run_robustness_study(ScenarioSource(loaded), str(robust_path), str(nominal_path), config,
                                       log=typer.echo, executor=executor, record=job_record(out, resume))
    out.mkdir(parents=True, exist_ok=True)
    table = robustness_table_markdown(results)
    write_json_atomic(out / "results.json", results)
    write_text_atomic(out / "table.md", table)
    robustness_figure(results, out / "robustness.png")
    typer.echo(table)
    typer.echo(f"wrote {out / 'results.json'}, {out / 'table.md'}, {out / 'robustness.png'}")
