"""``svmpc study kuka`` (``svmpc kuka``): the paper's arm study (baseline MPC vs SV-MPC on the iiwa)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.verbs import PAPER_PANEL, SYSTEMS_PANEL, app, study_app
from svmpc.cli.planner_options import api_key_env_option, model_option, planner_timeout_option, planner_url_option


TASK = "Reach or command rollout (--reach, --command)"


@app.command("kuka", rich_help_panel=PAPER_PANEL)
@study_app.command("kuka", rich_help_panel=SYSTEMS_PANEL)
def kuka(
    trials: Optional[int] = typer.Option(None, "--trials", min=1, help="Initial states (default: the scenario's 15)."),
    value: str = typer.Option("braking", "--value", help="SV-MPC's value: braking, extended, learned, or none "
                              "(baseline only); docs/learned_value.md."),
    out: Path = typer.Option(Path("results/kuka"), "--out", help="Output folder."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="iiwa scenario TOML (default: the shipped one)."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Shorten the task to N MPC steps (smoke runs)."),
    workers: int = typer.Option(1, "--workers", min=0, help="Processes for the trials (0: one per core)."),
    reach: bool = typer.Option(False, "--reach", help="Reach the goal and stop: reach.json.", rich_help_panel=TASK),
    goal: Optional[str] = typer.Option(None, "--goal", help="Goal x,y,z (m) of --reach (default: the scenario's).",
                                       rich_help_panel=TASK),
    timeout: Optional[float] = typer.Option(None, "--timeout", help="Seconds before a rollout gives up (default 10).",
                                            rich_help_panel=TASK),
    command: Optional[str] = typer.Option(None, "--command", help='Command naming places ("go to the tray").',
                                          rich_help_panel=TASK),
    planner_url: Optional[str] = planner_url_option(TASK),
    model: Optional[str] = model_option(TASK),
    api_key_env: Optional[str] = api_key_env_option(TASK),
    planner_timeout: float = planner_timeout_option(TASK),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The paper's arm study: results.json, table.md, ee_trajectories.png (or one rollout: --reach, --command)."""
    if (cluster is not None or resume) and (reach or command is not None or planner_url is not None):
        from svmpc.errors import ConfigError

        raise ConfigError("--cluster and --resume are for the study; --reach and --command run one rollout here")
    if command is not None or planner_url is not None or model is not None or api_key_env is not None:
        _command(command, reach, goal, trials, steps, value, out, scenario, timeout, planner_url, model,
                 api_key_env, planner_timeout)
        return
    if reach:
        _reach(trials, value, out, scenario, goal, 10.0 if timeout is None else timeout)
        return
    if timeout is not None:
        from svmpc.errors import ConfigError

        raise ConfigError("--timeout needs --reach or --command")
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.plots.arm_figures import write_figures
    from svmpc.studies.arm_study import run_study, write_outputs, format_table

    from svmpc.progress_report import named_progress
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_steps, check_trials, resolve_workers

    if trials is not None:
        check_trials(trials)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    check_output_dir(out)

    loaded = load_kuka_scenario(scenario)
    workers = resolve_workers(workers, 3 * (trials or loaded.initial_states.count), typer.echo)
    with batch_executor(cluster, workers) as executor, named_progress(log=typer.echo) as report:
        result = run_study(loaded, trials=trials, value=value, steps=steps, progress=report, executor=executor,
                           record=job_record(out, resume), log=typer.echo)
    paths = write_outputs(result, out) + write_figures(result, out)
    typer.echo(format_table(result))
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


def _command(command: Optional[str], reach: bool, goal: Optional[str], trials: Optional[int],
             steps: Optional[int], value: str, out: Path, scenario: Optional[Path], timeout: Optional[float],
             planner_url: Optional[str], model: Optional[str], api_key_env: Optional[str],
             planner_timeout: float) -> None:
    from svmpc.cli.arm_planner_output import run_arm_planner_and_report
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.planner_options import planner_options
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.errors import ConfigError
    from svmpc.tasks.arm_task_spec import MAX_ARM_TIMEOUT

    if command is not None and planner_url is None:
        raise ConfigError("svmpc kuka --command needs --planner-url URL --model NAME (or use --reach --goal x,y,z)")
    if reach or goal is not None or trials is not None or steps is not None:
        raise ConfigError("--command runs one rollout per method: drop --reach, --goal, --trials and --steps")
    planner = planner_options(planner_url, model, api_key_env, planner_timeout, command)
    if timeout is not None and not (math.isfinite(timeout) and 0.0 < timeout <= MAX_ARM_TIMEOUT):
        raise ConfigError(f"--timeout must be in (0, {MAX_ARM_TIMEOUT:g}] s, got {timeout:g}")
    check_output_dir(out)
    loaded = load_kuka_scenario(scenario)
    run_arm_planner_and_report(loaded, planner, command, value, timeout, out)


def _reach(trials: Optional[int], value: str, out: Path, scenario: Optional[Path], goal: Optional[str],
           timeout: float) -> None:
    import json
    import math

    from svmpc.atomic_files import write_text_atomic
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.errors import ConfigError
    from svmpc.progress_report import named_progress
    from svmpc.studies.kuka_reach import ReachTask, run_reach_study
    from svmpc.tasks.task_spec import MAX_TIMEOUT

    loaded = load_kuka_scenario(scenario)
    if not (math.isfinite(timeout) and 0.0 < timeout <= MAX_TIMEOUT):
        raise ConfigError(f"--timeout must be in (0, {MAX_TIMEOUT:g}] s, got {timeout:g}")
    target = loaded.task.goal
    if goal is not None:
        try:
            target = tuple(float(part) for part in goal.split(","))
        except ValueError:
            raise ConfigError(f"--goal: expected x,y,z (3 numbers), got {goal!r}") from None
    task = ReachTask(goal=tuple(target), timeout=timeout)
    with named_progress(log=typer.echo) as report:
        result = run_reach_study(loaded, task, trials, value, progress=report)
    for method, rows in result["rollouts"].items():
        for row in rows:
            typer.echo(f"{method} trial {row['trial']}: {row['summary']}")
    for method, total in result["totals"].items():
        typer.echo(f"{method}: arrived {total['arrived']}/{total['trials']}, timed out {total['timed_out']}, "
                   f"failed {total['failed']}")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "reach.json", json.dumps(result, indent=1) + "\n")
    typer.echo(f"wrote {out / 'reach.json'}")
