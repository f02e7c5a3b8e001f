"""``svmpc compare``: SV-MPC against the baseline MPC and safety filters, under disturbance and model mismatch."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.app import app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option

DISTURBANCE_HELP = ("Disturbance bounds B1,B2,...: the plant's bound is B x the scenario's [disturbance] table "
                    "(the arm: B rad/s^2 on every joint's acceleration).")
CONTROLLERS_HELP = ("Comma-separated controllers: sv-mpc, baseline, lr-filter, cbf-filter, lr-filter-task, "
                    "cbf-filter-task (the *-task filters wrap the unconstrained task MPC; grid systems only).")


@app.command("compare")
def compare(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (a grid scenario; with --arm, "
                                                                        "an arm scenario, default the shipped one)."),
    arm: bool = typer.Option(False, "--arm", help="Compare on the Kuka iiwa arm (braking value)."),
    trials: int = typer.Option(20, "--trials", help="Seeded initial states per disturbance bound."),
    disturbance: str = typer.Option("0,0.5,1,1.5", "--disturbance", help=DISTURBANCE_HELP),
    mode: str = typer.Option("worst-case", "--mode", help="worst-case, random or constant."),
    mismatch: float = typer.Option(0.0, "--mismatch", help="Model error K (10 % per unit): grid plants' control "
                                                           "box x (1 - 0.1 K); the arm's link masses and inertias x (1 + 0.1 K)."),
    controllers: str = typer.Option(",".join(("sv-mpc", "baseline", "lr-filter", "cbf-filter")), "--controllers",
                                    help=CONTROLLERS_HELP),
    alpha: float = typer.Option(5.0, "--alpha", help="CBF-QP filter's class-K gain alpha (1/s), > 0."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="MPC horizon (default: 20; the arm's scenario's 15)."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the disturbance draws."),
    out: Path = typer.Option(Path("runs/compare"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory (grid scenarios)."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC, the baseline MPC, the least-restrictive and CBF-QP filters: success, cost, smoothness, time."""
    from svmpc.atomic_files import write_json_atomic, write_text_atomic
    from svmpc.errors import ConfigError
    from svmpc.plots.compare_figures import compare_figure
    from svmpc.simulation.disturbance_models import parse_disturbance_levels
    from svmpc.studies.compare_study import CompareConfig, comparison_markdown, parse_controllers

    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_horizon, check_seed, check_trials, resolve_workers

    levels = parse_disturbance_levels(disturbance, "--disturbance")
    chosen = parse_controllers(controllers)
    check_trials(trials)
    check_seed(seed)
    if horizon is not None:
        check_horizon(horizon)
    check_output_dir(out)
    if not arm and scenario is None:
        raise ConfigError("--scenario is required (or --arm for the Kuka arm)")
    jobs = len(chosen) * len(levels) * trials
    if arm:
        if cluster is not None or resume:
            raise ConfigError("--cluster and --resume are for grid scenarios: the arm comparison runs in local "
                              "worker processes and keeps no job record")
        from svmpc.config.kuka_scenario import load_kuka_scenario
        from svmpc.studies.kuka_compare import run_arm_comparison

        loaded = load_kuka_scenario(scenario)
        config = CompareConfig(trials, horizon or loaded.task.planning_horizon, levels, mode, mismatch, chosen,
                               alpha, seed, resolve_workers(workers, jobs, typer.echo))
        typer.echo(f"arm scenario '{loaded.name}': bounds {list(levels)} rad/s^2 ({mode}), mismatch K = "
                   f"{mismatch:g}, {trials} trials x {len(chosen)} controllers per bound, seed {seed}")
        results = run_arm_comparison(loaded, config, log=typer.echo)
    else:
        from svmpc.safety.scenario_value import resolve_value
        from svmpc.scenarios import load_scenario
        from svmpc.studies.compare_study import run_grid_comparison
        from svmpc.studies.scenario_study import ScenarioSource

        loaded = load_scenario(scenario)
        if any(b > 0.0 for b in levels) and not loaded.robust:
            raise ConfigError(f"{scenario}: no [disturbance] table, which defines the unit of --disturbance: "
                              f"use --disturbance 0")
        config = CompareConfig(trials, horizon or 20, levels, mode, mismatch, chosen, alpha, seed,
                               resolve_workers(workers, jobs, typer.echo))
        typer.echo(f"scenario '{loaded.name}': disturbance {loaded.disturbance_description()} x {list(levels)} "
                   f"({mode}), mismatch K = {mismatch:g}, {trials} trials x {len(chosen)} controllers per bound, "
                   f"seed {seed}")
        with batch_executor(cluster, config.workers) as executor:
            _, value_path = resolve_value(loaded, None, cache, log=typer.echo)
            results = run_grid_comparison(ScenarioSource(loaded), str(value_path), config, log=typer.echo,
                                          executor=executor, record=job_record(out, resume))
    out.mkdir(parents=True, exist_ok=True)
    table = comparison_markdown(results)
    write_json_atomic(out / "results.json", results)
    write_text_atomic(out / "table.md", table)
    compare_figure(results, out / "compare.png")
    typer.echo(table)
    typer.echo(f"wrote {out / 'results.json'}, {out / 'table.md'}, {out / 'compare.png'}")
