"""Options every batch command shares: ``--cluster`` (where the jobs run) and ``--resume`` (skip finished ones)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import typer

CLUSTER_HELP = "Run the jobs on Ray: auto (a local cluster) or HOST:PORT (docs/scale.md)."
RESUME_HELP = "Skip the jobs OUT/jobs.jsonl records as finished."


def cluster_option() -> Any:
    """``--cluster auto|HOST:PORT`` (default: none, the local pool)."""
    return typer.Option(None, "--cluster", help=CLUSTER_HELP)


def resume_option() -> Any:
    """``--resume``."""
    return typer.Option(False, "--resume", help=RESUME_HELP)


def batch_executor(cluster: str | None, workers: int, log: Callable[[str], None] = typer.echo):
    """The executor for ``--cluster`` (Ray is imported here, before any computation, so a missing
    install is one line and exit 2); use it as a context manager."""
    from svmpc.execution import executor_for

    return executor_for(cluster, workers, log)


def job_record(out: Path, resume: bool):
    """Where a run records its finished jobs (OUT/jobs.jsonl), resuming from it with ``--resume``."""
    from svmpc.execution.job_record import RECORD_NAME, RecordSettings

    return RecordSettings(Path(out) / RECORD_NAME, resume)
