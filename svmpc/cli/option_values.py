"""Command-line values shared by every command: horizons lists, checked against the limits policy."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from svmpc.config.limits import MAX_HORIZON, MIN_HORIZON, check_horizon, check_seed, check_steps, check_trials
from svmpc.errors import ConfigError


def check_run_options(out: Path, trials: Optional[int] = None, seed: Optional[int] = None,
                      horizon: Optional[int] = None, steps: Optional[int] = None) -> None:
    """The limits policy on a batch command's options (those given, in this order), then ``--out``, before
    anything runs; ``--steps`` here is at least 1."""
    from svmpc.cli.output_paths import check_output_dir

    if trials is not None:
        check_trials(trials)
    if seed is not None:
        check_seed(seed)
    if horizon is not None:
        check_horizon(horizon)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    check_output_dir(out)


def parse_horizons(text: str, option: str = "--horizons") -> tuple[int, ...]:
    """Comma-separated, distinct horizons in [MIN_HORIZON, MAX_HORIZON]; empty items are refused."""
    parts = [part.strip() for part in str(text).split(",")]
    if any(not part for part in parts):
        raise ConfigError(f"{option}: empty item in {text!r:.80}; expected integers separated by single commas")
    horizons = []
    for part in parts:
        if not part.isdigit() or len(part) > len(str(MAX_HORIZON)):
            raise ConfigError(f"{option}: {part!r:.40} is not an integer in [{MIN_HORIZON}, {MAX_HORIZON}]")
        horizons.append(check_horizon(int(part), option))
    if len(set(horizons)) != len(horizons):
        raise ConfigError(f"{option}: duplicate horizon in {text!r:.80}; give each horizon once")
    return tuple(horizons)


def parse_numbers(text: str, option: str) -> tuple[float, ...]:
    """Comma-separated numbers, else one ConfigError line naming ``option``."""
    try:
        return tuple(float(part) for part in str(text).split(","))
    except ValueError:
        raise ConfigError(f"{option}: expected comma-separated numbers, got {text!r:.60}") from None


def parse_sweep_grid(text: str, option: str = "--grid"):
    """``'horizon=10,20 disturbance=0,0.5'``: space-separated NAME=V1,V2,... items, each parameter once."""
    from svmpc.simulation.disturbance_models import parse_disturbance_levels
    from svmpc.studies.sweep_grid import SWEEP_PARAMETERS, SweepGrid, split_grid

    values = split_grid(text, option, SWEEP_PARAMETERS, "horizon=10,20,40 disturbance=0,0.1,0.2")
    fields = {}
    if "horizon" in values:
        fields["horizons"] = parse_horizons(values["horizon"], f"{option} horizon")
    for name, key in (("disturbance", "disturbances"), ("mismatch", "mismatches"), ("margin", "margins")):
        if name in values:
            if any(not part.strip() for part in values[name].split(",")):
                raise ConfigError(f"{option} {name}: empty item in {values[name]!r:.60}")
            if name == "margin":  # SweepGrid checks each margin and that they are distinct
                fields[key] = parse_numbers(values[name], f"{option} {name}")
            else:
                fields[key] = parse_disturbance_levels(values[name], f"{option} {name}")
    return SweepGrid(**fields)
