"""Run a batch of independent rollout jobs in this process or in a local process pool.

Every study hands its jobs here: ``run_one(job)`` must be a module-level
function (it is pickled to spawned workers), ``initializer(*initargs)`` sets a
worker up (load the scenario and value once), and ``setup_here()`` does the
same in this process when one worker is enough.  Results come back in
completion order; callers sort them.
"""

from __future__ import annotations

import multiprocessing
from typing import Any, Callable, Iterable, Sequence

from svmpc.progress_report import ProgressReport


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
    outcomes: list[Any] = []
    with ProgressReport(label, len(jobs), enabled=progress, log=log) as bar:
        if workers == 1:
            setup_here()
            for job in jobs:
                outcomes.append(run_one(job))
                bar.advance()
        else:
            context = multiprocessing.get_context("spawn")
            with context.Pool(workers, initializer, tuple(initargs)) as pool:
                for outcome in pool.imap_unordered(run_one, jobs, chunksize=1):
                    outcomes.append(outcome)
                    bar.advance()
    return outcomes
