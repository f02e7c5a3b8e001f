"""``svmpc run --scenario F`` for an arm scenario ([robot] table): one rollout of SV-MPC and of the baseline."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import run_app


@run_app.command("arm", hidden=True)  # reached as 'svmpc run --scenario F' for a [robot] file
def arm_run(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    start: Optional[str] = typer.Option(None, "--start", help="Initial state q1,...,qn,v1,...,vn (default: "
                                        "drawn as the study draws its states)."),
    seed: Optional[int] = typer.Option(None, "--seed", show_default=False,
                                       help="Seed of the drawn state (default: the scenario's \\[initial_states] "
                                            "seed, so the study's trial 0)."),
    value: str = typer.Option("braking", "--value", help="SV-MPC's value: braking (certified), none (baseline only)."),
    steps: Optional[int] = typer.Option(None, "--steps", show_default=False,
                                        help="MPC steps to simulate (default: the task's)."),
    out: Optional[Path] = typer.Option(None, "--out", show_default=False,
                                       help="Output folder (default: runs/run-<scenario name>)."),
    replay: bool = typer.Option(False, "--replay", help="Also write replay_<method>.html (3-D, offline)."),
) -> None:
    """One rollout of SV-MPC and of the baseline from the same state: rollout.json, rollout.png (docs/arms.md)."""
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.config.limits import check_seed, check_steps
    from svmpc.errors import ConfigError
    from svmpc.plots.arm_figures import plot_ee_trajectories
    from svmpc.scenarios.arm_scenario import load_any_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_rollout import (check_value_name, method_line, parse_start, run_rollout, with_steps,
                                           write_rollout)

    check_value_name(value)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    if seed is not None:
        check_seed(seed)
        if start is not None:
            raise ConfigError("give either --start or --seed (the seed of a drawn start), not both")
    loaded = with_steps(load_any_arm_scenario(scenario), steps)
    out = check_output_dir(out or default_run_dir(f"run-{loaded.name}"))
    robot = build_arm(loaded)
    x0 = parse_start(start, robot) if start is not None else None  # before the value and the rollouts
    rollout = run_rollout(loaded, robot, x0, seed if seed is not None else loaded.initial_states.seed, value,
                          record=replay, announce=typer.echo)
    for method, result in rollout.results.items():
        typer.echo(method_line(method, result))
    paths = [write_rollout(rollout, out), out / "rollout.png"]
    plot_ee_trajectories(rollout.study, paths[1])
    if replay:
        from svmpc.plots.arm_study_replay import write_study_replay

        paths += write_study_replay(rollout.study, out)
    typer.echo("wrote " + ", ".join(str(p) for p in paths))
