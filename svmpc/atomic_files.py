"""Atomic file writes: a temporary file in the target folder, flushed, then renamed.

An interrupted or failed write never leaves a truncated artifact behind: the
destination either keeps its previous content or gets the new one whole.
Every svmpc output (value functions, checkpoints, results, tables, figures)
goes through here.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable


def write_atomically(path: Path, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """Call ``write(temporary_path)``, then rename the temporary file onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(descriptor)
    try:
        write(temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path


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
