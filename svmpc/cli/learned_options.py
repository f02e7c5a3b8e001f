"""The options of ``svmpc value ... --learned``, one definition for ``value dubins`` and ``value --scenario F``."""

from __future__ import annotations

from typing import Any

import typer

from svmpc.config.limits import MAX_SEED

LEARNED = "Learned value (--learned)"


def learned_option() -> Any:
    return typer.Option(False, "--learned", rich_help_panel=LEARNED, help="Train a DeepReach value instead and "
                        "compare its zero level set with the grid's (--out: a checkpoint folder).")


MAX_TRAINING_MINUTES = 7 * 24 * 60.0  # a week: a finite budget (inf passed typer's min= and crashed the schedule)
MAX_TIME_HORIZON_S = 100.0  # V(x, T)'s horizon: finite (inf wrote a checkpoint with horizon Infinity)


def at_most(bound: float) -> Any:
    """A typer callback refusing a value above ``bound`` (inf included) without widening the help's range."""
    def check(value: float) -> float:
        if value is not None and not value <= bound:
            raise typer.BadParameter(f"must be at most {bound:g}, got {value:g}")
        return value

    return check


def minutes_option() -> Any:
    return typer.Option(3.0, "--minutes", min=0.05, callback=at_most(MAX_TRAINING_MINUTES),
                        help="Training wall-time budget.", rich_help_panel=LEARNED)


def seed_option() -> Any:
    return typer.Option(0, "--seed", min=0, max=MAX_SEED, help="Training and comparison seed.",
                        rich_help_panel=LEARNED)


def width_option() -> Any:
    return typer.Option(64, "--width", min=4, max=1024, help="Hidden width of the network.", rich_help_panel=LEARNED)


def samples_option() -> Any:
    return typer.Option(200_000, "--samples", min=1000, help="Uniform states of the comparison.",
                        rich_help_panel=LEARNED)


def time_horizon_option() -> Any:
    return typer.Option(1.5, "--time-horizon", min=0.01, callback=at_most(MAX_TIME_HORIZON_S),
                        help="Horizon T (s) of V(x, T).", rich_help_panel=LEARNED)
