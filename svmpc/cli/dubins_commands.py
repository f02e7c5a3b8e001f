"""The Dubins-car study's commands: ``svmpc value dubins``, ``svmpc study dubins`` (``svmpc dubins``), ``svmpc bench mpc``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from svmpc.cli.learned_options import (LEARNED, learned_option, minutes_option, samples_option, seed_option,
                                       time_horizon_option, width_option)
from svmpc.cli.verbs import PAPER_PANEL, SYSTEMS_PANEL, app, bench_app, study_app, value_app
from svmpc.cli.planner_options import (api_key_env_option, clearance_option, model_option, planner_timeout_option,
                                       planner_url_option, route_option, task_timeout_option)
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option


@value_app.command("dubins", rich_help_panel=SYSTEMS_PANEL)
def value_dubins(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .npz (default: the cache the main job reuses)."),
    allow_unconverged: bool = typer.Option(
        False, "--allow-unconverged", help="Save even if the residual is above tolerance (marked converged=false)."
    ),
    learned: bool = learned_option(),
    minutes: float = minutes_option(),
    seed: int = seed_option(),
    width: int = width_option(),
    samples: int = samples_option(),
    time_horizon: float = time_horizon_option(),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Grid value cache of --learned's comparison.",
                               rich_help_panel=LEARNED),
) -> None:
    """Compute the converged HJ safety value function of a Dubins-car scenario (or --learned: a DeepReach value)."""
    if learned:
        from svmpc.cli.learned_commands import learned_dubins_value

        learned_dubins_value(minutes, seed, width, samples, out, scenario, cache, time_horizon)
        return
    from svmpc.config import load_dubins_scenario
    from svmpc.safety.dubins_value import cached_value_path, compute_dubins_value
    from svmpc.safety.value_artifact import save_value_function

    from svmpc.cli.output_paths import check_output_file

    loaded = load_dubins_scenario(scenario)
    target = check_output_file(out or cached_value_path(loaded))  # before the computation, not after it
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}), grid {loaded.value_grid.shape}, "
               f"accuracy '{loaded.value_grid.accuracy}'")

    def report(result) -> None:
        line = result.summary()
        if not result.converged:
            typer.secho(f"WARNING: {line}", fg=typer.colors.RED, bold=True, err=True)
        else:
            typer.echo(line)

    vf = compute_dubins_value(loaded, progress=True, allow_unconverged=allow_unconverged, report_to=report)
    path = save_value_function(vf, target)
    typer.echo(f"saved {path}")


def _parse_start(text: str) -> tuple[float, ...]:
    import math

    from svmpc.errors import ConfigError

    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(f"--start: expected x,y,theta,v (4 numbers), got {text!r}") from None
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--start: expected 4 finite numbers x,y,theta,v, got {text!r}")
    return values


def _run_task(scenario: Optional[Path], task: Optional[Path], command: Optional[str], start: Optional[str],
              horizon: int, steps: int, seed: int, out: Path, cache: Path, value_file: Optional[Path],
              timeout: Optional[float], route: bool, clearance: float, planner: Any = None) -> None:
    """SV-MPC and the baseline on a task file or a command, each until done or timed out.

    ``planner`` (the checked --planner-url options, a :class:`~svmpc.cli.planner_options.PlannerOptions`)
    sends the command to a language model instead of the landmark rules."""
    import numpy as np

    from svmpc.cli.task_run_output import check_timeout, read_task, run_task_and_report
    from svmpc.config import load_dubins_scenario
    from svmpc.errors import ConfigError
    from svmpc.safety.dubins_value import resolve_dubins_value
    from svmpc.studies.dubins_methods import generic_scenario
    from svmpc.studies.dubins_study import draw_initial_states

    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_horizon, check_seed, check_steps

    if task is not None and command is not None:
        raise ConfigError("give either --task or --command, not both")
    check_horizon(horizon, "--task-horizon")
    check_steps(steps, "--task-steps")
    check_seed(seed)
    check_output_dir(out)
    check_timeout(timeout)
    if steps and timeout is not None:
        raise ConfigError("give either --task-steps or --timeout, not both")
    client = None
    if planner is not None:
        from svmpc.tasks import task_spec_schema

        client = planner.client(task_spec_schema())
    loaded = load_dubins_scenario(scenario)
    spec = read_task(task, command, loaded.landmark_positions()) if client is None else None
    given_start = np.array(_parse_start(start)) if start else None
    vf, _ = resolve_dubins_value(loaded, value_file, cache, log=typer.echo)
    x0 = given_start if given_start is not None else draw_initial_states(loaded, vf, 1, seed)[0]
    limit = steps * loaded.task.time_step if steps else timeout
    record = {"command": command, "task_file": str(task) if task else None, "seed": seed,
              "steps": steps or None}
    if client is not None:
        from svmpc.cli.planner_run_output import run_planner_task_and_report

        run_planner_task_and_report(loaded, generic_scenario(loaded), vf, client, command, x0, horizon, limit,
                                    planner.timeout, route, clearance, out, record, planner.record(client))
        return
    run_task_and_report(generic_scenario(loaded), vf, spec, x0, horizon, limit, route, clearance, out, record)


TASK = "Task rollout (--task, --command)"


@app.command("dubins", rich_help_panel=PAPER_PANEL)
@study_app.command("dubins", rich_help_panel=SYSTEMS_PANEL)
def dubins(
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Dubins-study TOML (default: the shipped one)."),
    trials: int = typer.Option(100, "--trials", help="Random initial states (the paper: 100)."),
    horizons: str = typer.Option("10,20,40", "--horizons", help="Planning horizons, comma separated."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: one per core)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    out: Path = typer.Option(Path("runs/dubins"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    value: Optional[Path] = typer.Option(None, "--value", help="Value file instead of the cache."),
    task: Optional[Path] = typer.Option(None, "--task", help="Task file (docs/tasks.md): one rollout per method.",
                                        rich_help_panel=TASK),
    command: Optional[str] = typer.Option(None, "--command", help='Command naming landmarks ("go to the dock").',
                                          rich_help_panel=TASK),
    start: Optional[str] = typer.Option(None, "--start", help="Initial state x,y,theta,v (default: seeded).",
                                        rich_help_panel=TASK),
    task_horizon: int = typer.Option(20, "--task-horizon", help="Planning horizon of the rollout.",
                                     rich_help_panel=TASK),
    task_steps: int = typer.Option(0, "--task-steps", help="Stop after N steps (0: until done or --timeout).",
                                   rich_help_panel=TASK, show_default=False),
    timeout: Optional[float] = task_timeout_option(TASK),
    route: bool = route_option(TASK),
    clearance: float = clearance_option(TASK),
    planner_url: Optional[str] = planner_url_option(TASK),
    model: Optional[str] = model_option(TASK),
    api_key_env: Optional[str] = api_key_env_option(TASK),
    planner_timeout: float = planner_timeout_option(TASK),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """Reproduce the Dubins-car study (the paper's Table I and Figure 1), or run one task (--task/--command)."""
    from svmpc.cli.planner_options import planner_options

    planner = planner_options(planner_url, model, api_key_env, planner_timeout, command)
    if task is not None or command is not None or planner is not None:
        _run_task(scenario, task, command, start, task_horizon, task_steps, seed, out, cache, value, timeout, route,
                  clearance, planner)
        return

    from rich.console import Console
    from rich.table import Table

    from svmpc.config import load_dubins_scenario
    from svmpc.plots.dubins_figures import rollouts_figure
    from svmpc.safety.dubins_value import resolve_dubins_value
    from svmpc.studies.dubins_figure_data import example_rollouts, pick_example_trial, rollouts_of
    from svmpc.studies.dubins_methods import study_methods
    from svmpc.studies.dubins_report import shows_paper_column, table_rows, write_results
    from svmpc.studies.dubins_study import REFERENCE, DubinsStudyConfig, run_dubins_study

    from svmpc.cli.option_values import parse_horizons
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_seed, check_trials, resolve_workers

    chosen = parse_horizons(horizons)
    check_trials(trials)
    check_seed(seed)
    check_output_dir(out)
    loaded = load_dubins_scenario(scenario)
    config = DubinsStudyConfig(trials=trials, horizons=chosen, seed=seed,
                               workers=resolve_workers(workers, 2 * len(chosen) * trials, typer.echo))
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}); {config.trials} trials x "
               f"{2 * len(config.horizons)} methods, seed {config.seed}, {config.workers} workers")
    with batch_executor(cluster, config.workers) as executor:
        vf, value_path = resolve_dubins_value(loaded, value, cache, log=typer.echo)
        results, outcomes = run_dubins_study(loaded, value_path, config, log=typer.echo, executor=executor,
                                             record=job_record(out, resume))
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
             "Fallback steps", "Rejected-plan trials"] + (["Paper"] if shows_paper_column(results) else [])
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
    value: Optional[Path] = typer.Option(
        None, "--value", help="Value-function file (svmpc value dubins --out FILE) to use instead of the cache."),
    model: str = typer.Option(
        "generic", "--model",
        help="MPC model(s), comma separated and paired in one run: generic (the scenario's node backend), "
             "python or native (that node backend), hand-written; both = generic,hand-written."),
) -> None:
    """Per-step solve time of SV-MPC and the baseline (median, p95, p99, max)."""
    import json

    from svmpc.config import load_dubins_scenario
    from svmpc.safety.dubins_value import resolve_dubins_value
    from svmpc.atomic_files import write_text_atomic
    from svmpc.studies.dubins_solve_time import format_benchmark, run_mpc_benchmark

    from svmpc.cli.option_values import parse_horizons
    from svmpc.cli.output_paths import check_output_file
    from svmpc.config.limits import check_seed, check_steps, check_trials
    from svmpc.errors import ConfigError

    from svmpc.studies.dubins_methods import MODELS

    chosen = parse_horizons(horizons)
    names = ("generic", "hand-written") if model == "both" else tuple(m.strip() for m in model.split(","))
    if not names or any(m not in MODELS for m in names) or len(set(names)) != len(names):
        raise ConfigError(f"--model: expected distinct names among {', '.join(MODELS)} (or both), got {model!r}")
    check_trials(rollouts, "--rollouts")
    check_steps(steps)
    check_seed(seed)
    if json_out is not None:
        check_output_file(json_out, "--json")
    loaded = load_dubins_scenario(scenario)
    vf, _ = resolve_dubins_value(loaded, value, cache, log=typer.echo)

    result = run_mpc_benchmark(loaded, vf, chosen, rollouts, steps or None, seed, models=names)
    typer.echo(format_benchmark(result))
    if json_out is not None:
        write_text_atomic(json_out, json.dumps(result, indent=2) + "\n")
