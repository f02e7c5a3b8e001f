"""Jobs in this process (one worker) or on a local pool of spawned processes (the default executor)."""

from __future__ import annotations

import multiprocessing
from typing import Any, Callable, Iterator

from svmpc.execution.executor import Executor
from svmpc.execution.job_batch import JobBatch, context_for, forget_context, install_context

_BATCH: dict[str, Any] = {}  # in a pool worker: the batch it serves (token, run_job, workload)


def _install_batch(token: str, run_job: Callable[[Any, Any], Any], workload: Any) -> None:
    # The context is built by the first job, not here: an exception in a pool's
    # initializer makes multiprocessing respawn the worker forever.
    _BATCH.update(token=token, run_job=run_job, workload=workload)


def _run_indexed(item: tuple[int, Any]) -> tuple[int, Any]:
    index, job = item
    context = context_for(_BATCH["token"], _BATCH["workload"])
    return index, _BATCH["run_job"](context, job)


class LocalExecutor(Executor):
    """``workers`` spawned processes (capped at the jobs), or this process when one is enough.

    Spawned workers unpickle the batch's workload and build their context from it
    once; in this process the batch's ``local_context`` is used when it has one.
    The caller caps ``workers`` at the cores (:func:`svmpc.config.limits.resolve_workers`).
    """

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))

    @property
    def description(self) -> str:
        return f"{self.workers} local worker process(es)" if self.workers > 1 else "this process"

    def _completions(self, batch: JobBatch, jobs: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        workers = min(self.workers, len(jobs))
        if workers == 1:
            yield from self._here(batch, jobs)
            return
        context = multiprocessing.get_context("spawn")
        with context.Pool(workers, _install_batch, (batch.token, batch.run_job, batch.workload)) as pool:
            # Leaving the block (done, an exception, an interrupt) terminates the pool: outstanding jobs are cancelled.
            yield from pool.imap_unordered(_run_indexed, jobs, chunksize=1)

    @staticmethod
    def _here(batch: JobBatch, jobs: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        if batch.local_context is not None:
            install_context(batch.token, batch.local_context)
        try:
            context = context_for(batch.token, batch.workload)
            for index, job in jobs:
                yield index, batch.run_job(context, job)
        finally:
            forget_context(batch.token)
