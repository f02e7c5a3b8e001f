"""Rebuild a system from the plain description stored in artifacts."""

from __future__ import annotations

import math
from typing import Any, Mapping

from svmpc.errors import ArtifactError, ConfigError
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.double_integrator import DoubleIntegrator


def describe_system(system: ControlAffineSystem) -> dict[str, Any]:
    """A JSON-compatible description from which :func:`system_from_description` rebuilds it."""
    if isinstance(system, DoubleIntegrator):
        return {"kind": "double_integrator", "params": {
            "max_acceleration": system.max_acceleration, "max_speed": system.max_speed,
            "wall": system.wall}}
    from svmpc.systems.jax_system import JaxControlAffineSystem

    if isinstance(system, JaxControlAffineSystem):
        from svmpc.systems.builtin_systems import BUILTIN_SYSTEMS

        kind = "builtin" if system.name in BUILTIN_SYSTEMS else "user"
        return {"kind": kind, "name": system.name, "params": dict(system.parameters),
                "description": system.describe()}
    raise ArtifactError(f"cannot describe system of type {type(system).__name__}")


def system_from_description(description: Mapping[str, Any]) -> ControlAffineSystem:
    """Inverse of :func:`describe_system`."""
    if not isinstance(description, Mapping):
        raise ArtifactError("artifact metadata: 'system' must be a table")
    kind, params = description.get("kind"), description.get("params", {})
    if not isinstance(params, Mapping):
        raise ArtifactError("artifact metadata: system 'params' must be a table")
    for name, value in params.items():
        if kind != "user" and (isinstance(value, bool) or not isinstance(value, (int, float))
                               or not math.isfinite(value)):
            raise ArtifactError(f"artifact describes system '{kind}' with parameter {name} = {value!r:.40}, "
                                f"not a finite number")
    try:
        if kind == "dubins_car":
            raise ArtifactError("this value was made for the removed [vehicle] scenario format: recompute it "
                                "(svmpc value dubins)")
        if kind == "double_integrator":
            if not all(value > 0.0 for value in params.values()):
                raise ArtifactError(f"artifact describes a double integrator with non-positive limits {params}")
            return DoubleIntegrator(**params)
        if kind == "builtin":
            from svmpc.systems.builtin_systems import builtin_system

            return builtin_system(str(description.get("name")), params)
        if kind == "user":
            raise ArtifactError(
                f"this value was computed for the user system '{description.get('name')}', which cannot be "
                f"rebuilt from the file: load it with the system (svmpc.safety.load_value(path, scenario))")
    except (TypeError, ValueError, ConfigError) as exc:
        raise ArtifactError(f"artifact describes system '{kind}' with bad parameters: {exc}") from None
    raise ArtifactError(f"artifact names an unknown system kind {kind!r}")
