"""What an arm run's jobs depend on beyond its settings, for its job record's fingerprint (``--resume``).

The scenario (its task, seed and steps included), its safety hash and the
SHA-256 of its URDF: a record written for another arm, other obstacles or an
edited URDF names another run, and ``--resume`` refuses it in one line.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from svmpc.scenarios.arm_scenario import ArmScenario


def file_sha256(path: str | Path) -> str | None:
    """SHA-256 of the file's bytes; None if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def arm_run_identity(scenario: ArmScenario) -> dict[str, Any]:
    """The scenario, its safety hash, its URDF's SHA-256 and its node backend (JSON-compatible)."""
    return {"scenario": scenario.to_dict(), "safety_hash": scenario.safety_hash(),
            "urdf_sha256": file_sha256(scenario.robot.urdf_path), "node_backend": scenario.node_backend}
