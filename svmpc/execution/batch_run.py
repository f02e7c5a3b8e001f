"""One study's batch run, the same for every study of either kind: the executor, the record, the wall time.

Every study (``study``, ``compare``, ``stress``, ``sweep``; planar or arm) builds its own jobs, its
:class:`~svmpc.execution.job_batch.JobBatch` and its record's fingerprint, then calls :func:`run_batch`,
and assembles its table from the results.  What is kind-specific stays in the study; how the jobs are
run, kept for ``--resume`` and timed is here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from svmpc.execution.executor import Executor, Log
from svmpc.execution.job_batch import JobBatch
from svmpc.execution.job_record import RecordSettings
from svmpc.execution.local_executor import LocalExecutor


@dataclass(frozen=True)
class BatchRun:
    """The results in job order, the run's wall time (s) and where it ran (the executor's description)."""

    results: list[Any]
    wall: float
    where: str


def pick_executor(executor: Executor | None, workers: int, jobs: int, in_process: bool = False,
                  log: Log | None = None) -> Executor:
    """``executor``, else a local pool of ``workers`` (at most one per job); this process when ``in_process``
    (a scenario built in code cannot be rebuilt in a worker: ``log`` says so if more was asked for)."""
    if in_process:
        if log is not None and (workers > 1 or executor is not None):
            log("note: a scenario built in code runs in this process")
        return LocalExecutor(1)
    return executor if executor is not None else LocalExecutor(max(1, min(int(workers), jobs)))


def run_batch(batch: JobBatch, jobs: Sequence[Any], *, executor: Executor | None = None, workers: int = 1,
              in_process: bool = False, record: RecordSettings | None = None,
              description: dict[str, Any] | None = None, progress: bool = True, log: Log = print,
              on_complete: Callable[[int, int], None] | None = None) -> BatchRun:
    """Run every job once (:func:`pick_executor`); with ``record``, keep each finished job under the
    fingerprint of ``description`` (what the results depend on, not the workers) for ``--resume``."""
    if record is not None and description is None:
        raise ValueError("run_batch: a record needs the run's description (its fingerprint)")
    runner = pick_executor(executor, workers, len(jobs), in_process, log)
    opened = None if record is None else record.open(description or {}, len(jobs))
    start = time.perf_counter()
    results = runner.run(batch, jobs, progress=progress, log=log, record=opened, on_complete=on_complete)
    return BatchRun(results, time.perf_counter() - start, runner.description)
