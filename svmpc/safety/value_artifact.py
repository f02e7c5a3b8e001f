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
                                 convergence report, software versions, creation time,
                                 and ``checksums``: the SHA-256 of every array above

Writing goes to a temporary file in the target directory that is renamed over
the destination, so an interrupted write never leaves a corrupt artifact.
Reading checks every array against its checksum and every field's type and
consistency (lengths, bounds, periodic axes spanning one turn, finite values):
a value overwritten, a grid bound shifted or a checksum removed is refused with
one line.  This detects corruption and naive edits, not a forger who recomputes
the checksums (the file is not signed).  Format 1 (no checksums) is refused:
recompute such a value.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from svmpc.atomic_files import write_atomically
from svmpc.config.input_files import check_path_argument, parse_json_text
from svmpc.config.limits import MAX_ARTIFACT_BYTES
from svmpc.errors import ArtifactError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.registry import system_from_description

FORMAT = "svmpc-grid-value"
FORMAT_VERSION = 2  # 2: checksums of every array in the metadata
_ARRAYS = ("values", "lower", "upper", "shape", "periodic", "axis_names")
_REQUIRED = _ARRAYS + ("metadata",)


def array_checksum(array: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes."""
    import hashlib

    array = np.ascontiguousarray(array)
    digest = hashlib.sha256(f"{array.dtype.str}{array.shape}".encode())
    digest.update(array.tobytes())
    return digest.hexdigest()


def save_value_function(vf: GridValueFunction, path: str | Path) -> Path:
    """Write ``vf`` atomically to ``path`` (``.npz``)."""
    path = Path(path)
    metadata = dict(vf.metadata)
    metadata["format"] = FORMAT
    metadata["format_version"] = FORMAT_VERSION
    spec = vf.spec
    arrays = {
        "values": vf.values.astype(np.float32),
        "lower": np.asarray(spec.lower, dtype=np.float64),
        "upper": np.asarray(spec.upper, dtype=np.float64),
        "shape": np.asarray(spec.shape, dtype=np.int64),
        "periodic": np.asarray(spec.periodic, dtype=bool),
        "axis_names": np.asarray(spec.axis_names, dtype=str),
    }
    metadata["checksums"] = {name: array_checksum(arrays[name]) for name in _ARRAYS}
    arrays["metadata"] = np.asarray(json.dumps(metadata, sort_keys=True))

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
    path = check_path_argument(path, "value-function file", ArtifactError)
    if not path.is_file():
        raise ArtifactError(f"value-function file not found: {path}")
    _check_archive(path)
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
    metadata = _read_metadata(path, arrays["metadata"])
    spec = _checked_spec(path, arrays, metadata)
    values = arrays["values"]
    if not np.all(np.isfinite(values)):
        raise ArtifactError(f"{path}: value array contains NaN or inf")
    if system is None:
        try:
            system = system_from_description(metadata.get("system", {}))
        except ArtifactError as exc:
            raise ArtifactError(f"{path}: {exc}") from None
    return GridValueFunction(values, spec, system, metadata)


def _check_archive(path: Path) -> None:
    """An .npz (zip) archive whose members, once read, stay within MAX_ARTIFACT_BYTES."""
    import zipfile

    with open(path, "rb") as handle:
        if handle.read(4) != b"PK\x03\x04":
            raise ArtifactError(f"{path}: not a value-function file (an .npz archive written by 'svmpc value')")
    size = path.stat().st_size
    try:
        with zipfile.ZipFile(path) as archive:
            size = max(size, sum(member.file_size for member in archive.infolist()))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise ArtifactError(f"{path}: unreadable value-function file ({exc.__class__.__name__}: {exc})") from None
    if size > MAX_ARTIFACT_BYTES:
        raise ArtifactError(f"{path}: {size:,} bytes of arrays, more than the {MAX_ARTIFACT_BYTES:,} a value "
                            f"artifact may hold")


def _read_metadata(path: Path, raw: np.ndarray) -> dict[str, Any]:
    if raw.shape != () or raw.dtype.kind != "U":
        raise ArtifactError(f"{path}: metadata must be one JSON string")
    metadata = parse_json_text(str(raw), f"{path}: metadata", ArtifactError)  # "... is not valid JSON (...)"
    if not isinstance(metadata, dict):
        raise ArtifactError(f"{path}: metadata must be a JSON object")
    if metadata.get("format") != FORMAT:
        raise ArtifactError(f"{path}: unknown format {metadata.get('format')!r}, expected {FORMAT!r}")
    version = metadata.get("format_version")
    if version != FORMAT_VERSION:
        raise ArtifactError(f"{path}: format version {version!r}, this svmpc reads {FORMAT_VERSION} "
                            f"(files without array checksums are refused): recompute the value")
    if not isinstance(metadata.get("safety_hash"), str) or not isinstance(metadata.get("system", {}), dict):
        raise ArtifactError(f"{path}: metadata needs a string safety_hash and a system table")
    _check_metadata_fields(path, metadata)
    return metadata


# The metadata fields that svmpc reads after loading, and the types they must have.
_TABLES = ("system", "convergence", "scenario", "solver", "software")
_CONVERGENCE_NUMBERS = ("simulated_time", "residual", "tolerance", "wall_time", "safe_fraction")
_CERTIFICATE_NUMBERS = ("level", "eps", "beta", "horizon_s", "time_step", "certified_share_of_safe_set",
                        "wall_time_s")
_CERTIFICATE_INTEGERS = ("samples", "substeps", "seed")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_metadata_fields(path: Path, metadata: dict[str, Any]) -> None:
    """Schema of the metadata's tables: a wrong type is refused here, not found later by a caller."""
    for key in _TABLES:
        if key in metadata and not isinstance(metadata[key], dict):
            raise ArtifactError(f"{path}: metadata '{key}' must be a table, got {type(metadata[key]).__name__}")
    system = metadata.get("system", {})
    if "kind" in system and not isinstance(system["kind"], str):
        raise ArtifactError(f"{path}: metadata system 'kind' must be a string")
    params = system.get("params", {})
    if not isinstance(params, dict):
        raise ArtifactError(f"{path}: metadata system 'params' must be a table of finite numbers")
    for key, value in params.items():
        if system.get("kind") != "user" and not (_is_number(value) and np.isfinite(value)):
            raise ArtifactError(f"{path}: metadata system parameter {key} = {value!r:.40} is not a finite number")
    convergence = metadata.get("convergence", {})
    if "converged" in convergence and not isinstance(convergence["converged"], bool):
        raise ArtifactError(f"{path}: metadata convergence 'converged' must be true or false")
    for key in _CONVERGENCE_NUMBERS:
        if key in convergence and not _is_number(convergence[key]):
            raise ArtifactError(f"{path}: metadata convergence '{key}' must be a number")
    scenario_name = metadata.get("scenario", {}).get("name", "")
    if not isinstance(scenario_name, str):
        raise ArtifactError(f"{path}: metadata scenario 'name' must be a string")
    if "certificate" in metadata:
        _check_certificate(path, metadata["certificate"])
    if "deterministic_certificate" in metadata:  # svmpc verify --deterministic (absent from older files)
        _check_deterministic_certificate(path, metadata["deterministic_certificate"])


def _check_certificate(path: Path, certificate: Any) -> None:
    """A level certificate (svmpc verify): finite numbers where the studies read them."""
    if not isinstance(certificate, dict):
        raise ArtifactError(f"{path}: metadata 'certificate' must be a table")
    for key in _CERTIFICATE_NUMBERS + _CERTIFICATE_INTEGERS:
        if key not in certificate:
            continue
        value = certificate[key]
        if key in _CERTIFICATE_INTEGERS and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ArtifactError(f"{path}: metadata certificate '{key}' must be an integer")
        if not _is_number(value) or (key != "certified_share_of_safe_set" and not np.isfinite(value)):
            raise ArtifactError(f"{path}: metadata certificate '{key}' must be a finite number")
    if not isinstance(certificate.get("levels_tried", []), list):
        raise ArtifactError(f"{path}: metadata certificate 'levels_tried' must be a list")


def _check_deterministic_certificate(path: Path, certificate: Any) -> None:
    """The deterministic check's record: a table whose level is a finite number or null."""
    if not isinstance(certificate, dict):
        raise ArtifactError(f"{path}: metadata 'deterministic_certificate' must be a table")
    level = certificate.get("level")
    if level is not None and not (_is_number(level) and np.isfinite(level)):
        raise ArtifactError(f"{path}: metadata deterministic_certificate 'level' must be a finite number or null")


def _checked_spec(path: Path, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> GridSpec:
    """Every array against its checksum, then the grid's types and consistency."""
    checksums = metadata.get("checksums")
    if not isinstance(checksums, dict) or set(checksums) != set(_ARRAYS):
        raise ArtifactError(f"{path}: metadata lacks the checksums of its arrays: the file was modified")
    for name in _ARRAYS:
        if checksums[name] != array_checksum(arrays[name]):
            raise ArtifactError(f"{path}: array '{name}' does not match its checksum (the file was modified "
                                f"or corrupted)")
    lower, upper, shape = arrays["lower"], arrays["upper"], arrays["shape"]
    periodic, names, values = arrays["periodic"], arrays["axis_names"], arrays["values"]
    ndim = lower.shape[0] if lower.ndim == 1 else -1
    if not (ndim >= 1 and all(a.ndim == 1 and a.shape[0] == ndim for a in (upper, shape, periodic, names))):
        raise ArtifactError(f"{path}: grid arrays must be vectors of one length (the number of axes)")
    if lower.dtype.kind != "f" or upper.dtype.kind != "f" or shape.dtype.kind not in "iu" \
            or periodic.dtype.kind != "b" or names.dtype.kind != "U" or values.dtype != np.float32:
        raise ArtifactError(f"{path}: grid arrays have the wrong types")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(upper > lower)):
        raise ArtifactError(f"{path}: grid bounds must be finite with lower < upper")
    if np.any(shape < 2):
        raise ArtifactError(f"{path}: every grid axis needs at least 2 nodes")
    turn = np.abs((upper - lower) - 2.0 * np.pi) < 1e-6
    if np.any(periodic & ~turn):
        raise ArtifactError(f"{path}: a periodic grid axis must span one turn (2 pi)")
    if values.shape != tuple(int(n) for n in shape):
        raise ArtifactError(f"{path}: values of shape {values.shape} but grid shape {tuple(shape)}")
    return GridSpec(
        lower=tuple(float(v) for v in lower), upper=tuple(float(v) for v in upper),
        shape=tuple(int(n) for n in shape), periodic=tuple(bool(p) for p in periodic),
        axis_names=tuple(str(a) for a in names),
    )


def check_value_for(vf: GridValueFunction, source: str, expected_hash: str, spec: GridSpec, recompute_hint: str,
                    require_converged: bool = True) -> None:
    """Refuse a value made for another scenario (safety hash), on another grid, or unconverged."""
    recorded = vf.metadata.get("safety_hash")
    if recorded != expected_hash:
        scenario = vf.metadata.get("scenario")
        name = scenario.get("name", "?") if isinstance(scenario, dict) else "?"
        raise ArtifactError(
            f"{source} was made for another scenario ('{name}', safety hash {str(recorded)[:12]}) "
            f"than the one in use (hash {expected_hash[:12]}); recompute it with '{recompute_hint}'"
        )
    if vf.spec != spec:
        raise ArtifactError(f"{source}: its grid does not match the scenario's value grid")
    if require_converged and not vf.metadata.get("convergence", {}).get("converged", False):
        raise ArtifactError(f"{source} holds a value function that did not converge; recompute it")


def load_or_compute(
    value_path: str | Path | None,
    cache_path: Path,
    load: Callable[[Path], GridValueFunction],
    compute: Callable[[], GridValueFunction],
    grid_shape: Sequence[int],
    log: Callable[[str], None] = print,
) -> tuple[GridValueFunction, Path]:
    """The value a command uses and its file: ``value_path`` when given (never computed), else the
    cache file, reused when ``load`` accepts it, computed and saved there otherwise."""
    if value_path is not None:
        path = Path(value_path)
        vf = load(path)
        log(f"value function: using {path}")
        return vf, path
    if cache_path.exists():
        try:
            vf = load(cache_path)
            log(f"value function: reusing cache {cache_path}")
            return vf, cache_path
        except ArtifactError as exc:
            log(f"value function: cache unusable ({exc}); recomputing")
    log(f"value function: computing on grid {tuple(grid_shape)} (cached to {cache_path})")
    vf = compute()
    save_value_function(vf, cache_path)
    return vf, cache_path
