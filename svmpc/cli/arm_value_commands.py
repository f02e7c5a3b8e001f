"""``svmpc verify --scenario F`` and ``svmpc value --scenario F`` for an arm scenario ([robot] table).

The arm's certified value is the analytic braking set {V_b >= 0} (svmpc.safety.braking_value): ``value``
reports its soundness figures on samples of the study's box, ``verify`` certifies a level of it on the
plant by the scenario approach (svmpc.studies.arm_braking_check).  Beyond it, for any arm:
``value --learned`` trains a DeepReach value into a folder DIR, ``verify --mode learned --value DIR``
verifies its extension of the braking set (written beside the weights), ``verify --mode extended --value
DIR`` the braking set's relaxed extension (DIR/extension.json); the study then reads them as ``--value
learned:DIR`` / ``extended:DIR`` (docs/learned_value.md).  For the shipped kuka_paper.toml (the records were made
for the paper's setting) the folder defaults to the records shipped with svmpc.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.learned_commands import command_line
from svmpc.cli.learned_options import MAX_TRAINING_MINUTES, at_most
from svmpc.config.limits import MAX_CHECK_SAMPLES
from svmpc.cli.verbs import value_app, verify_app

ARM_LEVELS_HELP = ("Candidate levels delta (m of clearance), tried in increasing order; the first with no failure "
                   "is certified.")
TRAINING_LABEL_POOL = 20_000  # braking-value labels of a CLI training run (the shipped kuka-paper's: 50,000)
VALUE_DIR_HELP = ("extended / learned: the value folder (the learned checkpoint, or where extension.json goes); "
                  "default: the shipped records for the shipped kuka-paper scenario, runs/value-<scenario name> otherwise.")
MODES = ("braking", "extended", "learned")
MODE_ALIASES = {"braking-extension": "extended", "union": "learned"}  # the old names of svmpc verify kuka


def default_value_dir(loaded) -> Optional[Path]:  # type: ignore[no-untyped-def]
    """None (the shipped records) for a scenario the shipped records were made for, else runs/value-<name>."""
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.safety.braking_extension import RECORD_PATH

    import json

    try:
        shipped = json.loads(RECORD_PATH.read_text()).get("safety_hash")
    except (OSError, ValueError):
        shipped = None
    return None if shipped == loaded.safety_hash() else default_run_dir(f"value-{loaded.name}")


@verify_app.command("arm", hidden=True)  # reached as 'svmpc verify --scenario F' for a [robot] file
def verify_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    eps: float = typer.Option(0.01, "--eps", help="Failure-probability bound."),
    beta: float = typer.Option(1e-6, "--beta", help="Confidence parameter (the bound holds with 1 - beta)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled states."),
    levels: str = typer.Option("0,0.005,0.01,0.02", "--levels", help=ARM_LEVELS_HELP),
    out: Optional[Path] = typer.Option(None, "--out", help="braking: output folder (default: runs/verify-<scenario name>)."),
    mode: str = typer.Option("braking", "--mode", help="braking: a level of the braking set; extended: the "
                             "braking set's relaxed extension (plan-then-brake policy); learned: a learned value's "
                             "extension of it (lookahead policy)."),
    value_dir: Optional[Path] = typer.Option(None, "--value", help=VALUE_DIR_HELP),
    volume_samples: int = typer.Option(50_000, "--volume-samples", min=1000, callback=at_most(100 * MAX_CHECK_SAMPLES),
                                       help="extended / learned: Monte Carlo samples of the safe-set volumes."),
) -> None:
    """Certify a level of an arm's braking set on the plant: verification.json (docs/arms.md)."""
    mode = MODE_ALIASES.get(mode, mode)
    if mode not in MODES:
        raise typer.BadParameter(f"--mode must be one of {', '.join(MODES)}, got '{mode}'")
    if mode != "braking":
        verify_arm_value(scenario, mode, value_dir, eps, beta, seed, volume_samples)
        return
    from svmpc.atomic_files import write_json_atomic
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.cli.verify_commands import parse_levels
    from svmpc.config.limits import check_seed
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.errors import ConvergenceError
    from svmpc.progress_report import named_progress
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_braking_check import certify_braking_level, check_samples

    candidates = parse_levels(levels)
    samples = check_samples(eps, beta)
    check_seed(seed)
    loaded = load_arm_scenario(scenario)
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


def verify_arm_value(scenario: Path, mode: str, value_dir: Optional[Path], eps: float, beta: float, seed: int,
                     volume_samples: int) -> None:
    """``svmpc verify --scenario F --mode extended|learned [--value DIR]``: the scenario approach on the plant."""
    from svmpc.config.limits import check_seed
    from svmpc.errors import ConvergenceError
    from svmpc.progress_report import named_progress
    from svmpc.safety.learned.verification import required_samples
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm

    check_seed(seed)
    required_samples(eps, beta)  # eps and beta checked before anything is built
    loaded = load_arm_scenario(scenario)
    folder = value_dir if value_dir is not None else default_value_dir(loaded)
    robot = build_arm(loaded)
    policy = "braking-lookahead" if mode == "learned" else "plan-then-brake"
    typer.echo(f"N = {required_samples(eps, beta)} samples per set (eps={eps:g}, beta={beta:g}), "
               f"horizon {loaded.task.steps} steps, {policy} policy")
    with named_progress(log=typer.echo) as report:
        if mode == "learned":
            from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction, save_union_record, verify_union

            union = BrakingUnionValueFunction.load(loaded, robot, path=folder, delta=0.0)
            record = verify_union(union, loaded, command_line(), eps, beta, seed, volume_samples, progress=report)
            path = save_union_record(record, union)
        else:
            from svmpc.cli.output_paths import check_output_dir
            from svmpc.safety.braking_extension import save_extension_record, verify_braking_extension

            if folder is not None and folder.suffix != ".json":
                check_output_dir(folder, "--value")
            record = verify_braking_extension(loaded, command_line(), robot, eps=eps, beta=beta, seed=seed,
                                              volume_samples=volume_samples, progress=report)
            path = save_extension_record(record, folder)
    vol = record.volume
    typer.echo(f"calibration: {record.calibration_violations} of {record.calibration_samples} extension states "
               f"failed or missed the braking set; rounds {list(record.round_log)}")
    if record.passed:
        typer.echo(f"level = {record.level:.4f}: {record.violations} violations in N = {record.samples}, "
                   f"eps = {record.eps_achieved:.4f} at confidence 1 - {record.rounds}x{beta:g}")
    if "braking_check_samples" in record.settings:
        typer.echo(f"braking-set check: {record.settings['braking_check_violations']} of "
                   f"{record.settings['braking_check_samples']} failed")
    typer.echo(f"volume (of {vol['samples']} box samples): braking {vol['braking_fraction']:.4f}, "
               f"extension {vol['extension_fraction']:.4f}, union/braking {vol['ratio_union_to_braking']:.4f}")
    typer.echo(f"saved {path}")
    if not record.passed:
        raise ConvergenceError(f"no extension verified at eps={eps:g} after {record.rounds} rounds "
                               f"(eps achieved {record.eps_achieved:.4f}); the safe set is the braking set. {record.note}")


def train_arm_value(scenario: Path, minutes: float, seed: int, width: int, out: Optional[Path]) -> Path:
    """``svmpc value --scenario F --learned``: train a DeepReach value of the arm into a checkpoint folder."""
    import jax

    from svmpc.cli.output_paths import check_output_dir
    from svmpc.config.limits import check_seed
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem
    from svmpc.safety.learned.checkpoint import save_checkpoint
    from svmpc.safety.learned.training import TrainingConfig, train as run_training
    from svmpc.safety.learned.value_model import params_to_numpy
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm

    check_seed(seed)
    loaded = load_arm_scenario(scenario)
    folder = out if out is not None else default_value_dir(loaded)
    if folder is None:
        from svmpc.safety.learned.checkpoint import default_checkpoint_path

        folder = default_checkpoint_path()
    check_output_dir(folder)  # before the training, not after it
    config = TrainingConfig(minutes=minutes, seed=seed, width=width, label_pool=TRAINING_LABEL_POOL)
    spec = ArmSafetySpec.from_scenario(loaded, build_arm(loaded))
    typer.echo(f"training on {jax.devices()[0]} for at most {minutes:g} min (scenario '{loaded.name}', "
               f"{len(spec.radii)} spheres, {len(spec.obstacles)} obstacles, width {width})")
    folder.mkdir(parents=True, exist_ok=True)
    result = run_training(ArmValueProblem(spec), config, log_path=folder / "loss_log.txt")
    path = save_checkpoint(folder, params_to_numpy(result.params), result.model.network, result.model.horizon,
                           result.model.output_scale, loaded, result.summary(), command_line())
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; final losses {result.final_losses}")
    typer.echo(f"change between the last two time levels: {result.time_level_change}")
    typer.echo(f"saved {path} (verify it with 'svmpc verify --scenario {scenario} --mode learned --value {path}')")
    return path


@value_app.command("arm", hidden=True)  # reached as 'svmpc value --scenario F' for a [robot] file
def value_arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    samples: int = typer.Option(2000, "--samples", help="States drawn from the \\[initial_states] box."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled states (--learned: of the training)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: runs/value-<scenario name>; "
                                       "--learned: the checkpoint folder, the shipped one for the shipped kuka-paper)."),
    learned: bool = typer.Option(False, "--learned", help="Train a learned (DeepReach) value of the arm instead."),
    minutes: float = typer.Option(10.0, "--minutes", min=0.01, callback=at_most(MAX_TRAINING_MINUTES),
                                   help="--learned: wall-time budget of the training."),
    width: int = typer.Option(64, "--width", min=8, max=1024, help="--learned: hidden units per layer (3 layers)."),
    model_error: Optional[float] = typer.Option(None, "--model-error", help="Also search for a plant with link "
                                                "inertias off by +/- this share that leaves the box (default: the "
                                                "scenario's [model_error], if any)."),
) -> None:
    """The arm's braking set (analytic, no grid): its share of the box, braking times, torque margins."""
    if learned:
        train_arm_value(scenario, minutes, seed, width, out)
        return
    from svmpc.atomic_files import write_json_atomic
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.config.limits import check_range, check_seed
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.progress_report import named_progress
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_braking_check import MAX_CHECK_SAMPLES, braking_set_report

    check_range(samples, "--samples", 1, MAX_CHECK_SAMPLES)
    check_seed(seed)
    loaded = load_arm_scenario(scenario)
    out = check_output_dir(out or default_run_dir(f"value-{loaded.name}"))
    error_report = (None if model_error is None and loaded.model_error is None
                    else _model_error_report(loaded, model_error, seed))  # first: the braking set may refuse it
    value = braking_value_function(loaded, build_arm(loaded))
    with named_progress(log=typer.echo) as report:
        result = braking_set_report(loaded, value, samples=samples, seed=seed, progress=report)
    for line in result.lines():
        typer.echo(line)
    record = {**result.to_dict(), "scenario_file": str(scenario), "scenario_hash": loaded.safety_hash()}
    if error_report is not None:
        record["model_error"] = error_report
    path = write_json_atomic(out / "value_report.json", record)
    typer.echo(f"wrote {path}")


def _model_error_report(loaded, share: Optional[float], seed: int) -> dict:  # type: ignore[no-untyped-def]
    """The witness search at the stated (or ``share``) link-inertia error, with and without the torque observer."""
    from dataclasses import replace

    import numpy as np

    from svmpc.config.model_error_bounds import ModelErrorBounds
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.safety.model_error import acceleration_witness, certifiable_inertia

    bounds = loaded.model_error or ModelErrorBounds()
    if share is not None:
        bounds = replace(bounds, inertia=ModelErrorBounds(inertia=share).inertia)
    robot = build_arm(loaded)
    lower, upper = np.array(loaded.acceleration_lower), np.array(loaded.acceleration_upper)
    report = {"bounds": bounds.to_dict(), "searches": []}
    typer.echo(f"model error: link inertias +/-{100 * bounds.inertia:g} %, damping {bounds.damping:g} N·m·s/rad, "
               f"Coulomb {bounds.coulomb:g} N·m (seeded search, seed {seed})")
    for observer in (False, True):
        witness = acceleration_witness(robot, replace(bounds, observer=observer), lower, upper,
                                       loaded.braking_fraction, observer, seed=seed, period=loaded.task.time_step)
        best = certifiable_inertia(robot, lower, upper, loaded.braking_fraction, observer, seed=seed,
                                   period=loaded.task.time_step, bounds=bounds)
        typer.echo(f"  {witness.line()}; certifiable: link inertias within +/-{100 * best:.1f} %")
        report["searches"].append({"observer": observer, "certified": witness.certified, "samples": witness.samples,
                                   "error_rad_s2": list(witness.error), "spare_rad_s2": list(witness.spare),
                                   "largest_certifiable_inertia": best})
    return report
