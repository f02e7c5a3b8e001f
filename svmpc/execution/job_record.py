"""The record of a run's finished jobs: one JSON line per job, appended as each completes.

The first line names the run: a fingerprint of everything its jobs depend on
and the number of jobs.  Each further line is one job::

    {"fingerprint": F, "index": i, "job": J, "result": R, "sha256": H}

with ``F`` the run's fingerprint, ``J`` the SHA-256 of the job itself, ``R``
the result (:mod:`svmpc.execution.result_codec`) and ``H`` the SHA-256 of the
line's bytes before ``,"sha256"`` (a line edited by hand, or damaged, no
longer matches it; it is a checksum, not a signature).

One run writes a record at a time: the file is held under an exclusive
``flock`` from the moment the record is opened until the run closes it (a
process that dies releases it), and a second run on the same folder is refused
in one line.  A run without ``--resume`` starts the record afresh (whatever run
it held), in place; a run with ``--resume`` keeps it only if its header names
this very run, then streams it line by line and refuses (one line, never
counted) any line of another run, a line whose checksum, job, index, types or
shapes do not match the job it claims, or a record over
:data:`~svmpc.config.limits.MAX_JOB_RECORD_BYTES`.  A line is written with one
``write`` and flushed to disk, so a killed run leaves at most a torn last line
(no newline), which the next ``--resume`` drops.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import io
import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from svmpc.config.limits import MAX_JOB_RECORD_BYTES, MAX_JOB_RECORD_LINE_BYTES
from svmpc.config.toml_fields import canonical_sha256
from svmpc.errors import ArtifactError, ExecutionError
from svmpc.execution.result_codec import decode_result, encode_result

RECORD_FORMAT = "svmpc-job-record/2"
RECORD_NAME = "jobs.jsonl"

#: a job line ends with this, then 64 hex digits, then ``"}``
_DIGEST_KEY = ',"sha256":"'
_DIGEST_TAIL = len(_DIGEST_KEY) + 64 + len('"}')
_LINE_KEYS = {"fingerprint", "index", "job", "result", "sha256"}
_HEADER_KEYS = {"format", "fingerprint", "jobs"}
_START_AFRESH = "remove it or run without --resume"

#: ``check(job, result)`` raises ValueError naming why ``result`` is not a result of ``job``
ResultCheck = Callable[[Any, Any], None]


def job_digest(job: Any) -> str | None:
    """SHA-256 of a job's exact encoding; None for a job the result codec cannot write."""
    try:
        return canonical_sha256({"job": encode_result(job)})
    except (TypeError, ValueError):
        return None


@dataclass(frozen=True)
class RecordSettings:
    """Where a run records its finished jobs, and whether it resumes from what is there (``--resume``)."""

    path: Path
    resume: bool = False

    def open(self, description: dict[str, Any], jobs: int) -> "JobRecord":
        """The record of the run that ``description`` (JSON-compatible) names, with ``jobs`` jobs, locked.

        The fingerprint also names the code (:func:`code_digest`): ``--resume`` on a record that older or
        edited code wrote starts it afresh instead of mixing its results with this code's."""
        fingerprint = canonical_sha256({"run": description, "code": code_digest()})
        return JobRecord(self.path, fingerprint, jobs, self.resume)


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of the svmpc package's Python sources and shipped data (paths and bytes, in path order)."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.suffix in (".py", ".toml", ".json", ".npz", ".h", ".hpp", ".cpp", ".c") and path.is_file():
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


class JobRecord:
    """Finished jobs of one run at ``path``, held (locked) until :meth:`close`.

    ``resume`` keeps the jobs already there if the header names this run
    (``fingerprint``, ``jobs``); otherwise the record starts empty.
    """

    def __init__(self, path: Path, fingerprint: str, jobs: int, resume: bool = False):
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.jobs = int(jobs)
        self.full = False  # set when a result was not recorded (too big, or the write failed): none is after it
        self.replaced = False  # set when a run without --resume dropped the job lines that were there
        self._digests: list[str | None] | None = None
        self._appended: dict[int, Any] = {}  # what this record object wrote (before the run took it)
        self._read_done = not resume
        self._descriptor = _open_locked(self.path)
        try:
            self._size = os.fstat(self._descriptor).st_size
            if not resume or not self._holds_this_run():
                self.replaced = self._holds_job_lines()
                self._start_afresh()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ life
    def close(self) -> None:
        """Release the record (its lock); later appends are refused."""
        if getattr(self, "_descriptor", None) is not None:
            os.close(self._descriptor)  # closing the last descriptor releases the flock
            self._descriptor = None

    def __del__(self) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._descriptor is None

    # ------------------------------------------------------------ the run's side
    def finished(self, jobs: int | Sequence[Any], check: ResultCheck | None = None) -> dict[int, Any]:
        """The results already recorded, by job index (read once, line by line).

        ``jobs`` is the batch (or its length): with the jobs themselves, every
        line must name the job at its index (its SHA-256) and ``check(job,
        result)`` must accept the result; the jobs are remembered, so later
        lines name their job too.
        """
        count = jobs if isinstance(jobs, int) else len(jobs)
        if count != self.jobs:
            raise ArtifactError(f"{self.path}: the record was opened for {self.jobs} jobs, the batch has {count}")
        if not isinstance(jobs, int):
            self._digests = [job_digest(job) for job in jobs]
        finished = {}
        if not self._read_done:
            self._read_done = True
            finished = self._stream(None if isinstance(jobs, int) else jobs, check)
        return {**finished, **self._appended}

    def append(self, index: int, result: Any) -> bool:
        """Record job ``index``'s result (one line, one write, flushed to disk); False if it did not fit."""
        if self._descriptor is None:
            raise ExecutionError(f"{self.path}: the job record is closed")
        index = int(index)
        digest = None if self._digests is None else self._digests[index]
        body = json.dumps({"fingerprint": self.fingerprint, "index": index, "job": digest,
                           "result": encode_result(result)}, separators=(",", ":"), allow_nan=False)
        prefix = body[:-1].encode("utf-8")  # the body without its closing brace
        payload = prefix + f'{_DIGEST_KEY}{hashlib.sha256(prefix).hexdigest()}"}}\n'.encode("ascii")
        if len(payload) > MAX_JOB_RECORD_LINE_BYTES or self._size + len(payload) > MAX_JOB_RECORD_BYTES:
            self.full = True
            return False
        try:
            _write_all(self._descriptor, payload)
            os.fsync(self._descriptor)
        except OSError:  # a full disk, an I/O error: the run goes on, unrecorded from here
            self.full = True
            try:
                os.ftruncate(self._descriptor, self._size)  # no partial line is left for the next one to glue on
            except OSError:
                pass  # the partial line has no newline: a --resume drops it as torn
            return False
        self._size += len(payload)
        self._appended[index] = result
        return True

    # ------------------------------------------------------------ opening
    def _start_afresh(self) -> None:
        header = json.dumps({"format": RECORD_FORMAT, "fingerprint": self.fingerprint, "jobs": self.jobs},
                            sort_keys=True) + "\n"
        os.ftruncate(self._descriptor, 0)
        _write_all(self._descriptor, header.encode("utf-8"))
        os.fsync(self._descriptor)
        self._size = len(header.encode("utf-8"))
        self._read_done = True

    def _holds_this_run(self) -> bool:
        """True if the record's header names this run (then it is kept); False if it is empty or torn."""
        if self._size > MAX_JOB_RECORD_BYTES:
            raise ArtifactError(f"{self.path}: {self._size:,} bytes, more than a job record may hold "
                                f"({MAX_JOB_RECORD_BYTES:,}, MAX_JOB_RECORD_BYTES); {_START_AFRESH}")
        with self._reader() as reader:
            line = reader.readline(4096)
        if not line.endswith(b"\n"):
            if len(line) >= 4096:
                raise ArtifactError(f"{self.path}: not an svmpc job record; {_START_AFRESH}")
            return False  # empty, or killed while its header was written: nothing to keep
        header = _json_line(line, self.path, 1)
        if not isinstance(header, dict) or set(header) != _HEADER_KEYS or header["format"] != RECORD_FORMAT:
            raise ArtifactError(f"{self.path}: not an svmpc job record of this format; {_START_AFRESH}")
        if header["fingerprint"] != self.fingerprint or header["jobs"] != self.jobs \
                or isinstance(header["jobs"], bool):
            raise ArtifactError(f"{self.path} records another run (other options, scenario, value or svmpc code); "
                                f"{_START_AFRESH}")
        return True

    def _holds_job_lines(self) -> bool:
        with self._reader() as reader:
            reader.readline(4096)
            return bool(reader.read(1))

    def _reader(self) -> io.BufferedReader:
        reader = io.open(os.dup(self._descriptor), "rb", closefd=True)
        reader.seek(0)
        return reader

    # ------------------------------------------------------------ reading
    def _stream(self, jobs: Sequence[Any] | None, check: ResultCheck | None) -> dict[int, Any]:
        finished: dict[int, Any] = {}
        with self._reader() as reader:
            reader.readline(4096)  # the header, checked when the record was opened
            kept = reader.tell()
            number = 1
            while True:
                line = reader.readline(MAX_JOB_RECORD_LINE_BYTES + 1)
                if not line:
                    break
                number += 1
                if not line.endswith(b"\n"):
                    if len(line) > MAX_JOB_RECORD_LINE_BYTES:
                        raise ArtifactError(f"{self.path}:{number}: a line longer than a job record's "
                                            f"{MAX_JOB_RECORD_LINE_BYTES:,} bytes (MAX_JOB_RECORD_LINE_BYTES); "
                                            f"{_START_AFRESH}")
                    break  # a torn last line (the run was killed while writing it) is dropped
                index, result = self._job_line(line[:-1], number, jobs, check)
                if index in finished:
                    raise ArtifactError(f"{self.path}:{number}: job {index} is recorded twice; {_START_AFRESH}")
                finished[index] = result
                kept = reader.tell()
        if kept < self._size:
            os.ftruncate(self._descriptor, kept)  # the torn tail goes: the next line starts clean
            self._size = kept
        return finished

    def _job_line(self, line: bytes, number: int, jobs: Sequence[Any] | None,
                  check: ResultCheck | None) -> tuple[int, Any]:
        where = f"{self.path}:{number}"
        if not line.endswith(b'"}') or line[-_DIGEST_TAIL:-66] != _DIGEST_KEY.encode("ascii"):
            raise ArtifactError(f"{where}: not a job line of this record format; {_START_AFRESH}")
        if hashlib.sha256(line[:-_DIGEST_TAIL]).hexdigest().encode("ascii") != line[-66:-2]:
            raise ArtifactError(f"{where}: the line does not match its checksum (edited or damaged); "
                                f"{_START_AFRESH}")
        entry = _json_line(line, self.path, number)
        if not isinstance(entry, dict) or set(entry) != _LINE_KEYS:
            raise ArtifactError(f"{where}: not a job line (fingerprint, index, job, result); {_START_AFRESH}")
        if entry["fingerprint"] != self.fingerprint:
            raise ArtifactError(f"{where}: a job of another run (its fingerprint is not this run's); "
                                f"{_START_AFRESH}")
        index = entry["index"]
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < self.jobs:
            raise ArtifactError(f"{where}: a job index outside 0..{self.jobs - 1}; {_START_AFRESH}")
        if self._digests is not None and entry["job"] != self._digests[index]:
            raise ArtifactError(f"{where}: the line is not a result of job {index} of this run; {_START_AFRESH}")
        try:
            result = decode_result(entry["result"], where)
        except RecursionError:
            raise ArtifactError(f"{where}: a job result nested too deeply; {_START_AFRESH}") from None
        if check is not None and jobs is not None:
            try:
                check(jobs[index], result)
            except (ValueError, TypeError, AttributeError) as exc:
                raise ArtifactError(f"{where}: not a result of job {index}: {exc}; {_START_AFRESH}") from None
        return index, result


def _open_locked(path: Path) -> int:
    """A read-write descriptor of the regular file ``path`` (created if absent), under an exclusive flock."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if os.path.lexists(path) and not stat.S_ISREG(os.lstat(path).st_mode):
            raise ExecutionError(f"{path}: not a regular file (a job record is a plain file); remove it")
        descriptor = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise ExecutionError(f"{path}: cannot open the job record ({exc.strerror or type(exc).__name__})") \
            from None
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(descriptor)
        raise ExecutionError(f"--out {path.parent}: another svmpc run is writing there (its {path.name} is "
                             f"locked); wait for it to end or give another --out") from None
    except OSError as exc:
        os.close(descriptor)
        raise ExecutionError(f"{path}: cannot lock the job record ({exc.strerror or type(exc).__name__}); "
                             f"give an --out on a local file system") from None
    return descriptor


def _write_all(descriptor: int, payload: bytes) -> None:
    written = os.write(descriptor, payload)
    while written < len(payload):  # a short write (rare, on a full disk) is finished in order
        written += os.write(descriptor, payload[written:])


def _json_line(line: bytes, path: Path, number: int) -> Any:
    try:
        return json.loads(line)
    except (ValueError, RecursionError):
        raise ArtifactError(f"{path}:{number}: not JSON; the record is damaged ({_START_AFRESH})") from None
