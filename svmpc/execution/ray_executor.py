"""Jobs on a Ray cluster: a local one started for the run (``--cluster auto``) or a running one (an address).

Ray is imported only here, and only when a cluster is asked for.  The batch's
function and workload are put into the object store once (``ray.put``: the
value artifact's ~15 MB travel once, not per job); each task carries a
reference, and a worker process builds its context from it on its first job
of the batch.  A worker that dies has its task re-run (``max_retries``), and
each job's result is taken once, by its index: none is lost or counted twice.
An exception or an interrupt in the driver cancels the tasks still
outstanding.  Connecting to a running cluster ships this svmpc package to its
workers (``runtime_env`` ``py_modules``); the pinned stack must be installed
on every node.
"""

from __future__ import annotations

import logging
import socket
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Iterator

from svmpc.errors import ExecutionError, SvmpcError
from svmpc.execution.executor import Executor
from svmpc.execution.job_batch import JobBatch, context_for

# Task re-runs after its worker process died (killed, out of memory, node lost); application errors are
# not retried: a job is deterministic, so it would fail the same way again.
MAX_TASK_RETRIES = 3
# Object store of a cluster started here: the batches' workloads (a value artifact is ~15-30 MB) and
# results in flight; Ray's default (30 % of RAM) is far more than a study needs on a shared machine.
LOCAL_OBJECT_STORE_BYTES = 512 * 2**20
INSTALL_HINT = "pip install 'svmpc[cluster]'"
# Seconds to wait for a cluster's address to accept a TCP connection before Ray is asked to join it.
PROBE_TIMEOUT = 10.0
# The driver's "ray" logger: warnings and errors only (svmpc reports what it connected to itself).
RAY_LOGGING_LEVEL = logging.WARNING


def import_ray() -> Any:
    """The ``ray`` module, or one ExecutionError line saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ExecutionError(f"--cluster needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def probe_address(address: str, timeout: float = PROBE_TIMEOUT) -> None:
    """One ExecutionError line unless something accepts a TCP connection at ``address`` (HOST:PORT or
    ray://HOST:PORT); Ray itself retries an unreachable address for minutes, logging each try."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        if isinstance(exc, socket.timeout):
            reason = f"no answer within {timeout:g} s"
        raise ExecutionError(f"--cluster: nothing answers at {address} ({reason}); is the Ray head running there?") \
            from None


@dataclass(frozen=True)
class _StoredBatch:
    """A worker's handle on a batch in the object store (a reference nested in it is not fetched eagerly)."""

    reference: Any

    def build(self) -> tuple[Any, Any]:
        import ray

        run_job, workload = ray.get(self.reference)
        return run_job, workload.build()


def _ray_job(token: str, stored: _StoredBatch, index: int, job: Any) -> tuple[int, Any]:
    run_job, context = context_for(token, stored)
    return index, run_job(context, job)


@contextmanager
def _interrupts_unwrapped() -> Iterator[None]:
    """Re-raise an interrupt that arrived inside Ray's compiled wait as itself.

    The SIGINT/SIGTERM handler (:mod:`svmpc.cli.interrupts`) raises while Ray's Cython code
    checks for signals, which then reports a SystemError caused by the interrupt.
    """
    try:
        yield
    except SystemError as exc:
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, BaseException) and not isinstance(cause, Exception):
            raise cause from None
        raise


class RayExecutor(Executor):
    """Ray: ``address`` None starts a local cluster of ``workers`` CPUs; else connect to the cluster there.

    If Ray is already initialised in this process (a test's cluster), that cluster
    is used and left running.
    """

    def __init__(self, address: str | None = None, workers: int = 1, log: Any = print):
        self.ray = import_ray()
        self.address = address
        self.requested_workers = max(1, int(workers))
        self.workers = self.requested_workers
        self._log = log
        self._owned = False
        self._connected = False

    @property
    def description(self) -> str:
        where = "a local Ray cluster" if self.address is None else f"the Ray cluster at {self.address}"
        return f"{where} ({self.workers} CPUs)"

    def connect(self) -> None:
        """Start or join the cluster (once)."""
        if self._connected:
            return
        ray = self.ray
        if not ray.is_initialized():
            if self.address is not None:
                probe_address(self.address)
            try:
                with warnings.catch_warnings():
                    # Ray starts its services with subprocess (fork + exec at once), which JAX's fork hook
                    # warns about; nothing runs between the fork and the exec.
                    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
                    self._init()
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError... by version
                target = "start a local Ray cluster" if self.address is None else f"reach {self.address}"
                raise ExecutionError(f"--cluster: could not {target} ({exc.__class__.__name__}: "
                                     f"{' '.join(str(exc).split())[:200]})") from None
            self._owned = True
        self._connected = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._log(f"running on {self.description}")

    def _init(self) -> None:
        # Ray's own INFO lines ("Connecting to existing Ray cluster at ...", "Started a local Ray instance")
        # would precede svmpc's one-line error, or its "running on ..." line: only its warnings reach stderr.
        quiet = {"log_to_driver": False, "logging_level": RAY_LOGGING_LEVEL}
        if self.address is None:
            # address "local": always a new cluster, never one that `ray start` left running on this machine.
            self.ray.init(address="local", num_cpus=self.requested_workers, include_dashboard=False,
                          object_store_memory=LOCAL_OBJECT_STORE_BYTES, **quiet)
        else:
            import svmpc

            self.ray.init(address=self.address, runtime_env={"py_modules": [svmpc]}, **quiet)

    def close(self) -> None:
        if self._owned:
            self.ray.shutdown()
            self._owned = False
        self._connected = False

    def _completions(self, batch: JobBatch, jobs: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        self.connect()
        ray = self.ray
        stored = _StoredBatch(ray.put((batch.run_job, batch.workload)))
        task = ray.remote(_ray_job).options(num_cpus=1, max_retries=MAX_TASK_RETRIES, retry_exceptions=False)
        outstanding = [task.remote(batch.token, stored, index, job) for index, job in jobs]
        try:
            while outstanding:
                with _interrupts_unwrapped():
                    ready, outstanding = ray.wait(outstanding, num_returns=1)
                    result = self._result(ready[0])
                yield result
        finally:
            # Done, failed or interrupted: nothing keeps running for us.  A queued task is dropped and a
            # running one gets KeyboardInterrupt; force=True (kill the worker) crashed Ray 2.61's driver
            # (task_manager.cc check) when many tasks were cancelled at once.
            for reference in outstanding:
                try:
                    ray.cancel(reference, force=False)
                except Exception:  # already finished, or the cluster is gone
                    pass

    def _result(self, reference: Any) -> tuple[int, Any]:
        ray = self.ray
        try:
            return ray.get(reference)
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, (SvmpcError, KeyboardInterrupt)):
                raise cause from None
            raise
        except ray.exceptions.RayError as exc:  # the worker kept dying, the node was lost...
            raise ExecutionError(f"a cluster job failed after {MAX_TASK_RETRIES} retries "
                                 f"({exc.__class__.__name__}: {' '.join(str(exc).split())[:200]})") from None
