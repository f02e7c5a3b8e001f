"""A file's bytes carried with a workload, so workers need no shared file system (the value artifact).

Pickled once into a Ray object store (or once per local worker), a
:class:`StagedFile` is written to a private temporary file on the worker only
while it is being read, with the loaders that read the original (their checks
included).  Its SHA-256 is checked before use.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from svmpc.errors import ArtifactError


@dataclass(frozen=True)
class StagedFile:
    """The content of a file read on the driver, its name, and its SHA-256."""

    name: str
    content: bytes
    sha256: str

    @classmethod
    def read(cls, path: str | Path) -> "StagedFile":
        """Read ``path`` whole (ArtifactError if it cannot be read)."""
        path = Path(path)
        try:
            content = path.read_bytes()
        except OSError as exc:
            raise ArtifactError(f"{path}: cannot be read ({exc.__class__.__name__}: {exc.strerror or exc})") \
                from None
        return cls(path.name, content, hashlib.sha256(content).hexdigest())

    @contextmanager
    def local_copy(self) -> Iterator[Path]:
        """A temporary file holding the content (same suffix), removed when the block ends."""
        if hashlib.sha256(self.content).hexdigest() != self.sha256:
            raise ArtifactError(f"{self.name}: staged content does not match its checksum")
        descriptor, temporary = tempfile.mkstemp(prefix="svmpc-staged-", suffix=Path(self.name).suffix)
        try:
            with os.fdopen(descriptor, "wb") as handle:
                handle.write(self.content)
            yield Path(temporary)
        finally:
            os.unlink(temporary)
