"""A learned value's checkpoint: a folder with ``params.npz``, ``manifest.json`` and, once
verified, ``verification.json`` (a :class:`~svmpc.safety.learned.verification.VerificationRecord`).

``params.npz`` holds the network weights (``w0, b0, w1, ...``, float32).  The
manifest records how they were made (command, seed, iterations, losses, time,
software versions) and for which scenario (``safety_hash``): loading them for a
scenario with another hash is refused.  ``verification.json`` carries the
verified level and is tied to the weights by their SHA-256.  A scenario is anything with a
``name`` and a ``safety_hash()`` (an ArmScenario, a planar Scenario...).  Every file is
written to a temporary file and renamed over the destination.
"""

from __future__ import annotations

import hashlib
import json
import platform
import time
from dataclasses import dataclass
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.atomic_files import write_bytes_atomic, write_text_atomic
from svmpc.config.input_files import read_json_record, read_limited_bytes
from svmpc.config.limits import MAX_CHECKPOINT_PARAMS_BYTES, MAX_RECORD_FILE_BYTES
from svmpc.errors import ArtifactError
from svmpc.safety.learned.network import NetworkConfig
from svmpc.safety.learned.verification import VerificationRecord, load_record

FORMAT = "svmpc-learned-value"
FORMATS = (FORMAT, "svmpc-learned-arm-value")  # the second: checkpoints written before the generic path
FORMAT_VERSION = 1
PARAMS_FILE = "params.npz"
MANIFEST_FILE = "manifest.json"
VERIFICATION_FILE = "verification.json"
NumpyParams = list[tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Checkpoint:
    """Loaded weights, their manifest and (if present and current) the verification record."""

    path: Path
    params: NumpyParams
    network: NetworkConfig
    horizon: float
    output_scale: float
    manifest: dict[str, Any]
    verification: VerificationRecord | None
    params_sha256: str


def default_checkpoint_path() -> Path:
    """The arm's shipped checkpoint: the DeepReach value trained by the HJ residual (``kuka_deepreach``)."""
    return Path(str(resources.files("svmpc.safety.learned") / "checkpoints" / "kuka_deepreach"))


def software_versions() -> dict[str, str]:
    """Versions of the packages a checkpoint depends on."""
    versions = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "optax", "numpy", "pin", "svmpc"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def atomic_write_json(path: Path, data: dict[str, Any]) -> None:
    """JSON (sorted keys, indented) written atomically."""
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")


def save_checkpoint(
    folder: str | Path,
    params: NumpyParams,
    network: NetworkConfig,
    horizon: float,
    output_scale: float,
    scenario: Any,
    training: dict[str, Any],
    command: str,
) -> Path:
    """Write ``params.npz`` and ``manifest.json``; drops a stale ``verification.json``."""
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(params):
        arrays[f"w{i}"] = np.asarray(w, np.float32)
        arrays[f"b{i}"] = np.asarray(b, np.float32)
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    payload = buffer.getvalue()
    write_bytes_atomic(folder / PARAMS_FILE, payload)
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "scenario_name": scenario.name,
        "safety_hash": scenario.safety_hash(),
        "network": {"input_dim": network.input_dim, "width": network.width, "depth": network.depth, "omega0": network.omega0},
        "horizon_s": horizon,
        "output_scale": output_scale,
        "params_sha256": hashlib.sha256(payload).hexdigest(),
        "software": software_versions(),
        "training": training,
    }
    atomic_write_json(folder / MANIFEST_FILE, manifest)
    stale = folder / VERIFICATION_FILE
    if stale.exists():
        stale.unlink()
    return folder


def load_checkpoint(folder: str | Path, scenario: Any) -> Checkpoint:
    """Read and validate a checkpoint for ``scenario``; ArtifactError if missing, corrupt or foreign."""
    folder = Path(folder)
    manifest_path, params_path = folder / MANIFEST_FILE, folder / PARAMS_FILE
    if not manifest_path.is_file() or not params_path.is_file():
        raise ArtifactError(f"no learned-value checkpoint in {folder} (need {MANIFEST_FILE} and {PARAMS_FILE}); train one first")
    manifest = read_json_record(manifest_path, "checkpoint manifest", MAX_RECORD_FILE_BYTES, ArtifactError)
    network, horizon, output_scale = _checked_manifest(manifest_path, manifest)
    if manifest.get("safety_hash") != scenario.safety_hash():
        raise ArtifactError(
            f"{folder}: checkpoint was trained for scenario '{str(manifest.get('scenario_name'))[:60]}' with "
            f"another safety hash; retrain it for '{scenario.name}'"
        )
    payload = read_limited_bytes(params_path, "checkpoint weights", MAX_CHECKPOINT_PARAMS_BYTES, ArtifactError)
    digest = hashlib.sha256(payload).hexdigest()
    if digest != manifest.get("params_sha256"):
        raise ArtifactError(f"{params_path}: weights do not match the manifest (corrupt or replaced)")
    params = _checked_params(folder, payload, network)
    verification = read_verification(folder, digest, scenario)
    return Checkpoint(folder, params, network, horizon, output_scale, manifest, verification, digest)


# Bounds of a manifest's network: the shipped one is 13 -> 3 x 128 -> 1.
_MAX_INPUT_DIM, _MAX_WIDTH, _MAX_DEPTH = 64, 4096, 16


def _checked_manifest(path: Path, manifest: dict[str, Any]) -> tuple[NetworkConfig, float, float]:
    """The manifest's schema: format, string hashes, a bounded network, finite positive scales."""
    if manifest.get("format") not in FORMATS or manifest.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(f"{path}: not a {FORMAT} v{FORMAT_VERSION} checkpoint")
    for key in ("safety_hash", "params_sha256"):
        if not isinstance(manifest.get(key), str):
            raise ArtifactError(f"{path}: manifest '{key}' must be a string")
    net = manifest.get("network")
    if not isinstance(net, dict):
        raise ArtifactError(f"{path}: manifest 'network' must be a table")
    sizes = []
    for key, high in (("input_dim", _MAX_INPUT_DIM), ("width", _MAX_WIDTH), ("depth", _MAX_DEPTH)):
        value = net.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
            raise ArtifactError(f"{path}: manifest network '{key}' must be an integer in [1, {high}]")
        sizes.append(value)
    scales = []
    for value, name in ((net.get("omega0"), "network 'omega0'"), (manifest.get("horizon_s"), "'horizon_s'"),
                        (manifest.get("output_scale"), "'output_scale'")):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1e6:
            raise ArtifactError(f"{path}: manifest {name} must be a finite number > 0")
        scales.append(float(value))
    return NetworkConfig(*sizes, scales[0]), scales[1], scales[2]


def _checked_params(folder: Path, payload: bytes, network: NetworkConfig) -> NumpyParams:
    """The weights, each layer of the shape the manifest's network says."""
    import io

    sizes = [network.input_dim] + [network.width] * network.depth + [1]
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            params = [(np.asarray(data[f"w{i}"], np.float32), np.asarray(data[f"b{i}"], np.float32))
                      for i in range(network.depth + 1)]
    except Exception as exc:  # zip, header or key errors of a corrupt archive
        raise ArtifactError(f"{folder}: malformed checkpoint ({type(exc).__name__}: {exc})") from None
    for i, (w, b) in enumerate(params):
        if w.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
            raise ArtifactError(f"{folder}: layer {i} has weights {w.shape} and biases {b.shape}, not the "
                                f"manifest's network {sizes}")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise ArtifactError(f"{folder}: layer {i} holds NaN or inf weights")
    return params


def read_verification(folder: Path, params_sha256: str, scenario: Any) -> VerificationRecord | None:
    """The verification record if it exists and was made for these weights and scenario, else None."""
    path = folder / VERIFICATION_FILE
    if not path.is_file():
        return None
    data = read_json_record(path, "verification record", MAX_RECORD_FILE_BYTES, ArtifactError)
    if data.get("params_sha256") != params_sha256 or data.get("safety_hash") != scenario.safety_hash():
        return None  # stale: made for other weights or another scenario
    return load_record(path, scenario, str(data.get("mode")), params_sha256)
