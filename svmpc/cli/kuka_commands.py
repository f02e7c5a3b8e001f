"""``svmpc study kuka`` (``svmpc kuka``): the paper's arm study (baseline MPC vs SV-MPC on the iiwa)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.verbs import PAPER_PANEL, SYSTEMS_PANEL, app, study_app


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
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The paper's arm study: results.json, table.md, ee_trajectories.png (a task on the arm: 'svmpc run
    --scenario svmpc/config/scenarios/kuka.toml --goal PLACE', docs/arms.md)."""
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

