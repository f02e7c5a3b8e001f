"""``svmpc bench mpc``: the per-step solve time of SV-MPC and the baseline on a planar scenario."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import bench_app


@bench_app.command("mpc")
def bench_mpc(
    scenario: str = typer.Option("dubins", "--scenario",
                                 help="Planar scenario TOML, or a shipped scenario's name."),
    rollouts: int = typer.Option(8, "--rollouts", help="Closed-loop rollouts per method and horizon."),
    steps: int = typer.Option(0, "--steps", help="Steps per rollout (0: the task horizon)."),
    horizons: str = typer.Option("10,20,40", "--horizons", help="Planning horizons, comma separated."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the figures as JSON."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    model: str = typer.Option(
        "scenario", "--model",
        help="Node backend(s), comma separated and paired in one run: scenario (its \\[mpc] node_backend), "
             "python, native."),
) -> None:
    """Per-step solve time of SV-MPC and the baseline (median, p95, p99, max)."""
    import json

    from svmpc.atomic_files import write_text_atomic
    from svmpc.cli.option_values import parse_horizons
    from svmpc.cli.output_paths import check_output_file
    from svmpc.config.limits import check_seed, check_steps, check_trials
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.scenarios.shipped import shipped_names, shipped_path
    from svmpc.studies.solve_time import check_models, format_benchmark, run_mpc_benchmark

    chosen = parse_horizons(horizons)
    names = tuple(m.strip() for m in model.split(","))
    check_models(names)
    check_trials(rollouts, "--rollouts")
    check_steps(steps)
    check_seed(seed)
    if json_out is not None:
        check_output_file(json_out, "--json")
    loaded = load_scenario(shipped_path(scenario) if scenario in shipped_names() else Path(scenario))
    vf, _ = resolve_value(loaded, value, cache, log=typer.echo)
    result = run_mpc_benchmark(loaded, vf, chosen, rollouts, steps or None, seed, models=names)
    typer.echo(format_benchmark(result))
    if json_out is not None:
        write_text_atomic(json_out, json.dumps(result, indent=2) + "\n")
