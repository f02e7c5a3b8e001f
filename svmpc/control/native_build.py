"""Build and load svmpc's compiled Crocoddyl node model (``native/native_nodes.cpp``).

The extension is compiled once per machine, the first time a native MPC is
built (about 10-20 s), against the C++ headers that ship in the pinned
Crocoddyl, Boost and Eigen wheels (cmeel), and cached under
``$SVMPC_NATIVE_CACHE`` (default ``~/.cache/svmpc/native``) by a hash of its
source, the Crocoddyl version and the Python ABI: a later process imports the
cached file.  Files are compiled under a temporary name and renamed, so an
interrupted or concurrent build never leaves a broken module behind.  Any
failure (no C++ compiler, missing headers) raises
:class:`~svmpc.systems.c_code.NativeBuildError` with one line saying why.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import logging
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from types import ModuleType

from svmpc.systems.c_code import NativeBuildError

_LOG = logging.getLogger(__name__)
_SOURCE = Path(__file__).with_name("native") / "native_nodes.cpp"
_MODULE_NAME = "svmpc_native_nodes"
_loaded: ModuleType | None = None


def cache_directory() -> Path:
    """Where compiled native code is kept (``$SVMPC_NATIVE_CACHE`` or ``~/.cache/svmpc/native``)."""
    configured = os.environ.get("SVMPC_NATIVE_CACHE")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except RuntimeError:  # no home directory
            base = os.path.join(tempfile.gettempdir(), f"svmpc-cache-{os.getuid()}")
    return Path(base) / "svmpc" / "native"


def cmeel_prefix() -> Path:
    """The prefix of the cmeel wheels (Crocoddyl's headers and libraries)."""
    import crocoddyl

    # crocoddyl lives in <prefix>/lib/pythonX.Y/site-packages/crocoddyl
    prefix = Path(crocoddyl.__file__).resolve().parents[4]
    if not (prefix / "include" / "crocoddyl").is_dir():
        raise NativeBuildError(f"Crocoddyl's C++ headers are not under {prefix / 'include'}")
    if not (prefix / "include" / "eigen3" / "Eigen").is_dir():
        raise NativeBuildError(f"Eigen's headers are not under {prefix / 'include' / 'eigen3'} "
                               "(pip install cmeel-eigen)")
    return prefix


def native_module() -> ModuleType:
    """The compiled node-model extension, built on first use (see the module docstring)."""
    global _loaded
    if _loaded is not None:
        return _loaded
    import crocoddyl  # registers the base classes the extension derives from

    source = _SOURCE.read_text()
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    key = hashlib.sha256(f"{source}\0{crocoddyl.__version__}\0{suffix}\0{sys.version}".encode()).hexdigest()[:16]
    target = cache_directory() / f"{_MODULE_NAME}-{key}{suffix}"
    if not target.exists():
        _compile_extension(target)
    spec = importlib.util.spec_from_file_location(_MODULE_NAME, target)
    if spec is None or spec.loader is None:
        raise NativeBuildError(f"cannot import {target}")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        raise NativeBuildError(f"cannot import the native node model {target}: {exc}") from None
    _loaded = module
    return module


def _compile_extension(target: Path) -> None:
    compiler = os.environ.get("CXX", "c++")
    if shutil.which(compiler) is None:
        raise NativeBuildError(f"no C++ compiler '{compiler}' on PATH (set CXX, or use the python node backend)")
    prefix = cmeel_prefix()
    python_include = sysconfig.get_paths()["include"]
    if not (Path(python_include) / "Python.h").exists():
        raise NativeBuildError(f"Python's headers are not under {python_include}")
    libraries = prefix / "lib"
    boost_python = f"boost_python{sys.version_info.major}{sys.version_info.minor}"
    target.parent.mkdir(parents=True, exist_ok=True)
    _LOG.info("compiling svmpc's native node model once (about 15 s) into %s", target)
    with tempfile.NamedTemporaryFile(dir=target.parent, suffix=".tmp", delete=False) as handle:
        temporary = Path(handle.name)
    command = [
        compiler, "-O2", "-std=c++17", "-shared", "-fPIC",
        "-DPINOCCHIO_ENABLE_COMPATIBILITY_WITH_VERSION_2",
        f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'eigen3'}", f"-I{python_include}",
        str(_SOURCE), "-o", str(temporary),
        f"-L{libraries}", "-lcrocoddyl", f"-l{boost_python}", "-ldl", f"-Wl,-rpath,{libraries}",
    ]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
        if result.returncode != 0:
            errors = [line for line in result.stderr.splitlines() if "error" in line]
            first = errors[0] if errors else (result.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise NativeBuildError(f"{compiler} could not build the native node model: {first.strip()}")
        os.replace(temporary, target)
    except subprocess.TimeoutExpired:
        raise NativeBuildError(f"{compiler} did not finish building the native node model in 600 s") from None
    finally:
        temporary.unlink(missing_ok=True)


def loaded_native_module() -> ModuleType | None:
    """The extension if this process has loaded it (never builds it)."""
    return _loaded


def native_available() -> tuple[bool, str]:
    """(True, "") when the native node model can be built and loaded here, else (False, why)."""
    try:
        native_module()
    except NativeBuildError as exc:
        return False, str(exc)
    return True, ""
