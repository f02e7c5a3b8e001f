"""The record of a run's finished jobs: one JSON line per job, appended as each completes.

The first line names the run (a fingerprint of everything its jobs depend on
and the number of jobs); each further line is ``{"index": i, "result": ...}``
(:mod:`svmpc.execution.result_codec`).  A line is written with one ``write``
on a file opened for appending and flushed to disk, so a killed run leaves at
most a torn last line, which the next ``--resume`` drops.  Rerunning the same
command with ``--resume`` skips the jobs the record holds; a record of another
run (other options, scenario or value) is refused rather than mixed in.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from svmpc.atomic_files import write_text_atomic
from svmpc.config.toml_fields import canonical_sha256
from svmpc.errors import ArtifactError
from svmpc.execution.result_codec import decode_result, encode_result

RECORD_FORMAT = "svmpc-job-record/1"
RECORD_NAME = "jobs.jsonl"


def run_fingerprint(description: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of what a run's jobs depend on (not the workers or the cluster)."""
    return canonical_sha256(description)


@dataclass(frozen=True)
class RecordSettings:
    """Where a run records its finished jobs, and whether it resumes from what is there (``--resume``)."""

    path: Path
    resume: bool = False

    def open(self, description: dict[str, Any], jobs: int) -> "JobRecord":
        """The record of the run that ``description`` (JSON-compatible) names, with ``jobs`` jobs."""
        return JobRecord(self.path, run_fingerprint(description), jobs, self.resume)


class JobRecord:
    """Finished jobs of one run at ``path``; ``resume`` keeps those already there (if it is this run's)."""

    def __init__(self, path: Path, fingerprint: str, jobs: int, resume: bool = False):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.jobs = int(jobs)
        self._finished: dict[int, Any] = {}
        header = {"format": RECORD_FORMAT, "fingerprint": fingerprint, "jobs": self.jobs}
        lines = [json.dumps(header, sort_keys=True)]
        if resume and self.path.exists():
            kept = self._read(self.path)
            lines += kept
        # Rewritten whole (atomically): a torn last line is dropped, a fresh run starts empty.
        write_text_atomic(self.path, "\n".join(lines) + "\n")

    def finished(self, jobs: int) -> dict[int, Any]:
        """The results already recorded, by job index."""
        if jobs != self.jobs:
            raise ArtifactError(f"{self.path}: the record was opened for {self.jobs} jobs, the batch has {jobs}")
        return dict(self._finished)

    def append(self, index: int, result: Any) -> None:
        """Record job ``index``'s result (one line, one write, flushed to disk)."""
        line = json.dumps({"index": int(index), "result": encode_result(result)}, separators=(",", ":"),
                          allow_nan=False) + "\n"
        descriptor = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            payload = line.encode("utf-8")
            written = os.write(descriptor, payload)
            while written < len(payload):  # a short write (rare, on a full pipe or disk) is finished in order
                written += os.write(descriptor, payload[written:])
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        self._finished[int(index)] = result

    # ------------------------------------------------------------ reading
    def _read(self, path: Path) -> list[str]:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ArtifactError(f"{path}: unreadable job record ({exc.__class__.__name__})") from None
        lines = text.split("\n")
        if not text.endswith("\n"):
            lines.pop()  # a torn last line (the run was killed while writing it) is dropped
        lines = [line for line in lines if line]
        if not lines:
            return []
        header = self._parse(lines[0], path, 1)
        if not isinstance(header, dict) or header.get("format") != RECORD_FORMAT:
            raise ArtifactError(f"{path}: not an svmpc job record; remove it or run without --resume")
        if header.get("fingerprint") != self.fingerprint or header.get("jobs") != self.jobs:
            raise ArtifactError(f"{path} records another run (other options, scenario or value); remove it or "
                                f"run without --resume")
        kept = []
        for number, line in enumerate(lines[1:], start=2):
            entry = self._parse(line, path, number)
            index = entry.get("index") if isinstance(entry, dict) else None
            if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < self.jobs \
                    or "result" not in entry:
                raise ArtifactError(f"{path}:{number}: not a job line (index and result)")
            if index in self._finished:
                raise ArtifactError(f"{path}:{number}: job {index} is recorded twice")
            self._finished[index] = decode_result(entry["result"], f"{path}:{number}")
            kept.append(line)
        return kept

    @staticmethod
    def _parse(line: str, path: Path, number: int) -> Any:
        try:
            return json.loads(line)
        except ValueError:
            raise ArtifactError(f"{path}:{number}: not JSON; the record is damaged (remove it to start over)") \
                from None
