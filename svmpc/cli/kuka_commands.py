"""``svmpc kuka``: the arm study (baseline MPC vs SV-MPC on the iiwa)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.app import app


@app.command("kuka")
def kuka(
    trials: Optional[int] = typer.Option(None, "--trials", min=1, help="Initial states (default: the scenario's 15)."),
    value: str = typer.Option("braking", "--value", help="Value function for SV-MPC: braking, none (baseline only), or a registered one: learned (the learned relaxation field, verified), learned-union (the DeepReach value's union), braking-extended."),
    out: Path = typer.Option(Path("results/kuka"), "--out", help="Output folder."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Shorten the task to this many MPC steps (smoke runs)."),
) -> None:
    """Run the arm study and write results.json, table.md and ee_trajectories.png."""
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.studies.kuka_study import run_study, write_outputs, format_table

    from svmpc.progress_report import named_progress
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_steps, check_trials

    if trials is not None:
        check_trials(trials)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    check_output_dir(out)

    with named_progress(log=typer.echo) as report:  # a bar on a terminal, lines in a log
        result = run_study(load_kuka_scenario(scenario), trials=trials, value=value, steps=steps, progress=report)
    paths = write_outputs(result, out)
    typer.echo(format_table(result))
    typer.echo("wrote " + ", ".join(str(p) for p in paths))
