"""Planning off the control loop: a planner in a background thread, its results applied between steps.

A language model takes from a fraction of a second to a minute to answer; the
MPC must not wait for it.  :class:`BackgroundPlanner` runs ``planner.plan``
in one daemon worker thread, one request after another.  The control loop
calls :meth:`BackgroundPlanner.apply` before each step: every reply that
arrived since is offered to the :class:`~svmpc.tasks.TaskHolder` at that
step (a valid task replaces the last one; anything else is a counted
rejection), and a request older than ``deadline`` seconds is rejected as
timed out (a reply that arrives later is discarded).  Between replies the
holder keeps the last valid task.  Every request is recorded
(:class:`PlannerRequest`): when it was asked and settled, its latency, and the
task it produced or why it was rejected.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from svmpc.errors import ConfigError
from svmpc.tasks.planner import TaskPlanner
from svmpc.tasks.task_spec import TaskSpec

PENDING, ACCEPTED, REJECTED, UNSETTLED = "pending", "accepted", "rejected", "unsettled"


@dataclass
class PlannerRequest:
    """One planner request and how it settled."""

    index: int
    command: str
    requested_step: int
    tag: Any = None  # the caller's label (e.g. a stress script's "malformed" flag)
    status: str = PENDING
    settled_step: int | None = None
    latency_s: float | None = None  # from the request to the reply (or to the deadline)
    task: dict | None = None  # the planner's task (its to_dict())
    task_text: str | None = None  # the task applied (after ``prepare``, e.g. routed), in one line
    reason: str | None = None  # why it was rejected
    exchange: dict | None = None  # what the client reports (attempts, HTTP statuses), if it does
    _started: float = field(default=0.0, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "command": self.command, "requested_step": self.requested_step,
                "status": self.status, "settled_step": self.settled_step, "latency_s": self.latency_s,
                "task": self.task, "task_text": self.task_text, "reason": self.reason, "exchange": self.exchange}


class BackgroundPlanner:
    """``planner`` run in a worker thread; results collected by the control loop between steps."""

    def __init__(self, planner: TaskPlanner, deadline: float):
        """``deadline`` (s): a request without a reply by then is rejected."""
        if not (isinstance(deadline, (int, float)) and math.isfinite(deadline) and deadline > 0.0):
            raise ConfigError(f"planner deadline must be a finite number of seconds > 0, got {deadline!r}")
        self.planner = planner
        self.deadline = float(deadline)
        self._clock = time.monotonic
        self.requests: list[PlannerRequest] = []
        self._jobs: queue.Queue = queue.Queue()
        self._done: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._worker = threading.Thread(target=self._work, name="svmpc-planner", daemon=True)
        self._worker.start()

    # -- control-loop side ---------------------------------------------------------------------
    def submit(self, command: str, step: int, tag: Any = None) -> PlannerRequest:
        """Queue ``command`` (returns at once); its result is applied by a later :meth:`apply`."""
        request = PlannerRequest(len(self.requests), command, step, tag)
        request._started = self._clock()
        with self._lock:
            self.requests.append(request)
        self._jobs.put(request)
        return request

    @property
    def pending(self) -> int:
        """Requests not settled yet."""
        with self._lock:
            return sum(1 for r in self.requests if r.status == PENDING)

    def apply(self, holder: Any, step: int, prepare: Callable[[TaskSpec], TaskSpec] | None = None
              ) -> list[PlannerRequest]:
        """Offer every reply that arrived to ``holder`` at ``step``; reject requests past the deadline.

        ``prepare(spec)`` maps each valid task before it is offered (e.g. route planning from where the
        robot is then)."""
        settled: list[PlannerRequest] = []
        while True:
            try:
                request, outcome, exchange, latency = self._done.get_nowait()
            except queue.Empty:
                break
            if request.status != PENDING:  # timed out already: the late reply is dropped
                continue
            request.exchange, request.latency_s = exchange, latency
            self._settle(request, holder, step, outcome, prepare)
            settled.append(request)
        now = self._clock()
        with self._lock:
            late = [r for r in self.requests if r.status == PENDING and now - r._started > self.deadline]
        for request in late:
            request.latency_s = now - request._started
            self._reject(request, holder, step, f"no reply within {self.deadline:g} s")
            settled.append(request)
        return settled

    def close(self) -> None:
        """Stop the worker after its current request; requests still pending are marked unsettled."""
        with self._lock:
            for request in self.requests:
                if request.status == PENDING:
                    request.status, request.reason = UNSETTLED, "the rollout ended before the reply"
        self._jobs.put(None)

    @property
    def rejected_count(self) -> int:
        return sum(1 for r in self.requests if r.status == REJECTED)

    @property
    def accepted_count(self) -> int:
        return sum(1 for r in self.requests if r.status == ACCEPTED)

    # -- internals ------------------------------------------------------------------------------
    def _settle(self, request: PlannerRequest, holder: Any, step: int, outcome: Any,
                prepare: Callable[[TaskSpec], TaskSpec] | None) -> None:
        if isinstance(outcome, BaseException):
            self._reject(request, holder, step, f"{type(outcome).__name__}: {outcome}")
            return
        spec = original = outcome
        try:
            if prepare is not None:
                spec = prepare(spec)
        except Exception as exc:  # noqa: BLE001 - a task the loop cannot prepare is refused
            self._reject(request, holder, step, f"{type(exc).__name__}: {exc}")
            return
        if holder.offer(spec, step=step):
            request.status, request.settled_step, request.task = ACCEPTED, step, original.to_dict()
            request.task_text = spec.describe()
        else:
            request.status, request.settled_step = REJECTED, step
            request.reason = holder.events[-1].detail

    def _reject(self, request: PlannerRequest, holder: Any, step: int, reason: str) -> None:
        reason = " ".join(reason.split())[:300]
        request.status, request.settled_step, request.reason = REJECTED, step, reason
        holder.reject(reason, step=step)

    def _work(self) -> None:
        while True:
            request = self._jobs.get()
            if request is None:
                return
            if request.status != PENDING:
                continue
            try:
                outcome: Any = self.planner.plan(request.command)
            except Exception as exc:  # noqa: BLE001 - the planner is untrusted
                outcome = exc
            latency = self._clock() - request._started
            client = getattr(self.planner, "client", None)
            last = getattr(client, "last", None)
            exchange = last.to_dict() if hasattr(last, "to_dict") else None
            self._done.put((request, outcome, exchange, latency))
