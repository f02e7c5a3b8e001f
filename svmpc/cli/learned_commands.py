"""``svmpc value kuka --train`` and ``svmpc verify kuka`` (the arm path of the shipped kuka.toml: svmpc.cli.arm_value_commands) and the learned value of a planar scenario (``svmpc value dubins --learned``): learned values.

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


def _kuka_file(scenario: Optional[Path]) -> Path:
    """The scenario file of ``svmpc value kuka`` / ``verify kuka``: the shipped kuka.toml unless given."""
    from svmpc.config.toml_fields import shipped_scenario_path

    return scenario if scenario is not None else shipped_scenario_path("kuka.toml")


@value_app.command("kuka")
def value_kuka(
    train: bool = typer.Option(False, "--train", help="Train a new value function (otherwise: describe the checkpoint)."),
    minutes: float = typer.Option(30.0, "--minutes", min=0.01, help="Wall-time budget of the training run."),
    out: Optional[Path] = typer.Option(None, "--out", help="Checkpoint folder (default: the shipped one)."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Training seed."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Arm scenario TOML (default: the shipped kuka.toml)."),
    log: Optional[Path] = typer.Option(None, "--log", help="Loss log file (default: <out>/loss_log.txt)."),
) -> None:
    """Train (--train) or describe the learned safety value of the arm: 'svmpc value --scenario F --learned'."""
    from svmpc.cli.arm_value_commands import default_value_dir, train_arm_value
    from svmpc.safety.learned.checkpoint import default_checkpoint_path, load_checkpoint
    from svmpc.scenarios.arm_scenario import load_any_arm_scenario

    path = _kuka_file(scenario)
    if train:
        train_arm_value(path, minutes, seed, 128, out, log)  # the shipped checkpoint's width
        return
    loaded = load_any_arm_scenario(path)
    ckpt = load_checkpoint(out or default_value_dir(loaded) or default_checkpoint_path(), loaded)
    record = None if ckpt.verification is None else asdict(ckpt.verification)
    typer.echo(json.dumps({"manifest": ckpt.manifest, "verification": record}, indent=1))


@verify_app.command("kuka")
def verify_kuka(
    eps: float = typer.Option(0.01, "--eps", help="Failure-probability bound to certify."),
    beta: float = typer.Option(1e-6, "--beta", help="1 - confidence."),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Sampling seed."),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint", help="The value folder (default: the shipped records)."),
    scenario: Optional[Path] = typer.Option(None, "--scenario", help="Arm scenario TOML (default: the shipped kuka.toml)."),
    volume_samples: int = typer.Option(50_000, "--volume-samples", min=1000, help="Monte Carlo samples of the safe-set volumes."),
    mode: str = typer.Option("union", "--mode", help="union (or learned): the learned value's extension of the braking set; extended (or braking-extension): the braking set's relaxed extension. As 'svmpc verify --scenario F --mode M --value DIR'."),
) -> None:
    """Find the verified level with P(failure) <= eps at confidence 1 - beta and save its record."""
    from svmpc.cli.arm_value_commands import MODE_ALIASES, verify_arm_value

    mode = MODE_ALIASES.get(mode, mode)
    if mode not in ("learned", "extended"):
        raise typer.BadParameter(f"--mode must be 'union' (learned) or 'extended', got '{mode}'")
    verify_arm_value(_kuka_file(scenario), mode, checkpoint, eps, beta, seed, volume_samples)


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
