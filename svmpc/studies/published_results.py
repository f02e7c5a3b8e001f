"""Published figures that belong beside a study of a shipped scenario (the paper's Table I).

They are shown only when the study's safety hash is that shipped scenario's: beside any other
map they would compare unlike things.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class PublishedTable:
    """A table from the literature: method row -> (success rate, share with higher cost), as printed."""

    scenario: str  # the shipped scenario it was measured on (svmpc.scenarios.shipped)
    citation: str
    rows: Mapping[str, tuple[str, str]]


PUBLISHED = (
    PublishedTable("dubins", "Wang, Jordana, Righetti and Bansal, Table I", {
        "SV-MPC (10)": ("100%", "93.62%"),
        "SV-MPC (20)": ("100%", "-"),
        "SV-MPC (40)": ("99%", "9.68%"),
        "Baseline (10)": ("80%", "89.47%"),
        "Baseline (20)": ("90%", "45.98%"),
        "Baseline (40)": ("98%", "6.45%"),
    }),
)


def published_for(results: Mapping[str, Any]) -> PublishedTable | None:
    """The published table of the shipped scenario whose safety hash ``results`` records, if any."""
    safety_hash = results.get("safety_hash")
    if safety_hash is None:
        return None
    return next((table for table in PUBLISHED if _shipped_hash(table.scenario) == safety_hash), None)


@functools.lru_cache(maxsize=None)
def _shipped_hash(name: str) -> str:
    """The safety hash of a shipped scenario (loading it builds its system: once per process)."""
    from svmpc.scenarios.shipped import load_shipped

    return load_shipped(name).safety_hash()
