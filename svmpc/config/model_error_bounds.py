"""``[model_error]`` of an arm scenario: how far the arm's model may be off (svmpc.safety.model_error checks it)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from svmpc.config.toml_fields import read_float, reject_unknown_keys
from svmpc.errors import ConfigError

MAX_INERTIA_SHARE = 0.5  # a link's mass stays at least half the model's


@dataclass(frozen=True)
class ModelErrorBounds:
    """How far the arm's model may be off: link inertias +/- ``inertia`` (relative), unmodelled friction."""

    inertia: float = 0.0
    damping: float = 0.0  # N·m·s/rad
    coulomb: float = 0.0  # N·m
    observer: bool = False  # the controller's torques pass a TorqueObserver (the check assumes so)

    def __post_init__(self) -> None:
        if not isinstance(self.observer, bool):
            raise ConfigError(f"model_error.observer must be true or false, got {self.observer!r}")
        for name in ("inertia", "damping", "coulomb"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"model_error.{name} must be a finite number >= 0, got {value!r}")
        if self.inertia >= MAX_INERTIA_SHARE:
            raise ConfigError(f"model_error.inertia must be below {MAX_INERTIA_SHARE:g}, got {self.inertia:g}")

    def to_dict(self) -> dict[str, Any]:
        return {"inertia": self.inertia, "damping": self.damping, "coulomb": self.coulomb, "observer": self.observer}


def parse_model_error(table: Mapping[str, Any], where: str) -> ModelErrorBounds:
    """``[model_error]``: inertia (relative, default 0), damping (N·m·s/rad), coulomb (N·m), observer (bool)."""
    reject_unknown_keys(table, {"inertia", "damping", "coulomb", "observer"}, where)
    observer = table.get("observer", False)
    if not isinstance(observer, bool):
        raise ConfigError(f"{where}.observer: expected true or false, got {observer!r}")
    return ModelErrorBounds(*(read_float(table, key, where, default=0.0) for key in ("inertia", "damping", "coulomb")),
                            observer=observer)
