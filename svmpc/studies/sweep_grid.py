"""The cells of a parameter sweep: horizon x disturbance bound x model mismatch x value margin."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from svmpc.config.limits import MAX_SWEEP_CELLS, MAX_SWEEP_GRID_CHARS, check_horizon, check_value_margin
from svmpc.errors import ConfigError
from svmpc.simulation.disturbance_models import check_disturbance_levels
from svmpc.simulation.model_mismatch import check_mismatch

#: parameter name in --grid -> what it sets
SWEEP_PARAMETERS = {
    "horizon": "the MPC planning horizon (steps) of SV-MPC and the baseline",
    "disturbance": "the plant's disturbance bound B: B x a planar scenario's [disturbance] table; on an arm, "
                   "B rad/s^2 on every joint's acceleration",
    "mismatch": "model error K: a planar plant's control box x (1 - 0.1 K); an arm's link masses and inertias "
                "x (1 + 0.1 K)",
    "margin": "SV-MPC's value margin m: its terminal constraint V(x_h) >= m (default: the scenario's own)",
}


@dataclass(frozen=True)
class SweepCell:
    """One study of the sweep."""

    horizon: int
    disturbance: float
    mismatch: float
    margin: float | None = None  # None: the scenario's own

    def to_dict(self) -> dict[str, float | None]:
        return {"horizon": self.horizon, "disturbance": self.disturbance, "mismatch": self.mismatch,
                "margin": self.margin}


@dataclass(frozen=True)
class SweepGrid:
    """The values of every swept parameter (a parameter left out of --grid has one value)."""

    horizons: tuple[int, ...] = (20,)
    disturbances: tuple[float, ...] = (0.0,)
    mismatches: tuple[float, ...] = (0.0,)
    margins: tuple[float | None, ...] = (None,)

    def __post_init__(self) -> None:
        for horizon in self.horizons:
            check_horizon(horizon, "--grid horizon")
        if not self.horizons or len(set(self.horizons)) != len(self.horizons):
            raise ConfigError(f"--grid horizon: expected distinct horizons, got {list(self.horizons)}")
        check_disturbance_levels(tuple(self.disturbances), "--grid disturbance")
        for mismatch in self.mismatches:
            check_mismatch(mismatch, "--grid mismatch")
        if not self.mismatches or len(set(self.mismatches)) != len(self.mismatches):
            raise ConfigError(f"--grid mismatch: expected distinct values, got {list(self.mismatches)}")
        for margin in self.margins:
            if margin is not None:
                check_value_margin(margin)
        if not self.margins or len(set(self.margins)) != len(self.margins):
            raise ConfigError(f"--grid margin: expected distinct margins, got {list(self.margins)}")
        count = len(self.horizons) * len(self.disturbances) * len(self.mismatches) * len(self.margins)
        if count > MAX_SWEEP_CELLS:
            raise ConfigError(f"--grid: {count} cells, more than the {MAX_SWEEP_CELLS} a sweep may have; "
                              f"split it into several sweeps")

    def cells(self) -> list[SweepCell]:
        """Every combination, horizon slowest, margin fastest."""
        return [SweepCell(*values) for values in itertools.product(self.horizons, self.disturbances,
                                                                   self.mismatches, self.margins)]

    def to_dict(self) -> dict[str, list]:
        return {"horizon": list(self.horizons), "disturbance": list(self.disturbances),
                "mismatch": list(self.mismatches), "margin": list(self.margins)}


def split_grid(text: str, option: str, known: tuple[str, ...] | dict, example: str, whose: str = "") -> dict[str, str]:
    """``--grid`` text -> {NAME: "V1,V2,..."}: space-separated NAME=V1,V2,... items, each a known
    parameter, each once (``example`` is the grid an empty text is told to look like; ``whose`` follows
    "unknown parameter X", e.g. " for an arm")."""
    text = str(text)
    if len(text) > MAX_SWEEP_GRID_CHARS:
        raise ConfigError(f"{option}: {len(text):,} characters, more than the {MAX_SWEEP_GRID_CHARS:,} a grid may have")
    items = text.split()
    if not items:
        raise ConfigError(f"{option}: empty; expected e.g. '{example}'")
    values: dict[str, str] = {}
    for item in items:
        name, equals, listed = item.partition("=")
        if not equals or not name:
            raise ConfigError(f"{option}: {item!r:.40} is not NAME=V1,V2,...; expected e.g. 'horizon=10,20'")
        if name not in known:
            raise ConfigError(f"{option}: unknown parameter {name!r:.40}{whose}; known: {', '.join(known)}")
        if name in values:
            raise ConfigError(f"{option}: parameter {name!r} given twice")
        values[name] = listed
    return values
