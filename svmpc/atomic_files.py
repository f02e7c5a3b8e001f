"""Atomic file writes: a temporary file in the target folder, flushed, then renamed.

An interrupted or failed write never leaves a truncated artifact behind: the
destination either keeps its previous content or gets the new one whole.
Every svmpc output (value functions, checkpoints, results, tables, figures)
goes through here.
"""

from __future__ import annotations

import glob
import os
import tempfile
from pathlib import Path
from typing import Any, Callable


TEMPORARY_MARK = ".svmpc-"  # temporaries are named .<target>.svmpc-<pid>-<random>.tmp


def write_atomically(path: Path, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """Call ``write(temporary_path)``, then rename the temporary file onto ``path``.

    An exception or a handled signal (:mod:`svmpc.cli.interrupts`) removes the temporary file;
    those left by a killed process (SIGKILL, power loss) are swept by the next write beside them.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale_temporaries(path)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}{TEMPORARY_MARK}{os.getpid()}-", suffix=suffix,
                                             dir=path.parent)
    os.close(descriptor)
    try:
        write(temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path


def sweep_stale_temporaries(path: Path) -> list[Path]:
    """Remove temporaries of ``path`` whose writing process no longer exists; return them."""
    removed = []
    for candidate in Path(path).parent.glob(f".{glob.escape(Path(path).name)}{TEMPORARY_MARK}*.tmp"):
        pid_text = candidate.name[len(Path(path).name) + 1 + len(TEMPORARY_MARK):].split("-", 1)[0]
        if pid_text.isdigit() and not _process_exists(int(pid_text)):
            try:
                candidate.unlink()
                removed.append(candidate)
            except OSError:
                pass
    return removed


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def write_bytes_atomic(path: Path, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` atomically (fsync'd before the rename)."""

    def write(temporary: str) -> None:
        with open(temporary, "wb") as handle:
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())

    return write_atomically(path, write)


def write_text_atomic(path: Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path, data: Any) -> Path:
    """``data`` as indented JSON (numpy arrays and scalars as lists and numbers), written atomically."""
    import json

    def plain(value: Any) -> Any:
        if hasattr(value, "tolist"):
            return value.tolist()
        if hasattr(value, "item"):
            return value.item()
        raise TypeError(f"not JSON serialisable: {type(value).__name__}")

    return write_text_atomic(path, json.dumps(data, indent=1, default=plain) + "\n")
