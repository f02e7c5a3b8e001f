"""``svmpc value kuka --train`` and ``svmpc verify kuka``: the learned arm value function.

Importing this module also registers ``--value learned``, ``learned-union`` and ``braking-extended`` for ``svmpc kuka``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.app import value_app, verify_app
from svmpc.config.limits import MAX_SEED
import svmpc.studies.learned_arm_values  # noqa: F401  (registers --value learned, learned-union, braking-extended)



def _command_line() -> str:
    return "svmpc " + " ".join(sys.argv[1:])


@value_app.command("kuka")
def value_kuka(
    train: bool = typer.Option(False, "--train", help="Train a new value function (otherwise: describe the checkpoint)."),
    minutes: float = typer.Option(30.0, "--minutes", min=0.1, help="Wall-time budget of the training run."),
    out: Optional[Path] = typer.Option(None, "--out", help="Checkpoint folder (default: the shipped one)."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Training seed."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    log: Optional[Path] = typer.Option(None, "--log", help="Loss log file (default: <out>/loss_log.txt)."),
    near_obstacle: float = typer.Option(0.0, "--near-obstacle", min=0.0, max=1.0, help="Share of each batch drawn near the cylinder (importance sampling)."),
) -> None:
    """Train (--train) or describe the learned 12D safety value function of the arm."""
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.safety.learned.checkpoint import default_checkpoint_path, load_checkpoint, save_checkpoint

    loaded = load_kuka_scenario(scenario)
    folder = out or default_checkpoint_path()
    if train:
        from svmpc.cli.output_paths import check_output_dir

        check_output_dir(folder)  # before the training, not after it
    if not train:
        ckpt = load_checkpoint(folder, loaded)
        typer.echo(json.dumps({"manifest": ckpt.manifest, "verification": ckpt.verification}, indent=1))
        return
    import jax

    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
    from svmpc.safety.learned.training import TrainingConfig, train as run_training
    from svmpc.safety.learned.value_model import params_to_numpy

    config = TrainingConfig(minutes=minutes, seed=seed, near_obstacle_fraction=near_obstacle)
    typer.echo(f"training on {jax.devices()[0]} for at most {minutes:g} min (scenario '{loaded.name}')")
    folder.mkdir(parents=True, exist_ok=True)
    result = run_training(ArmSafetySpec.from_scenario(loaded), config, log_path=log or folder / "loss_log.txt")
    path = save_checkpoint(folder, params_to_numpy(result.params), result.model.network, result.model.horizon,
                           result.model.output_scale, loaded, result.summary(), _command_line())
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; final losses {result.final_losses}")
    typer.echo(f"change between the last two time levels: {result.time_level_change}")
    typer.echo(f"saved {path} (verify it with 'svmpc verify kuka')")


@value_app.command("kuka-fine-tune")
def value_kuka_fine_tune(
    base: Optional[Path] = typer.Option(None, "--from", help="Checkpoint to start from (default: the shipped DeepReach one)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Checkpoint folder to write (default: the shipped one)."),
    minutes: float = typer.Option(20.0, "--minutes", min=0.1, help="Wall-time budget of the gradient steps."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Seed of the label pool and the batches."),
    band_labels: int = typer.Option(60_000, "--band-labels", min=1, help="Labelled states near the braking set's boundary."),
    box_labels: int = typer.Option(20_000, "--box-labels", min=0, help="Labelled states uniform over the state box."),
    quantile: float = typer.Option(0.1, "--quantile", min=0.01, max=0.99, help="Pinball-loss quantile of the label fit (< 0.5: conservative)."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
) -> None:
    """Fine-tune a trained value on the braking-lookahead policy's value labels (then verify it)."""

    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.safety.learned.checkpoint import base_checkpoint_path, default_checkpoint_path, load_checkpoint, save_checkpoint
    from svmpc.safety.learned.policy_fine_tuning import FineTuningConfig, build_label_pool, fine_tune
    from svmpc.safety.learned.value_model import ValueModel, params_to_numpy
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec

    loaded = load_kuka_scenario(scenario)
    start = load_checkpoint(base or base_checkpoint_path(), loaded)
    folder = out or default_checkpoint_path()
    if folder.resolve() == start.path.resolve():
        raise typer.BadParameter("--out must differ from --from (the starting weights are kept)")
    from svmpc.cli.output_paths import check_output_dir

    check_output_dir(folder)  # before the fine-tuning, not after it
    config = FineTuningConfig(minutes=minutes, seed=seed, band_labels=band_labels, box_labels=box_labels,
                              label_quantile=quantile)
    spec = ArmSafetySpec.from_scenario(loaded)
    model = ValueModel(spec, start.network, start.horizon, start.output_scale)
    import jax.numpy as jnp

    params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in start.params]
    with _named_progress_bars() as report:
        pool = build_label_pool(spec, config, loaded.task.time_step, report)
        result = fine_tune(model, params, pool, config, report)
    folder.mkdir(parents=True, exist_ok=True)
    summary = result.summary(start.params_sha256, str(start.manifest.get("command", "")))
    path = save_checkpoint(folder, params_to_numpy(result.params), start.network, start.horizon, start.output_scale,
                           loaded, summary, _command_line())
    typer.echo(f"label pool: {result.label_pool}")
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; losses {result.initial_losses} -> {result.final_losses}")
    typer.echo(f"saved {path} (verify it with 'svmpc verify kuka')")


@value_app.command("kuka-relaxation")
def value_kuka_relaxation(
    train: bool = typer.Option(False, "--train", help="Label and train a new field (otherwise: describe the shipped one)."),
    states: int = typer.Option(48_000, "--states", min=2_000, help="Labelled states of the braking set's shell E_0.06."),
    held_out: int = typer.Option(8_000, "--held-out", min=500, help="Labels kept out of the fit for the report."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Seed of the labels and the fit."),
    iterations: int = typer.Option(4_000, "--iterations", min=100, help="AdamW steps."),
    out: Optional[Path] = typer.Option(None, "--out", help="Field file (default: the shipped one)."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
) -> None:
    """Train (--train) or describe the learned relaxation field of the braking value's cylinder term."""
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
    from svmpc.safety.learned.relaxation_field import FIELD_PATH, load_field, save_field
    from svmpc.safety.learned.relaxation_training import (
        LABEL_CACHE_DIR,
        RelaxationTrainingConfig,
        label_cache_path,
        relaxation_labels,
        train_field,
    )

    loaded = load_kuka_scenario(scenario)
    path = out or FIELD_PATH
    if train:
        from svmpc.cli.output_paths import check_output_file

        check_output_file(path)  # before the fit, not after it
    if not train:
        _, record = load_field(loaded, path)
        typer.echo(json.dumps({k: record[k] for k in ("command", "created", "params_sha256", "training")}, indent=1))
        return
    if held_out + 1_024 >= states:
        raise typer.BadParameter("--held-out must leave more than 1,024 labels for the fit")
    config = RelaxationTrainingConfig(states=states, held_out=held_out, seed=seed, iterations=iterations)
    typer.echo(f"labelling {states} states of E_{config.c_max:g} with the plan-then-brake plan value "
               f"(cached in cache/), then fitting {iterations} steps")
    with _named_progress_bars() as report:
        spec = ArmSafetySpec.from_scenario(loaded)
        cached = label_cache_path(loaded, config, LABEL_CACHE_DIR).is_file()
        start = time.perf_counter()
        labels = relaxation_labels(loaded, spec, config, LABEL_CACHE_DIR, report)
        label_seconds = None if cached else round(time.perf_counter() - start, 1)
        field, summary = train_field(labels, config, report)
    summary["label_seconds"] = label_seconds  # None: the labels came from the cache
    save_field(field, loaded, summary, _command_line(), path)
    admitted = summary["held_out_admitted"]
    typer.echo(f"{summary['labels']} labels ({100 * summary['saved_share']:.1f}% saved); logistic loss train "
               f"{summary['loss_train']:.3f}, held out {summary['loss_held_out']:.3f}; {summary['seconds']:.0f} s fit")
    typer.echo(f"held-out states admitted before the unsaved share passes each rate (of {admitted['states']}):")
    typer.echo("| unsaved share <= | learned field | constant relaxation |")
    typer.echo("|---|---|---|")
    for rate, count in admitted["field"].items():
        typer.echo(f"| {rate} | {count} | {admitted['constant'][rate]} |")
    how = "" if out is None else f" --field {path}"
    typer.echo(f"saved {path} (verify it with 'svmpc verify kuka --mode learned-extension{how}')")


@verify_app.command("kuka")
def verify_kuka(
    eps: float = typer.Option(0.01, "--eps", help="Failure-probability bound to certify."),
    beta: float = typer.Option(1e-6, "--beta", help="1 - confidence."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Sampling seed."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help="Checkpoint folder (default: the shipped one)."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    volume_samples: int = typer.Option(50_000, "--volume-samples", min=1000, help="Monte Carlo samples of the safe-set volumes."),
    range_guard: float = typer.Option(0.0, "--range-guard", min=0.0, help="Alone mode: brake a joint whose range value is within this of V (0: pure bang-bang)."),
    field: Optional[Path] = typer.Option(None, "--field", help="learned-extension mode: the relaxation field file (default: the shipped one; another's record is written beside it)."),
    mode: str = typer.Option("union", "--mode", help="union: verify the learned extension of the braking set (lookahead policy); alone: verify {V >= delta} by itself (bang-bang policy); braking-extension: verify the relaxation c of the braking value's cylinder term (plan-then-brake policy, no weights); learned-extension: verify the offset of the learned relaxation field (svmpc value kuka-relaxation)."),
) -> None:
    """Find the level delta with P(failure) <= eps at confidence 1 - beta; save it beside the weights."""
    from svmpc.config.kuka_scenario import load_kuka_scenario

    if mode not in ("union", "alone", "braking-extension", "learned-extension"):
        raise typer.BadParameter(f"--mode must be 'union', 'alone', 'braking-extension' or 'learned-extension', got '{mode}'")
    if field is not None and mode != "learned-extension":
        raise typer.BadParameter("--field is for --mode learned-extension")
    loaded = load_kuka_scenario(scenario)
    if mode in ("braking-extension", "learned-extension"):
        _verify_braking_extension(loaded, eps, beta, seed, volume_samples, learned=mode == "learned-extension",
                                  field_path=field)
    elif mode == "union":
        _verify_union(loaded, eps, beta, seed, checkpoint, volume_samples)
    else:
        _verify_alone(loaded, eps, beta, seed, checkpoint, volume_samples, range_guard)


def _named_progress_bars():
    """A report(name, done, total) callback: one rich bar per name on a terminal, plain lines in a log."""
    from svmpc.progress_report import named_progress

    return named_progress()


def _with_rollout_bar(steps: int, run):
    """run(report) under a progress bar over the rollouts' control steps (plain lines in a log)."""
    from svmpc.progress_report import named_progress

    with named_progress() as report:
        return run(report)


def _verify_braking_extension(loaded, eps: float, beta: float, seed: int, volume_samples: int,
                              learned: bool = False, field_path: Optional[Path] = None) -> None:
    from svmpc.errors import ConvergenceError
    from svmpc.safety.learned.braking_extension import save_extension_verification, verify_braking_extension
    from svmpc.safety.learned.relaxation_field import FIELD_PATH, load_field
    from svmpc.safety.learned.verification import required_samples

    field = load_field(loaded, field_path or FIELD_PATH)[0] if learned else None
    record_path = None if field_path is None else field_path.with_suffix(".verification.json")
    typer.echo(f"N = {required_samples(eps, beta)} samples per set (eps={eps:g}, beta={beta:g}), "
               f"horizon {loaded.task.steps} steps, plan-then-brake policy"
               + (f", learned relaxation field {field.params_sha256()[:12]}" if learned else ""))
    result = _with_rollout_bar(loaded.task.steps, lambda report: verify_braking_extension(
        loaded, eps=eps, beta=beta, seed=seed, volume_samples=volume_samples, progress=report, field=field))
    path = save_extension_verification(result, loaded, _command_line(), record_path, field=field)
    vol = result.volume
    widest = ("E_0.03 (braking path short of clearing the cylinder by <= 3 cm)" if not learned else
              "{r <= c_theta + 1 cm} (braking path short of clearing the cylinder by at most the field + 1 cm)")
    typer.echo(f"calibration: {result.calibration_violations} of {result.calibration_samples} states of "
               f"{widest} failed or missed the braking set; rounds {list(result.round_log)}")
    if result.passed:
        name = "offset of c_theta" if learned else "level c"
        typer.echo(f"{name} = {result.level:.4f}: {result.violations} violations in N = {result.samples}, "
                   f"eps = {result.eps_achieved:.4f} at confidence 1 - {result.rounds}x{beta:g}")
    typer.echo(f"volume (of {vol['samples']} box samples): braking {vol['braking_fraction']:.4f}, "
               f"extension {vol['extension_fraction']:.4f}, union/braking {vol['ratio_union_to_braking']:.4f}"
               + (f"; the constant relaxation's extension {vol['constant_extension_fraction']:.4f}"
                  if "constant_extension_fraction" in vol else ""))
    typer.echo(f"saved {path}")
    if not result.passed:
        raise ConvergenceError(f"no extension of the braking set verified at eps={eps:g} after {result.rounds} rounds "
                               f"(eps achieved {result.eps_achieved:.4f}). {result.note}")


def _verify_union(loaded, eps: float, beta: float, seed: int, checkpoint: Optional[Path], volume_samples: int) -> None:
    from svmpc.errors import ConvergenceError
    from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction
    from svmpc.safety.learned.verification import required_samples, save_union_verification, verify_union

    union = BrakingUnionValueFunction.load(loaded, path=checkpoint, delta=0.0)
    typer.echo(f"N = {required_samples(eps, beta)} samples per set (eps={eps:g}, beta={beta:g}), "
               f"horizon {loaded.task.steps} steps, braking-lookahead policy")
    result = _with_rollout_bar(loaded.task.steps, lambda report: verify_union(
        union, loaded, eps, beta, seed, volume_samples=volume_samples, progress=report))
    path = save_union_verification(result, union, loaded, _command_line())
    vol = result.volume
    typer.echo(f"calibration: {result.calibration_violations} of {result.calibration_samples} extension states "
               f"failed or missed the braking set; rounds {list(result.round_log)}")
    if result.passed:
        typer.echo(f"delta = {result.delta:.4f}: {result.violations} violations in N = {result.samples}, "
                   f"eps = {result.eps_achieved:.4f} at confidence 1 - {result.rounds}x{beta:g}")
    typer.echo(f"braking-set check: {result.braking_check_violations} of {result.braking_check_samples} failed")
    typer.echo(f"volume (of {vol['samples']} box samples): braking {vol['braking_fraction']:.4f}, "
               f"extension {vol['extension_fraction']:.4f}, union/braking {vol['ratio_union_to_braking']:.4f}")
    typer.echo(f"saved {path}")
    if not result.passed:
        raise ConvergenceError(f"no extension verified at eps={eps:g} after {result.rounds} rounds "
                               f"(eps achieved {result.eps_achieved:.4f}); the union is the braking set. {result.note}")


def _verify_alone(loaded, eps: float, beta: float, seed: int, checkpoint: Optional[Path], volume_samples: int,
                  range_guard: float) -> None:
    from svmpc.errors import ConvergenceError
    from svmpc.safety.learned.learned_value_function import LearnedValueFunction
    from svmpc.safety.learned.verification import required_samples, save_verification, verify

    vf = LearnedValueFunction.load(loaded, path=checkpoint, delta=0.0, range_guard=range_guard)
    typer.echo(f"N = {required_samples(eps, beta)} samples per set (eps={eps:g}, beta={beta:g}), "
               f"horizon {loaded.task.steps} steps")
    result = _with_rollout_bar(loaded.task.steps, lambda report: verify(
        vf, loaded, eps, beta, seed, volume_samples=volume_samples, progress=report))
    path = save_verification(result, vf, loaded, _command_line())
    vol = result.volume
    typer.echo(f"delta = {result.delta:.4f}: {result.violations} violations in N = {result.samples}, "
               f"eps = {result.eps_achieved:.4f} at confidence 1 - {result.rounds}x{beta:g} "
               f"({'passed' if result.passed else 'FAILED'}; {result.rounds} test round(s))")
    typer.echo(f"safe-set volume (of {vol['samples']} box samples): learned {vol['learned_fraction']:.4f}, "
               f"braking {vol['braking_fraction']:.4f}, ratio {vol['ratio_learned_to_braking']:.3f}")
    typer.echo(f"saved {path}")
    if not result.passed:
        raise ConvergenceError(f"verification missed eps={eps:g} after {result.rounds} rounds (eps achieved {result.eps_achieved:.4f})")
