"""A batch of independent jobs: one function, one shared workload built once per worker process."""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol


class Workload(Protocol):
    """What every job of a batch shares (picklable); ``build()`` makes the worker's context."""

    def build(self) -> Any: ...


@dataclass(frozen=True)
class JobBatch:
    """``run_job(context, job)`` for every job, with ``context = workload.build()`` once per worker.

    ``run_job`` must be a module-level function (it is pickled by reference).
    ``local_context`` is a context already built in this process (the driver's
    scenario and value), used when the batch runs here; it is never pickled.
    ``token`` names the batch in the workers' context cache.  ``check(job,
    result)`` (driver side only) raises ValueError, naming why, for a result
    read back from a job record (``--resume``) that is not one of ``job``'s:
    another trial or method, a field of the wrong type, an array of the wrong
    shape.
    """

    run_job: Callable[[Any, Any], Any]
    workload: Workload
    label: str = "rollouts"
    local_context: Any = field(default=None, compare=False, repr=False)
    token: str = field(default_factory=lambda: uuid.uuid4().hex)
    check: Callable[[Any, Any], None] | None = field(default=None, compare=False, repr=False)


# ---------------------------------------------------------------- the worker side
_CONTEXT: dict[str, Any] = {}  # token -> context; only the newest batch is kept


def context_for(token: str, workload: Any) -> Any:
    """The context of batch ``token`` in this process, built from ``workload`` on first use."""
    if token not in _CONTEXT:
        _CONTEXT.clear()  # a worker serves one batch at a time: free the previous one's value
        _CONTEXT[token] = workload.build()
    return _CONTEXT[token]


def install_context(token: str, context: Any) -> None:
    """Use an already built ``context`` for batch ``token`` in this process."""
    _CONTEXT.clear()
    _CONTEXT[token] = context


def forget_context(token: str) -> None:
    """Drop batch ``token``'s context from this process (the driver, after a batch ran here)."""
    _CONTEXT.pop(token, None)
