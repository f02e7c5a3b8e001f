"""``svmpc verify --scenario F`` and ``svmpc value --scenario F`` for an arm scenario ([robot] table).

The arm's value is the analytic braking set {V_b >= 0} (svmpc.safety.braking_value): ``value`` reports
its soundness figures on samples of the study's box, ``verify`` certifies a level of it on the plant by
the scenario approach (svmpc.studies.arm_braking_check).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import value_app, verify_app

ARM_LEVELS_HELP = ("Candidate levels delta (m of clearance), tried in increasing order; the first with no failure "
                   "is certified.")


@verify_app.command("arm", hidden=True)  # reached as 'svmpc verify --scenario F' for a [robot] file
def verify_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    eps: float = typer.Option(0.01, "--eps", help="Failure-probability bound."),
    beta: float = typer.Option(1e-6, "--beta", help="Confidence parameter (the bound holds with 1 - beta)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled states."),
    levels: str = typer.Option("0,0.005,0.01,0.02", "--levels", help=ARM_LEVELS_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: runs/verify-<scenario name>)."),
) -> None:
    """Certify a level of an arm's braking set on the plant: verification.json (docs/arms.md)."""
    from svmpc.atomic_files import write_json_atomic
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.cli.verify_commands import parse_levels
    from svmpc.config.limits import check_seed
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.errors import ConvergenceError
    from svmpc.progress_report import named_progress
    from svmpc.scenarios.arm_scenario import load_any_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_braking_check import certify_braking_level, check_samples

    candidates = parse_levels(levels)
    samples = check_samples(eps, beta)
    check_seed(seed)
    loaded = load_any_arm_scenario(scenario)
    out = check_output_dir(out or default_run_dir(f"verify-{loaded.name}"))
    robot = build_arm(loaded)
    value = braking_value_function(loaded, robot)
    typer.echo(f"N = {samples} states per level (eps {eps:g}, beta {beta:g}) from the [initial_states] box, braking "
               f"policy on the plant ({loaded.task.plant_substeps} ABA substeps per {loaded.task.time_step:g} s) until "
               f"every joint rests, seed {seed}")
    with named_progress(log=typer.echo) as report:
        check = certify_braking_level(loaded, robot, value, eps=eps, beta=beta, seed=seed, levels=candidates,
                                      log=typer.echo, progress=report)
    settings = {"scenario_file": str(scenario), "scenario_hash": loaded.safety_hash(),
                "control_period_s": loaded.task.time_step, "plant_substeps": loaded.task.plant_substeps,
                "braking_fraction": loaded.braking_fraction}
    path = write_json_atomic(out / "verification.json", check.to_dict(settings))
    if check.certified_level is None:
        tried = ", ".join(f"{c.level:g}" for c in check.levels)
        raise ConvergenceError(f"no level of the braking set certified: every level tried ({tried}) had failures on "
                               f"the plant or could not be sampled; the record is in {path}")
    typer.echo(check.summary())
    typer.echo(f"wrote {path}")


@value_app.command("arm", hidden=True)  # reached as 'svmpc value --scenario F' for a [robot] file
def value_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    samples: int = typer.Option(2000, "--samples", help="States drawn from the [initial_states] box."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled states."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: runs/value-<scenario name>)."),
) -> None:
    """The arm's braking set (analytic, no grid): its share of the box, braking times, torque margins."""
    from svmpc.atomic_files import write_json_atomic
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.config.limits import check_range, check_seed
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.progress_report import named_progress
    from svmpc.scenarios.arm_scenario import load_any_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_braking_check import MAX_CHECK_SAMPLES, braking_set_report

    check_range(samples, "--samples", 1, MAX_CHECK_SAMPLES)
    check_seed(seed)
    loaded = load_any_arm_scenario(scenario)
    out = check_output_dir(out or default_run_dir(f"value-{loaded.name}"))
    value = braking_value_function(loaded, build_arm(loaded))
    with named_progress(log=typer.echo) as report:
        result = braking_set_report(loaded, value, samples=samples, seed=seed, progress=report)
    for line in result.lines():
        typer.echo(line)
    record = {**result.to_dict(), "scenario_file": str(scenario), "scenario_hash": loaded.safety_hash()}
    path = write_json_atomic(out / "value_report.json", record)
    typer.echo(f"wrote {path}")
