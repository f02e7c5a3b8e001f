"""``svmpc value kuka --train``, ``svmpc verify kuka`` and the learned value of a planar scenario (``svmpc value dubins --learned``): learned values.

Importing this module also registers ``--value learned`` and ``extended`` for ``svmpc kuka``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.verbs import value_app, verify_app
from svmpc.config.limits import MAX_SEED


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
        record = None if ckpt.verification is None else asdict(ckpt.verification)
        typer.echo(json.dumps({"manifest": ckpt.manifest, "verification": record}, indent=1))
        return
    import jax

    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem
    from svmpc.safety.learned.training import TrainingConfig, train as run_training
    from svmpc.safety.learned.value_model import params_to_numpy

    config = TrainingConfig(minutes=minutes, seed=seed)
    typer.echo(f"training on {jax.devices()[0]} for at most {minutes:g} min (scenario '{loaded.name}')")
    folder.mkdir(parents=True, exist_ok=True)
    result = run_training(ArmValueProblem(ArmSafetySpec.from_scenario(loaded)), config, log_path=log or folder / "loss_log.txt")
    path = save_checkpoint(folder, params_to_numpy(result.params), result.model.network, result.model.horizon,
                           result.model.output_scale, loaded, result.summary(), _command_line())
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; final losses {result.final_losses}")
    typer.echo(f"change between the last two time levels: {result.time_level_change}")
    typer.echo(f"saved {path} (verify it with 'svmpc verify kuka')")


@verify_app.command("kuka")
def verify_kuka(
    eps: float = typer.Option(0.01, "--eps", help="Failure-probability bound to certify."),
    beta: float = typer.Option(1e-6, "--beta", help="1 - confidence."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Sampling seed."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help="union mode: checkpoint folder (default: the shipped one)."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Scenario TOML (default: the shipped one)."),
    volume_samples: int = typer.Option(50_000, "--volume-samples", min=1000, help="Monte Carlo samples of the safe-set volumes."),
    mode: str = typer.Option("union", "--mode", help="union: the learned value's extension of the braking set (lookahead policy), written beside the weights; extended (or braking-extension): the relaxation c of the braking value's cylinder term (plan-then-brake policy, no weights)."),
) -> None:
    """Find the verified level with P(failure) <= eps at confidence 1 - beta and save its record."""
    from svmpc.config.kuka_scenario import load_kuka_scenario
    from svmpc.errors import ConvergenceError
    from svmpc.safety.learned.verification import required_samples

    if mode not in ("union", "extended", "braking-extension"):
        raise typer.BadParameter(f"--mode must be 'union' or 'extended', got '{mode}'")
    loaded = load_kuka_scenario(scenario)
    policy = "braking-lookahead" if mode == "union" else "plan-then-brake"
    typer.echo(f"N = {required_samples(eps, beta)} samples per set (eps={eps:g}, beta={beta:g}), "
               f"horizon {loaded.task.steps} steps, {policy} policy")
    with _named_progress_bars() as report:
        if mode == "union":
            from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction, save_union_record, verify_union

            union = BrakingUnionValueFunction.load(loaded, path=checkpoint, delta=0.0)
            record = verify_union(union, loaded, _command_line(), eps, beta, seed, volume_samples, progress=report)
            path = save_union_record(record, union)
        else:
            from svmpc.safety.braking_extension import save_extension_record, verify_braking_extension

            record = verify_braking_extension(loaded, _command_line(), eps=eps, beta=beta, seed=seed,
                                              volume_samples=volume_samples, progress=report)
            path = save_extension_record(record)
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


def _named_progress_bars():
    """A report(name, done, total) callback: one rich bar per name on a terminal, plain lines in a log."""
    from svmpc.progress_report import named_progress

    return named_progress()


def learned_scenario_value(minutes: float, seed: int, width: int, samples: int, out: Optional[Path],
                           scenario: Path, cache: Path, horizon: float) -> None:
    """``svmpc value --scenario F --learned``: any planar scenario (see :func:`learned_value`)."""
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario

    _check_out(out)
    loaded = load_scenario(scenario)
    learned_value(minutes, seed, width, samples, out, horizon, loaded, loaded,
                  lambda: resolve_value(loaded, None, cache)[0])


def _check_out(out: Optional[Path]) -> None:
    if out is not None:
        from svmpc.cli.output_paths import check_output_dir

        check_output_dir(out)  # before the training, not after it


def learned_value(minutes: float, seed: int, width: int, samples: int, out: Optional[Path], horizon: float,
                  generic, hashed, grid) -> None:  # type: ignore[no-untyped-def]
    """Train a DeepReach value of ``generic`` (a generic scenario) by the HJ residual, print the agreement of
    its zero level set with the grid value ``grid()``, and save it to ``out`` (a checkpoint folder bound to
    ``hashed``'s safety hash) when given."""
    from svmpc.safety.learned.checkpoint import save_checkpoint
    from svmpc.safety.learned.training import TrainingConfig
    from svmpc.safety.learned.value_model import params_to_numpy
    from svmpc.studies.learned_grid_comparison import compare_with_grid, train_scenario_value

    config = TrainingConfig(minutes=minutes, seed=seed, width=width, horizon=horizon, final_learning_rate=1e-5)
    vf, result = train_scenario_value(generic, config)
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; final losses {result.final_losses}")
    rows = compare_with_grid(vf, generic, grid(), samples, seed)
    typer.echo("| value | sign agreement | IoU of {V >= 0} | false safe | false unsafe |\n|---|---|---|---|---|")
    for name, row in rows.items():
        typer.echo(row.line(name))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(out, params_to_numpy(result.params), result.model.network, result.model.horizon,
                        result.model.output_scale, hashed, result.summary(), _command_line())
        typer.echo(f"saved {out}")
