"""Which implementation runs the MPC's shooting nodes: Python models or compiled ones.

* ``python``: Crocoddyl action models written in Python (scalar code; ~10 us per node call);
* ``native``: svmpc's compiled node model (:mod:`svmpc.control.native_action_model`; no Python
  per call), an error where it cannot be built here;
* ``auto``: native where it can be built, else python (the reason is logged once).

Both compute the same node (tests compare them to round-off); the native one needs a C and a C++
compiler at first use and a grid value function for SV-MPC.  The environment variable
``SVMPC_NODE_BACKEND=python`` (or ``native``) turns every ``auto`` into that backend, e.g. on a
machine without compilers, or where many short processes would each translate their nodes again.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Callable

from svmpc.config.scenario_tables import NODE_BACKENDS
from svmpc.errors import ConfigError

__all__ = ["NODE_BACKENDS", "build_with_backend", "check_backend", "resolved_backend"]
_LOG = logging.getLogger(__name__)
_WARNED: set[str] = set()


def check_backend(backend: str) -> str:
    """``backend`` if it is one of :data:`NODE_BACKENDS`, else a ConfigError."""
    if backend not in NODE_BACKENDS:
        raise ConfigError(f"node backend must be one of {', '.join(NODE_BACKENDS)}, got {backend!r}")
    return backend


def resolved_backend(backend: str) -> str:
    """``backend``, with ``auto`` replaced by ``$SVMPC_NODE_BACKEND`` when that is set."""
    check_backend(backend)
    override = os.environ.get("SVMPC_NODE_BACKEND", "")
    if backend != "auto" or not override:
        return backend
    if override not in NODE_BACKENDS:
        raise ConfigError(f"SVMPC_NODE_BACKEND must be one of {', '.join(NODE_BACKENDS)}, got {override!r}")
    return override


def build_with_backend(backend: str, build_native: Callable[[], Any]) -> Any:
    """The native build's result, or None to use the Python models (``auto`` where native fails)."""
    from svmpc.systems.c_code import NativeBuildError
    from svmpc.systems.scalar_code import UnsupportedTrace

    try:
        return build_native()
    except (NativeBuildError, UnsupportedTrace, ConfigError, OSError) as exc:
        # OSError: the compiled-code cache cannot be written (read-only home, full disk)
        reason = f"compiled-code cache: {exc}" if isinstance(exc, OSError) else str(exc)
        if backend == "native":
            raise ConfigError(f"native node backend: {reason}") from None
        if reason not in _WARNED:
            _WARNED.add(reason)
            _LOG.warning("native node backend unavailable, using the python nodes: %s", reason)
        return None
