"""``svmpc compare``: SV-MPC against the baseline MPC and safety filters, under disturbance and model mismatch.

``svmpc compare --scenario F``: a planar file (``--robust``: the robust value against the nominal one, the
robustness study) or an arm file (braking value; the shipped iiwa is svmpc/config/scenarios/kuka.toml).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import compare_app
from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.option_values import check_run_options
from svmpc.cli.output_paths import write_results
from svmpc.cli.verify_commands import certify_option, ensure_certified

DISTURBANCE_HELP = "Disturbance bounds B1,B2,...: B x the scenario's \\[disturbance] table."
CONTROLLERS = ",".join(("sv-mpc", "baseline", "lr-filter", "cbf-filter"))
CONTROLLERS_HELP = ("Controllers: sv-mpc, baseline, lr-filter, cbf-filter, lr-filter-task, cbf-filter-task, "
                    "sv-mpc-nominal.")
MISMATCH_HELP = "Model error K: the plant's box x (1 - 0.1 K)."
ROBUST_HELP = "The robust value against the nominal one: sv-mpc, sv-mpc-nominal, baseline (docs/value_function.md)."


@compare_app.command("planar", hidden=True)  # reached as 'svmpc compare --scenario F' for a [system] file
def compare(
    scenario: Path = typer.Option(..., "--scenario", help="Planar scenario TOML (examples/*.toml)."),
    robust: bool = typer.Option(False, "--robust", help=ROBUST_HELP),
    trials: Optional[int] = typer.Option(None, "--trials", help="Initial states per bound (default 20; --robust 30)."),
    disturbance: str = typer.Option("0,0.5,1,1.5", "--disturbance", help=DISTURBANCE_HELP),
    mode: str = typer.Option("worst-case", "--mode", help="worst-case, random or constant."),
    mismatch: float = typer.Option(0.0, "--mismatch", help=MISMATCH_HELP),
    controllers: str = typer.Option(CONTROLLERS, "--controllers", help=CONTROLLERS_HELP),
    alpha: float = typer.Option(5.0, "--alpha", help="CBF-QP filter's class-K gain alpha (1/s), > 0."),
    horizon: int = typer.Option(20, "--horizon", help="MPC horizon (steps)."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: one per core)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the starts and the disturbance draws."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (runs/compare; --robust runs/robustness)."),
    cache: Path = typer.Option(Path("cache"), "--cache", help="Value-function cache directory."),
    certify: bool = certify_option(),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """SV-MPC, the baseline MPC, the least-restrictive and CBF-QP filters: success, cost, smoothness, time."""
    from svmpc.errors import ConfigError
    from svmpc.simulation.disturbance_models import parse_disturbance_levels
    from svmpc.studies.compare_study import CompareConfig, parse_controllers

    from svmpc.config.limits import resolve_workers

    from svmpc.studies.compare_study import ROBUST_CONTROLLERS

    if robust and controllers != CONTROLLERS:
        raise ConfigError("--robust runs sv-mpc (robust value), sv-mpc-nominal and baseline: drop --controllers")
    trials = (30 if robust else 20) if trials is None else trials
    out = out or Path("runs/robustness" if robust else "runs/compare")
    levels = parse_disturbance_levels(disturbance, "--disturbance")
    chosen = ROBUST_CONTROLLERS if robust else parse_controllers(controllers)
    check_run_options(out, trials=trials, seed=seed, horizon=horizon)
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.compare_study import run_grid_comparison
    from svmpc.studies.scenario_study import ScenarioSource

    loaded = load_scenario(scenario).refuse_mover("compare")
    if "sv-mpc-nominal" in chosen and not loaded.robust:
        raise ConfigError(f"{scenario}: no [disturbance] table (or every bound is 0): nothing to be robust to")
    if any(b > 0.0 for b in levels) and not loaded.robust:
        raise ConfigError(f"{scenario}: no [disturbance] table, which defines the unit of --disturbance: "
                          f"use --disturbance 0")
    config = CompareConfig(trials, horizon, levels, mode, mismatch, chosen, alpha, seed,
                           resolve_workers(workers, len(chosen) * len(levels) * trials, typer.echo))
    typer.echo(f"scenario '{loaded.name}': disturbance {loaded.disturbance_description()} x {list(levels)} "
               f"({mode}), mismatch K = {mismatch:g}, {trials} trials x {len(chosen)} controllers per bound, "
               f"seed {seed}")
    with batch_executor(cluster, config.workers) as executor:
        vf, value_path = resolve_value(loaded, None, cache, log=typer.echo)
        if certify:
            ensure_certified(loaded, vf, value_path)
        nominal_path = None
        if "sv-mpc-nominal" in chosen:
            nominal, nominal_path = resolve_value(loaded.nominal(), None, cache,
                                                  log=lambda line: typer.echo(f"nominal {line}"))
            if certify:
                ensure_certified(loaded.nominal(), nominal, nominal_path)
        results = run_grid_comparison(ScenarioSource(loaded), str(value_path), config, log=typer.echo,
                                      executor=executor, record=job_record(out, resume),
                                      nominal_path=None if nominal_path is None else str(nominal_path))
    _write_comparison(results, out)


@compare_app.command("arm", hidden=True)  # reached as 'svmpc compare --scenario F' for a [robot] file
def compare_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    trials: int = typer.Option(20, "--trials", help="Seeded initial states per disturbance bound."),
    disturbance: str = typer.Option("0,0.5,1,1.5", "--disturbance",
                                    help="Disturbance bounds B1,B2,...: B rad/s^2 on every joint's acceleration."),
    mode: str = typer.Option("worst-case", "--mode", help="worst-case, random or constant."),
    mismatch: float = typer.Option(0.0, "--mismatch", help="Model error K: link masses, inertias x (1 + 0.1 K)."),
    controllers: str = typer.Option(CONTROLLERS, "--controllers", help=CONTROLLERS_HELP.split(", lr-filter-task")[0]
                                    + "."),
    alpha: float = typer.Option(5.0, "--alpha", help="CBF-QP filter's class-K gain alpha (1/s), > 0."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="MPC horizon (default: the scenario's)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Shorten the task to N MPC steps."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (0: one per core)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the initial states and the disturbance draws."),
    out: Path = typer.Option(Path("runs/compare"), "--out", help="Output directory."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The comparison on an arm (braking value): results.json, table.md, compare.png (docs/arms.md); the rollouts
    on the local pool or Ray (--cluster), recorded in OUT/jobs.jsonl (--resume skips the finished ones)."""
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.simulation.disturbance_models import parse_disturbance_levels
    from svmpc.studies.arm_compare import arm_run_scenario, check_arm_controllers, run_arm_comparison
    from svmpc.studies.compare_study import CompareConfig, parse_controllers

    from svmpc.config.limits import resolve_workers

    levels = parse_disturbance_levels(disturbance, "--disturbance")
    chosen = parse_controllers(controllers)
    check_run_options(out, trials=trials, seed=seed, horizon=horizon, steps=steps)
    loaded = arm_run_scenario(load_arm_scenario(scenario), steps=steps)
    config = CompareConfig(trials, horizon or loaded.task.planning_horizon, levels, mode, mismatch, chosen,
                           alpha, seed, resolve_workers(workers, len(chosen) * len(levels) * trials, typer.echo))
    check_arm_controllers(chosen)
    typer.echo(f"arm scenario '{loaded.name}': bounds {list(levels)} rad/s^2 ({mode}), mismatch K = "
               f"{mismatch:g}, {trials} trials x {len(chosen)} controllers per bound, {loaded.task.steps} steps, "
               f"seed {seed}")
    with batch_executor(cluster, config.workers) as executor:
        results = run_arm_comparison(loaded, config, log=typer.echo, executor=executor,
                                     record=job_record(out, resume))
    _write_comparison(results, out)


def _write_comparison(results, out: Path) -> None:  # type: ignore[no-untyped-def]
    from svmpc.plots.compare_figures import compare_figure
    from svmpc.studies.compare_study import comparison_markdown

    write_results(out, results, comparison_markdown(results), compare_figure, "compare.png")
