"""``run_jobs``: the older entry point of a batch (an initializer and a module-level dict per study).

A thin wrapper over :class:`svmpc.execution.LocalExecutor`, kept for the arm
study.  ``run_one(job)`` must be a module-level function, ``initializer(*initargs)``
sets a worker up (load the scenario and value once), and ``setup_here()`` does
the same in this process when one worker is enough.  New code builds a
:class:`svmpc.execution.JobBatch` instead (a context passed to each job, no
module-level state).  Results come back in job order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

from svmpc.execution import JobBatch, LocalExecutor


@dataclass(frozen=True)
class _InitializerWorkload:
    """Runs the study's initializer in the worker; the context is ``run_one`` itself."""

    run_one: Callable[[Any], Any]
    initializer: Callable[..., None]
    initargs: tuple

    def build(self) -> Callable[[Any], Any]:
        self.initializer(*self.initargs)
        return self.run_one


def _call(run_one: Callable[[Any], Any], job: Any) -> Any:
    return run_one(job)


def run_jobs(
    run_one: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    initializer: Callable[..., None],
    initargs: Iterable[Any],
    setup_here: Callable[[], None],
    label: str = "rollouts",
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> list[Any]:
    """``run_one`` over ``jobs`` on ``min(workers, len(jobs))`` processes, with a progress report."""
    workers = max(1, min(int(workers), len(jobs)))
    here = None
    if workers == 1:
        setup_here()
        here = run_one
    batch = JobBatch(_call, _InitializerWorkload(run_one, initializer, tuple(initargs)), label, local_context=here)
    return LocalExecutor(workers).run(batch, list(jobs), progress=progress, log=log)
