"""The ``--cluster`` option: the local pool (absent), a local Ray cluster (``auto``), or a cluster's address."""

from __future__ import annotations

import re
from typing import Callable

from svmpc.errors import ConfigError
from svmpc.execution.executor import Executor
from svmpc.execution.local_executor import LocalExecutor

AUTO = "auto"
_ADDRESS = re.compile(r"^(ray://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?):([0-9]{1,5})$")


def parse_cluster(text: str | None, option: str = "--cluster") -> str | None:
    """None (no cluster), ``"auto"``, or a validated ``HOST:PORT`` / ``ray://HOST:PORT``; else ConfigError."""
    if text is None:
        return None
    value = str(text).strip()
    if value == AUTO:
        return AUTO
    match = _ADDRESS.match(value)
    if match is None or not 1 <= int(match.group(4)) <= 65535:
        raise ConfigError(f"{option}: expected 'auto' (start a local Ray cluster) or HOST:PORT of a running one "
                          f"(ray://HOST:PORT for Ray Client), got {text!r:.80}")
    return value


def executor_for(cluster: str | None, workers: int, log: Callable[[str], None] = print) -> Executor:
    """The executor of a run: the local pool of ``workers`` processes, or Ray (imported only here)."""
    cluster = parse_cluster(cluster)
    if cluster is None:
        return LocalExecutor(workers)
    from svmpc.execution.ray_executor import RayExecutor

    return RayExecutor(None if cluster == AUTO else cluster, workers, log)
