"""The learned value of a planar scenario (``svmpc value dubins --learned``).

An arm's learned and extended values are ``svmpc value --scenario ARM --learned`` and
``svmpc verify --scenario ARM --mode learned|extended`` (:mod:`svmpc.cli.arm_value_commands`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer


def command_line() -> str:
    """The command line as run, for the records a command writes."""
    return "svmpc " + " ".join(sys.argv[1:])


def learned_scenario_value(minutes: float, seed: int, width: int, samples: int, out: Optional[Path],
                           scenario: Path, cache: Path, horizon: float) -> None:
    """``svmpc value --scenario F --learned``: train a DeepReach value of any planar scenario by the HJ
    residual, print the agreement of its zero level set with the scenario's grid value, and save it to
    ``out`` (a checkpoint folder bound to the scenario's safety hash) when given."""
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.safety.learned.checkpoint import save_checkpoint
    from svmpc.safety.learned.training import TrainingConfig
    from svmpc.safety.learned.value_model import params_to_numpy
    from svmpc.safety.scenario_value import resolve_value
    from svmpc.scenarios import load_scenario
    from svmpc.studies.learned_grid_comparison import compare_with_grid, train_scenario_value

    if out is not None:
        check_output_dir(out)  # before the training, not after it
    loaded = load_scenario(scenario)
    config = TrainingConfig(minutes=minutes, seed=seed, width=width, horizon=horizon, final_learning_rate=1e-5)
    vf, result = train_scenario_value(loaded, config)
    typer.echo(f"{result.iterations} iterations in {result.seconds:.0f} s; final losses {result.final_losses}")
    rows = compare_with_grid(vf, loaded, resolve_value(loaded, None, cache)[0], samples, seed)
    typer.echo("| value | sign agreement | IoU of {V >= 0} | false safe | false unsafe |\n|---|---|---|---|---|")
    for name, row in rows.items():
        typer.echo(row.line(name))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(out, params_to_numpy(result.params), result.model.network, result.model.horizon,
                        result.model.output_scale, loaded, result.summary(), command_line())
        typer.echo(f"saved {out}")
