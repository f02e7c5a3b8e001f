"""A user's system from a Python file named by a scenario: ``[system] python = "my_robot.py:make_system"``.

The file is imported by its path (relative to the scenario file), under a private module name, and
``make_system(**parameters)`` is called with the other keys of the ``[system]`` table; it must return
a :class:`~svmpc.systems.jax_system.JaxControlAffineSystem`.  Every problem is a one-line
ConfigError naming the field.  A scenario that names a Python file runs that file's code: use files
you trust, as with any Python script.
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from pathlib import Path
from typing import Any, Mapping

from svmpc.config.input_files import read_text_file
from svmpc.config.limits import MAX_SCENARIO_FILE_BYTES
from svmpc.errors import ConfigError, SvmpcError
from svmpc.systems.jax_system import JaxControlAffineSystem

REFERENCE = re.compile(r"(?P<file>[^:]+\.py):(?P<name>[A-Za-z_][A-Za-z0-9_]*)")


def system_from_factory(reference: Any, base_dir: Path, parameters: Mapping[str, Any],
                        where: str = "system") -> JaxControlAffineSystem:
    """Import ``FILE.py`` (relative to ``base_dir``) and return ``NAME(**parameters)`` for ``FILE.py:NAME``."""
    here = f"{where}.python"
    match = REFERENCE.fullmatch(reference) if isinstance(reference, str) else None
    if match is None:
        raise ConfigError(f"{here}: expected \"FILE.py:FUNCTION\" (a factory returning a JaxControlAffineSystem), "
                          f"got {reference!r:.80}")
    path = (base_dir / match["file"]).resolve()
    if not path.is_file():
        raise ConfigError(f"{here}: Python file not found: {path}")
    source = read_text_file(path, f"{here} file", MAX_SCENARIO_FILE_BYTES, ConfigError)
    module = _import(path, source, here)
    factory = getattr(module, match["name"], None)
    if factory is None:
        raise ConfigError(f"{here}: {path.name} defines no '{match['name']}'")
    if not callable(factory):
        raise ConfigError(f"{here}: {path.name}:{match['name']} is not callable")
    try:
        system = factory(**dict(parameters))
    except SvmpcError as exc:
        raise ConfigError(f"{here}: {match['name']}(...) refused its parameters: {exc}") from None
    except Exception as exc:  # noqa: BLE001  (the user's code: any error becomes one line)
        raise ConfigError(f"{here}: {match['name']}({', '.join(parameters)}) raised "
                          f"{type(exc).__name__}: {_one_line(exc)}") from None
    if not isinstance(system, JaxControlAffineSystem):
        raise ConfigError(f"{here}: {match['name']}(...) returned {type(system).__name__}, not a "
                          f"JaxControlAffineSystem (svmpc.JaxControlAffineSystem)")
    return system


def _import(path: Path, source: str, here: str) -> Any:
    """The module of ``path``, named by its content's hash (importing the same text twice reuses it)."""
    name = f"svmpc_user_system_{hashlib.sha256(source.encode()).hexdigest()[:16]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{here}: cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before its code runs: dataclasses and pickling look the module up
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)  # noqa: S102  (the user's own file)
    except Exception as exc:  # noqa: BLE001
        del sys.modules[name]
        raise ConfigError(f"{here}: importing {path.name} raised {type(exc).__name__}: {_one_line(exc)}") from None
    return module


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:300]
