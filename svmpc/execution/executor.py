"""The executor interface: run a :class:`JobBatch`, with progress, a resumable record and cancellation."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable, Iterator, Sequence

from svmpc.execution.job_batch import JobBatch
from svmpc.execution.job_record import JobRecord
from svmpc.progress_report import ProgressReport

Log = Callable[[str], None]


class Executor(ABC):
    """Runs every job of a batch once and returns the results in job order.

    Subclasses yield ``(index, result)`` as jobs complete; this class shows the
    progress, writes each result to the record (``--resume``) as it arrives, skips
    jobs the record already holds, and refuses a job that completes twice.  An
    exception or an interrupt in the driver closes the completion stream, which
    cancels the jobs still outstanding.
    """

    #: how many jobs run at once
    workers: int = 1

    @property
    @abstractmethod
    def description(self) -> str:
        """Where the jobs run, in words (for the log and results.json)."""

    @abstractmethod
    def _completions(self, batch: JobBatch, jobs: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        """Run ``jobs`` (index, job) and yield (index, result) as each completes."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Release what the executor holds (a cluster it started)."""

    def run(self, batch: JobBatch, jobs: Sequence[Any], *, progress: bool = True, log: Log = print,
            record: JobRecord | None = None, on_complete: Callable[[int, int], None] | None = None) -> list[Any]:
        """Every job's result, in the order of ``jobs``; ``on_complete(done, total)`` after each job.

        ``record`` is closed (its lock released) when the run returns or raises.
        """
        try:
            return self._run(batch, jobs, progress, log, record, on_complete)
        finally:
            if record is not None:
                record.close()

    def _run(self, batch: JobBatch, jobs: Sequence[Any], progress: bool, log: Log, record: JobRecord | None,
             on_complete: Callable[[int, int], None] | None) -> list[Any]:
        results: list[Any] = [None] * len(jobs)
        done = [False] * len(jobs)
        skipped = 0
        if record is not None:
            if record.replaced:
                log(f"note: {record.path} held finished jobs; without --resume the record starts afresh")
            for index, result in record.finished(jobs, batch.check).items():
                results[index], done[index] = result, True
                skipped += 1
        pending = [(index, job) for index, job in enumerate(jobs) if not done[index]]
        with ProgressReport(batch.label, len(jobs), enabled=progress, log=log) as bar:
            if skipped:
                log(f"{skipped} of {len(jobs)} {batch.label} already done ({record.path.name}): skipped")
                bar.advance(skipped)
                if on_complete is not None:
                    on_complete(bar.completed, len(jobs))
            if pending:
                stream = self._completions(batch, pending)
                try:
                    for index, result in stream:
                        if done[index]:
                            raise RuntimeError(f"job {index} of {batch.label} completed twice")
                        results[index], done[index] = result, True
                        if record is not None and not record.full and not record.append(index, result):
                            log(f"note: {record.path} is full (MAX_JOB_RECORD_BYTES) or cannot be written: later "
                                f"{batch.label} are not recorded, and a --resume reruns them")
                        bar.advance()
                        if on_complete is not None:
                            on_complete(bar.completed, len(jobs))
                finally:
                    stream.close()
        missing = done.count(False)
        if missing:
            raise RuntimeError(f"{missing} of {len(jobs)} {batch.label} did not complete")
        return results
