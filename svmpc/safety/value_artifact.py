"""The grid value-function artifact: an ``.npz`` readable with numpy alone.

Arrays (all plain numpy, ``np.load(path)`` reads them):

``values``      V at the grid nodes, float32, shape = grid shape (axes in ``axis_names`` order)
``lower``       float64 (ndim,)  lower bound of each axis (first node)
``upper``       float64 (ndim,)  upper bound (last node; for a periodic axis the period end)
``shape``       int64 (ndim,)    nodes per axis
``periodic``    bool (ndim,)     which axes wrap around
``axis_names``  str (ndim,)      e.g. px, py, theta, v
``metadata``    0-d str          JSON: format version, system description, scenario
                                 contents and ``safety_hash``, solver settings,
                                 convergence report, software versions, creation time

Writing goes to a temporary file in the target directory that is renamed over
the destination, so an interrupted write never leaves a corrupt artifact.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.atomic_files import write_atomically
from svmpc.errors import ArtifactError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.registry import system_from_description

FORMAT = "svmpc-grid-value"
FORMAT_VERSION = 1
_REQUIRED = ("values", "lower", "upper", "shape", "periodic", "axis_names", "metadata")


def save_value_function(vf: GridValueFunction, path: str | Path) -> Path:
    """Write ``vf`` atomically to ``path`` (``.npz``)."""
    path = Path(path)
    metadata = dict(vf.metadata)
    metadata.setdefault("format", FORMAT)
    metadata.setdefault("format_version", FORMAT_VERSION)
    spec = vf.spec
    arrays = {
        "values": vf.values.astype(np.float32),
        "lower": np.asarray(spec.lower, dtype=np.float64),
        "upper": np.asarray(spec.upper, dtype=np.float64),
        "shape": np.asarray(spec.shape, dtype=np.int64),
        "periodic": np.asarray(spec.periodic, dtype=bool),
        "axis_names": np.asarray(spec.axis_names, dtype=str),
        "metadata": np.asarray(json.dumps(metadata, sort_keys=True)),
    }

    def write(temporary: str) -> None:
        with open(temporary, "wb") as handle:  # a handle: np.savez would append .npz to a name
            np.savez(handle, **arrays)
            handle.flush()
            os.fsync(handle.fileno())

    return write_atomically(path, write)


def read_value_function(path: str | Path, system: ControlAffineSystem | None = None) -> GridValueFunction:
    """Read an artifact, validating its structure (not yet its scenario).

    ``system`` is the system the value belongs to; without it, the system is rebuilt
    from the artifact's description (possible for built-in systems only).
    """
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"value-function file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [key for key in _REQUIRED if key not in data.files]
            if missing:
                raise ArtifactError(f"{path}: not an svmpc value function (missing {', '.join(missing)})")
            arrays = {key: data[key] for key in _REQUIRED}
    except ArtifactError:
        raise
    except Exception as exc:  # zipfile / format errors from a corrupt file
        raise ArtifactError(f"{path}: unreadable value-function file ({exc.__class__.__name__}: {exc})") from None
    try:
        metadata = json.loads(str(arrays["metadata"]))
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"{path}: metadata is not valid JSON ({exc})") from None
    if metadata.get("format") != FORMAT:
        raise ArtifactError(f"{path}: unknown format {metadata.get('format')!r}, expected {FORMAT!r}")
    spec = GridSpec(
        lower=tuple(float(v) for v in arrays["lower"]),
        upper=tuple(float(v) for v in arrays["upper"]),
        shape=tuple(int(n) for n in arrays["shape"]),
        periodic=tuple(bool(p) for p in arrays["periodic"]),
        axis_names=tuple(str(a) for a in arrays["axis_names"]),
    )
    values = arrays["values"]
    if values.shape != spec.shape:
        raise ArtifactError(f"{path}: values of shape {values.shape} but grid shape {spec.shape}")
    if not np.all(np.isfinite(values)):
        raise ArtifactError(f"{path}: value array contains NaN or inf")
    if system is None:
        system = system_from_description(metadata.get("system", {}))
    return GridValueFunction(values, spec, system, metadata)


def check_scenario_hash(vf: GridValueFunction, expected_hash: str, source: str) -> None:
    """Refuse a value function made for another scenario."""
    recorded = vf.metadata.get("safety_hash")
    if recorded != expected_hash:
        name = vf.metadata.get("scenario", {}).get("name", "?")
        raise ArtifactError(
            f"{source} was made for another scenario ('{name}', safety hash {str(recorded)[:12]}) "
            f"than the one in use (hash {expected_hash[:12]}); recompute it with "
            f"'svmpc value dubins --scenario FILE --out PATH'"
        )


def metadata_summary(metadata: dict[str, Any]) -> str:
    """One line describing an artifact's origin."""
    report = metadata.get("convergence", {})
    return (
        f"scenario '{metadata.get('scenario', {}).get('name', '?')}', "
        f"converged={report.get('converged')}, residual={report.get('residual', float('nan')):.2e}"
    )
