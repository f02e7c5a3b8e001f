"""``svmpc stress --scenario F`` (or a shipped name, ``svmpc stress dubins``): the adversarial task suites.

A planar file runs :mod:`svmpc.studies.stress_suite`, an arm file :mod:`svmpc.studies.arm_stress`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import stress_app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.option_values import check_run_options
from svmpc.cli.output_paths import write_results
from svmpc.cli.verify_commands import certify_option, ensure_certified

FAMILIES_HELP = "Comma-separated families (default: the six of docs/tasks.md; also http_planner)."


@stress_app.command("planar", hidden=True)  # reached as 'svmpc stress --scenario F' for a [system] file
def stress_scenario(
    scenario: Path = typer.Option(..., "--scenario", help="Planar scenario TOML (examples/*.toml)."),
    trials: int = typer.Option(60, "--trials", help="Adversarial trials; each is run by SV-MPC and the baseline."),
    horizon: int = typer.Option(20, "--horizon", help="Planning horizon of both methods."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the planner scripts."),
    out: Path = typer.Option(Path("runs/stress"), "--out", help="Output directory."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    value: Optional[Path] = typer.Option(None, "--value", help="Value artifact (default: cache, computed if missing)."),
    families: Optional[str] = typer.Option(None, "--families", show_default=False, help=FAMILIES_HELP),
    certify: bool = certify_option(),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The adversarial task suite of a planar scenario: results.json, table.md, stress.png."""
    from svmpc.config.limits import resolve_workers
    from svmpc.progress_report import ProgressReport
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.scenario_study import ScenarioSource
    from svmpc.plots.stress_figures import stress_figure
    from svmpc.studies.stress_suite import StressConfig, run_stress, stress_markdown

    check_run_options(out, trials=trials, seed=seed, horizon=horizon)
    loaded = load_scenario(scenario).refuse_mover("stress")
    config = StressConfig(trials=trials, horizon=horizon, seed=seed,
                          workers=resolve_workers(workers, 2 * trials, typer.echo), **_families(families))
    typer.echo(f"scenario '{loaded.name}' ({loaded.source}); {trials} adversarial trials x 2 methods, "
               f"horizon {horizon}, seed {seed}, {config.workers} workers")
    with batch_executor(cluster, config.workers) as executor:
        vf, value_path = resolve_value(loaded, value, cache, log=typer.echo)
        if certify:
            ensure_certified(loaded, vf, value_path)
        with ProgressReport("rollouts", 2 * trials, log=typer.echo) as bar:
            results, outcomes = run_stress(ScenarioSource(loaded), vf, config, value_path=value_path,
                                           progress=lambda done, total: bar.advance(done - bar.completed),
                                           log=typer.echo, executor=executor, record=job_record(out, resume))
    write_results(out, results, stress_markdown(results),
                  lambda data, path: stress_figure(loaded, data, outcomes, path), "stress.png")


@stress_app.command("arm", hidden=True)  # reached as 'svmpc stress --scenario F' for a [robot] file
def stress_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    trials: int = typer.Option(12, "--trials", help="Adversarial trials; each is run by SV-MPC and the baseline."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="MPC horizon (default: the scenario's)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Shorten the task to N MPC steps."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: number of cores)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the goal schedules."),
    out: Path = typer.Option(Path("runs/stress"), "--out", help="Output directory."),
    families: Optional[str] = typer.Option(None, "--families", show_default=False, help="Comma-separated families (default: the six of "
                                 "docs/arms.md)."),
    referee: str = typer.Option("mesh", "--referee", help="mesh: also judge every plant substep by the URDF's "
                                "collision meshes (coal), reported beside the spheres' verdict; none: leave it out."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The adversarial goal suite of an arm: collisions, limit violations, fallbacks (results.json, table.md); the
    rollouts on the local pool or Ray (--cluster), recorded in OUT/jobs.jsonl (--resume skips the finished ones)."""
    from svmpc.config.limits import resolve_workers
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.studies.arm_compare import arm_run_scenario
    from svmpc.studies.arm_stress import ArmStressConfig, arm_stress_markdown, run_arm_stress

    names = _families(families)
    ArmStressConfig(trials=trials, horizon=horizon, seed=seed, referee=referee, **names)  # trials, horizon, ...
    check_run_options(out, seed=seed, steps=steps)
    loaded = arm_run_scenario(load_arm_scenario(scenario), steps=steps)
    config = ArmStressConfig(trials=trials, horizon=horizon, seed=seed, referee=referee,
                             workers=resolve_workers(workers, 2 * trials, typer.echo), **names)
    typer.echo(f"arm scenario '{loaded.name}' ({loaded.source}); {trials} adversarial trials x 2 methods, "
               f"horizon {horizon or loaded.task.planning_horizon}, {loaded.task.steps} steps, seed {seed}, "
               f"{config.workers} workers")
    with batch_executor(cluster, config.workers) as executor:
        results = run_arm_stress(loaded, config, log=typer.echo, executor=executor, record=job_record(out, resume))
    write_results(out, results, arm_stress_markdown(results))


def _families(text: str | None) -> dict:
    """``--families a,b`` as StressConfig's keyword (nothing when not given: the default families)."""
    if text is None:
        return {}
    names = tuple(part.strip() for part in text.split(",") if part.strip())
    if not names:
        from svmpc.errors import ConfigError

        raise ConfigError(f"--families names no family: {text!r} (leave it out for the default families)")
    return {"families": names}
