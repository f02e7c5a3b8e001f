"""Planar scenario files: ``svmpc value|run|study --scenario F`` and ``svmpc bench soundness --scenario F``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.learned_options import (learned_option, minutes_option, samples_option, seed_option,
                                       time_horizon_option, width_option)
from svmpc.cli.verbs import bench_app, run_app, study_app, value_app
from svmpc.cli.verify_commands import certify_option, ensure_certified
from svmpc.cli.planner_options import (api_key_env_option, clearance_option, model_option, planner_timeout_option,
                                       planner_url_option, route_option, task_timeout_option)
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.value_devices import coordinator_option, devices_option, process_id_option, processes_option

TASK = "Task rollout (--task, --command)"
SCENARIO_HELP = "Planar scenario TOML (examples/*.toml; docs/custom_systems.md)."


@value_app.command("planar", hidden=True)  # reached as 'svmpc value --scenario F' for a [system] file
def value_scenario(
    scenario: Path = typer.Option(..., "--scenario", help=SCENARIO_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .npz (default: the cache run/study reuse)."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    allow_unconverged: bool = typer.Option(False, "--allow-unconverged",
                                           help="Save even if the residual is above tolerance."),
    learned: bool = learned_option(),
    minutes: float = minutes_option(),
    seed: int = seed_option(),
    width: int = width_option(),
    samples: int = samples_option(),
    time_horizon: float = time_horizon_option(),
    resolution_check: bool = typer.Option(
        False, "--resolution-check",
        help="Also solve on the grid of half the nodes and say whether the zero level is resolved "
             "(docs/value_function.md); exit status 3 when it is not."),
    devices: Optional[int] = devices_option(),
    coordinator: Optional[str] = coordinator_option(),
    processes: int = processes_option(),
    process_id: int = process_id_option(),
) -> None:
    """Compute the converged HJ safety value function of a planar scenario (or --learned: a DeepReach value)."""
    if learned and resolution_check:
        from svmpc.errors import ConfigError

        raise ConfigError("--resolution-check compares grid values; a --learned value has no grid")
    if learned:
        if devices is not None or coordinator is not None or processes != 1:
            from svmpc.errors import ConfigError

            raise ConfigError("--devices and the multi-process options shard the grid solve; --learned trains on "
                              "one device")
        from svmpc.cli.learned_commands import learned_scenario_value

        learned_scenario_value(minutes, seed, width, samples, out, scenario, cache, time_horizon)
        return
    from svmpc.cli.value_devices import prepare_devices

    count = prepare_devices(scenario, devices, coordinator, processes, process_id)  # before JAX starts
    from svmpc.safety.scenario_value import cached_value_path, compute_value
    from svmpc.safety.value_artifact import save_value_function
    from svmpc.scenarios import load_scenario

    from svmpc.cli.output_paths import check_output_file

    loaded = load_scenario(scenario)
    target = check_output_file(out or cached_value_path(loaded, cache))  # before the computation
    if count > 1:
        from svmpc.safety.grid_sharding import check_devices_divide

        check_devices_divide(loaded.value_grid.shape, count, "--devices", loaded.system.state_names[0])
    lead = process_id == 0  # of a multi-process solve, process 0 reports and saves
    sharded = f", sharded over {count} devices" + (f" in {processes} processes" if processes > 1 else "") \
        if count > 1 else ""
    if lead:
        typer.echo(f"scenario '{loaded.name}' ({loaded.source}): system {loaded.system.name}, "
                   f"grid {list(loaded.value_grid.shape)}, accuracy '{loaded.value_grid.accuracy}'{sharded}")

    def report(result) -> None:
        line = result.summary()
        if not lead:
            return
        typer.secho(f"WARNING: {line}", fg=typer.colors.RED, bold=True, err=True) if not result.converged \
            else typer.echo(line)

    vf = compute_value(loaded, progress=lead, allow_unconverged=allow_unconverged, report_to=report,
                       devices=count if devices is not None else None)
    if not lead:
        typer.echo(f"process {process_id} of {processes}: done (process 0 saves the value)")
        return
    path = save_value_function(vf, target)
    typer.echo(f"saved {path}")
    if resolution_check:
        from svmpc.safety.resolution_check import compare_resolutions

        verdict = compare_resolutions(loaded, vf)
        if not verdict.resolved:
            typer.secho(f"WARNING: {verdict.summary()}", fg=typer.colors.RED, bold=True, err=True)
            raise typer.Exit(3)
        typer.echo(verdict.summary())


def _parse_state(text: str, size: int) -> tuple[float, ...]:
    import math

    from svmpc.errors import ConfigError

    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(f"--start: expected {size} comma-separated numbers, got {text!r}") from None
    if len(values) != size or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--start: expected {size} finite numbers, got {text!r}")
    return values


@run_app.command("planar", hidden=True)  # 'svmpc run --scenario F'
def run(
    scenario: Path = typer.Option(..., "--scenario", help=SCENARIO_HELP),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    start: Optional[str] = typer.Option(None, "--start", help="Initial state, comma separated (default: seeded, safe)."),
    horizon: int = typer.Option(20, "--horizon", help="Planning horizon (steps)."),
    steps: int = typer.Option(0, "--steps", help="Steps to simulate (0: the task's duration)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial state."),
    out: Path = typer.Option(Path("runs/run"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    task: Optional[Path] = typer.Option(None, "--task", help="Task file (docs/tasks.md): run it until done.",
                                        rich_help_panel=TASK),
    command: Optional[str] = typer.Option(None, "--command", help='Command naming landmarks ("go to the dock").',
                                          rich_help_panel=TASK),
    timeout: Optional[float] = task_timeout_option(TASK),
    route: bool = route_option(TASK),
    clearance: float = clearance_option(TASK),
    planner_url: Optional[str] = planner_url_option(TASK),
    model: Optional[str] = model_option(TASK),
    api_key_env: Optional[str] = api_key_env_option(TASK),
    planner_timeout: float = planner_timeout_option(TASK),
) -> None:
    """One rollout of SV-MPC and of the baseline from the same state: rollout.json, rollout.png (or a task:
    --task F, --command TEXT, through a language model with --planner-url)."""
    import json

    import numpy as np

    from svmpc.atomic_files import write_text_atomic
    from svmpc.errors import ConfigError
    from svmpc.plots.scenario_figures import single_rollout_figure
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.scenario_study import Method, draw_initial_states, run_rollout

    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.planner_options import planner_options
    from svmpc.config.limits import check_horizon, check_seed, check_steps

    check_horizon(horizon)
    check_steps(steps)
    check_seed(seed)
    check_output_dir(out)
    if task is not None and command is not None:
        raise ConfigError("give either --task or --command, not both")
    planner = planner_options(planner_url, model, api_key_env, planner_timeout, command)
    loaded = load_scenario(scenario).refuse_mover("run")
    spec = client = None
    if task is not None or command is not None:
        from svmpc.cli.task_run_output import check_timeout, read_task
        from svmpc.tasks.task_spec import MAX_TIMEOUT

        check_timeout(timeout, MAX_TIMEOUT)
        if steps and timeout is not None:
            raise ConfigError("give either --steps or --timeout, not both")
        if planner is None:
            spec = read_task(task, command, loaded.landmark_positions())
        else:
            from svmpc.tasks import task_spec_schema

            client = planner.client(task_spec_schema())
    given = loaded.check_state(_parse_state(start, loaded.system.state_dim)) if start else None  # before the value
    vf, _ = resolve_value(loaded, value, cache, log=typer.echo)
    x0 = given if given is not None else draw_initial_states(loaded, vf, 1, seed)[0]
    if spec is not None or client is not None:
        limit = steps * loaded.task.time_step if steps else timeout
        record = {"scenario": loaded.to_dict(), "command": command, "task_file": str(task) if task else None,
                  "seed": seed, "steps": steps or None}
        if client is not None:
            from svmpc.cli.planner_run_output import run_planner_task_and_report

            run_planner_task_and_report(loaded, vf, client, command, x0, horizon, limit, planner.timeout,
                                        route, clearance, out, record, planner.record(client))
            return
        from svmpc.cli.task_run_output import run_task_and_report

        run_task_and_report(loaded, vf, spec, x0, horizon, limit, route, clearance, out, record)
        return
    level = float(vf.values_at(x0[None, :], extrapolate=True)[0])
    typer.echo(f"start {np.round(x0, 3).tolist()}, V_s = {level:.3f}"
               + ("" if level >= 0.0 else " (outside the safe set: no safety guarantee)"))
    count = steps or loaded.task.steps
    runs, summary = {}, {}
    for method in (Method(True, horizon), Method(False, horizon)):
        result = run_rollout(loaded, vf, x0, horizon, count, method.uses_value)
        times = np.array([r.solve_time for r in result.records]) * 1e3
        runs[method.key] = (result.states, result.failed)
        summary[method.key] = {"failed": result.failed, "failure_step": result.failure_step,
                               "min_margin": result.min_margin, "cost": result.cost,
                               "fallback_steps": result.fallback_count,
                               "solve_ms_median": float(np.median(times)) if times.size else 0.0,
                               "states": result.states.tolist()}
        typer.echo(f"{method.name}: {'FAILED at step ' + str(result.failure_step) if result.failed else 'safe'}, "
                   f"min margin {result.min_margin:.3f}, cost {result.cost:.3f}, "
                   f"{result.fallback_count} fallback steps, median solve {summary[method.key]['solve_ms_median']:.2f} ms")
    out.mkdir(parents=True, exist_ok=True)
    figure = out / "rollout.png"
    single_rollout_figure(loaded, vf, runs, f"{loaded.name}: start V_s = {level:.3f}, horizon {horizon}", figure)
    record = {"scenario": loaded.to_dict(), "initial_state": x0.tolist(), "initial_value": level,
              "horizon": horizon, "steps": count, "seed": seed, "methods": summary}
    write_text_atomic(out / "rollout.json", json.dumps(record, indent=1) + "\n")
    typer.echo(f"wrote {figure}, {out / 'rollout.json'}")


@study_app.command("planar", hidden=True)  # 'svmpc study --scenario F' for a [system] file
def study(
    scenario: Path = typer.Option(..., "--scenario", help=SCENARIO_HELP),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    trials: Optional[int] = typer.Option(None, "--trials", show_default=False,
                                         help="Seeded initial states (default: the scenario's "
                                              "\\[study] trials, else 20)."),
    horizons: Optional[str] = typer.Option(None, "--horizons", show_default=False,
                                           help="Planning horizons, comma separated (default: the scenario's "
                                                "\\[study] horizons, else 10,20)."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states."),
    out: Optional[Path] = typer.Option(None, "--out", show_default=False,
                                       help="Output directory (default: runs/NAME, NAME the scenario's name)."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    referee: str = typer.Option("continuous", "--referee",
                                help="continuous: also judge l(x) along the plant's path between the control "
                                     "samples (the table's referee column; success stays the samples'), none: "
                                     "do not (docs/verification.md)."),
    starts: str = typer.Option("uniform", "--starts",
                               help="Initial states: uniform in {V >= delta}, band: {delta <= V < delta + 0.1}, or "
                                    "corner: within delta + 0.25 of an obstacle's corner."),
    baseline: bool = typer.Option(True, "--baseline/--no-baseline",
                                  help="Also run the baseline (--no-baseline: SV-MPC alone, half the rollouts)."),
    certify: bool = certify_option(),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC against the state-constrained baseline on seeded trials: table, results.json, figure."""
    from rich.console import Console
    from rich.table import Table

    from svmpc.plots.scenario_figures import rollouts_figure
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.example_trials import example_rollouts, pick_example_trial, rollouts_of
    from svmpc.studies.study_report import table_rows
    from svmpc.studies.scenario_study import PlanarStudy, ScenarioSource, StudyConfig, study_methods
    from svmpc.studies.study_engine import run_study_kind

    from svmpc.cli.option_values import check_run_options, parse_horizons
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.config.limits import resolve_workers

    loaded = load_scenario(scenario)
    defaults = loaded.study
    chosen = parse_horizons(horizons) if horizons is not None else defaults.horizons
    trials = defaults.trials if trials is None else trials
    out = default_run_dir(loaded.name) if out is None else out
    check_run_options(out, trials=trials, seed=seed)
    reference = defaults.reference_horizon if defaults.reference_horizon in chosen else None
    methods = len(study_methods(chosen, baseline))
    config = StudyConfig(trials=trials, horizons=chosen, seed=seed, reference_horizon=reference,
                         workers=resolve_workers(workers, methods * trials, typer.echo), referee=referee,
                         starts=starts, baseline=baseline)
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}): {config.trials} trials x "
               f"{methods} methods, seed {config.seed}, {config.workers} workers")
    with batch_executor(cluster, config.workers) as executor:
        resolved, value_path = resolve_value(loaded, value, cache, log=typer.echo)
        if certify:
            ensure_certified(loaded, resolved, value_path)
        report = run_study_kind(PlanarStudy(ScenarioSource(loaded), value_path, config), executor=executor,
                                workers=config.workers, record=job_record(out, resume), log=typer.echo)
    results, outcomes = report.results, report.outcomes  # type: ignore[attr-defined]
    json_path, table_path = report.write(out)
    from svmpc.safety.scenario_value import load_value

    vf = load_value(value_path, loaded)
    names = {m.key: m.name for m in study_methods(config.horizons, config.baseline)}
    example = pick_example_trial(outcomes, config.reference.key)
    shortest = min(config.horizons)
    figure = out / "rollouts.png"
    rollouts_figure(loaded, vf, example_rollouts(outcomes, example), example,
                    rollouts_of(outcomes, [f"svmpc-{shortest}"] + [f"baseline-{shortest}"] * config.baseline), names,
                    config.horizons, figure)
    header, rows = table_rows(results)
    table = Table(title=f"{loaded.name} ({config.trials} trials, seed {config.seed})")
    for column in header:
        table.add_column(column)
    for row in rows:
        table.add_row(*row)
    Console(width=200).print(table)
    typer.echo(f"wrote {json_path}, {table_path}, {figure}")


@bench_app.command("soundness")
def bench_soundness(
    scenario: Path = typer.Option(..., "--scenario", help=SCENARIO_HELP),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    samples: int = typer.Option(2000, "--samples", help="States drawn per level."),
    duration: float = typer.Option(4.0, "--duration", help="Seconds of safe-policy rollout per state."),
    time_step: float = typer.Option(0.005, "--time-step", help="RK4 step of the rollouts (s)."),
    levels: str = typer.Option("0,0.05,0.1,0.2", "--levels", help="Levels delta: states are drawn from {V >= delta}."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled states."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
) -> None:
    """Is {V >= delta} safe? Drive sampled states with the HJ safe policy on the plant and count failures."""
    import math

    import numpy as np

    from svmpc.cli.verify_commands import parse_levels
    from svmpc.errors import ConfigError
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.safety.superlevel_sampling import sample_superlevel_set
    from svmpc.scenarios import load_scenario
    from svmpc.simulation.safe_policy_rollouts import check_safe_policy

    if not 1 <= samples <= 1_000_000:
        raise ConfigError(f"--samples must be in [1, 1000000], got {samples}")
    from svmpc.config.limits import check_run_length, check_seed

    if not (math.isfinite(duration) and math.isfinite(time_step) and 0 < time_step <= duration <= 3600):
        raise ConfigError("--duration and --time-step must satisfy 0 < time-step <= duration <= 3600 s")
    check_run_length(duration, time_step, "--duration/--time-step")
    check_seed(seed)
    deltas = parse_levels(levels, minimum=None)
    loaded = load_scenario(scenario).refuse_mover("bench soundness")
    vf, _ = resolve_value(loaded, value, cache, log=typer.echo)
    lower, upper = loaded.sampling_box()
    typer.echo(f"scenario '{loaded.name}', grid {list(vf.spec.shape)}, spacings "
               f"{[round(h, 3) for h in vf.spec.spacings]}, seed {seed}")
    for delta in deltas:
        states = sample_superlevel_set(vf, samples, delta, np.random.default_rng(seed), lower, upper)
        result = check_safe_policy(vf, states, loaded.failure.margin_grid, duration, time_step, delta)
        typer.echo(result.summary())
