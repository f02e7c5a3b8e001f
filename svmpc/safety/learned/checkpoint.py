"""The learned value's checkpoint: a folder with ``params.npz``, ``manifest.json`` and, once
verified, ``verification.json``.

``params.npz`` holds the network weights (``w0, b0, w1, ...``, float32).  The
manifest records how they were made (command, seed, iterations, losses, time,
software versions) and for which scenario (``safety_hash``): loading them for a
scenario with another hash is refused.  ``verification.json`` carries the
verified level delta and is tied to the weights by their SHA-256.  Every file is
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
from svmpc.config.kuka_scenario import KukaScenario
from svmpc.errors import ArtifactError
from svmpc.safety.learned.network import NetworkConfig

FORMAT = "svmpc-learned-arm-value"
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
    verification: dict[str, Any] | None
    params_sha256: str


def default_checkpoint_path() -> Path:
    """The checkpoint svmpc uses by default: the DeepReach value fine-tuned on lookahead-policy labels."""
    return Path(str(resources.files("svmpc.safety.learned") / "checkpoints" / "kuka_default"))


def base_checkpoint_path() -> Path:
    """The shipped DeepReach-trained checkpoint (PDE loss only), the fine-tuning's starting point."""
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
    scenario: KukaScenario,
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


def load_checkpoint(folder: str | Path, scenario: KukaScenario) -> Checkpoint:
    """Read and validate a checkpoint for ``scenario``; ArtifactError if missing, corrupt or foreign."""
    folder = Path(folder)
    manifest_path, params_path = folder / MANIFEST_FILE, folder / PARAMS_FILE
    if not manifest_path.is_file() or not params_path.is_file():
        raise ArtifactError(f"no learned-value checkpoint in {folder} (need {MANIFEST_FILE} and {PARAMS_FILE}); train one with 'svmpc value kuka --train'")
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{manifest_path}: unreadable manifest ({exc})") from None
    if manifest.get("format") != FORMAT or manifest.get("format_version") != FORMAT_VERSION:
        raise ArtifactError(f"{manifest_path}: not a {FORMAT} v{FORMAT_VERSION} checkpoint")
    if manifest.get("safety_hash") != scenario.safety_hash():
        raise ArtifactError(
            f"{folder}: checkpoint was trained for scenario '{manifest.get('scenario_name')}' with another "
            f"safety hash; retrain it for '{scenario.name}' (svmpc value kuka --train)"
        )
    payload = params_path.read_bytes()
    digest = hashlib.sha256(payload).hexdigest()
    if digest != manifest.get("params_sha256"):
        raise ArtifactError(f"{params_path}: weights do not match the manifest (corrupt or replaced)")
    try:
        net = manifest["network"]
        network = NetworkConfig(int(net["input_dim"]), int(net["width"]), int(net["depth"]), float(net["omega0"]))
        import io

        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            params = [(np.asarray(data[f"w{i}"], np.float32), np.asarray(data[f"b{i}"], np.float32)) for i in range(network.depth + 1)]
    except (KeyError, ValueError, OSError) as exc:
        raise ArtifactError(f"{folder}: malformed checkpoint ({exc})") from None
    verification = read_verification(folder, digest, scenario)
    return Checkpoint(folder, params, network, float(manifest["horizon_s"]), float(manifest["output_scale"]),
                      manifest, verification, digest)


def read_verification(folder: Path, params_sha256: str, scenario: KukaScenario) -> dict[str, Any] | None:
    """The verification record if it exists and was made for these weights and scenario, else None."""
    path = folder / VERIFICATION_FILE
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{path}: unreadable verification record ({exc})") from None
    if record.get("params_sha256") != params_sha256 or record.get("safety_hash") != scenario.safety_hash():
        return None
    return record
