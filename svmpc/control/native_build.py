"""Build and load svmpc's compiled Crocoddyl extensions (``native/*.cpp``).

* ``native_nodes.cpp``: the planar systems' node model (:func:`native_module`);
* ``arm_rows.cpp``: an arm's constraint residuals on pinocchio (:func:`arm_rows_module`);
* ``interior_point_csqp.cpp``: CSQP's SQP around an interior-point QP (:func:`interior_point_module`);

the first two with the MPC's plan check (``native/plan_check.hpp``).

Each extension is compiled once per machine, the first time it is needed
(about 15 s for the node model, about 20 s for the arm's rows), against the C++ headers that ship in the pinned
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
from typing import Callable

from svmpc.systems.c_code import NativeBuildError

_LOG = logging.getLogger(__name__)
_SOURCES = Path(__file__).with_name("native")
_loaded: dict[str, ModuleType] = {}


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
    return _extension("svmpc_native_nodes", "native_nodes.cpp", ("crocoddyl",), (), "15 s")


def arm_rows_module() -> ModuleType:
    """The compiled arm-row extension (pinocchio residuals), built on first use."""
    return _extension("svmpc_arm_rows", "arm_rows.cpp", ("crocoddyl", "pinocchio_default"), _PINOCCHIO_DEFINES, "20 s")


def interior_point_module() -> ModuleType:
    """The extension with CSQP's SQP around an interior-point QP (``interior_point_csqp.cpp``), built on first use.

    Built with NDEBUG, as the Crocoddyl and mim_solvers wheels are: Eigen's index checks in its
    inner loops cost about a fifth of the QP's time, and no class it shares with those libraries
    changes layout with NDEBUG."""
    return _extension("svmpc_interior_point", "interior_point_csqp.cpp", ("crocoddyl", "mim_solvers"), ("NDEBUG",), "40 s")


# what pinocchio's CMake targets (pinocchio_headers, pinocchio_default) add to a compile: its joint variant
# needs the larger Boost.MPL limits, and the template instantiations come from libpinocchio_default
_PINOCCHIO_DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
                      "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
                      "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")


def _extension(name: str, source_name: str, libraries: tuple[str, ...], defines: tuple[str, ...],
               duration: str) -> ModuleType:
    if name in _loaded:
        return _loaded[name]
    import crocoddyl  # registers the base classes the extension derives from

    source = _SOURCES / source_name
    # the key covers the headers too (native/*.hpp, included by the sources)
    text = "\0".join(path.read_text() for path in [source, *sorted(_SOURCES.glob("*.hpp"))])
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    key = hashlib.sha256(f"{text}\0{defines}\0{crocoddyl.__version__}\0{suffix}\0{sys.version}".encode()).hexdigest()[:16]
    target = cache_directory() / f"{name}-{key}{suffix}"
    if not target.exists():
        _compile_extension(source, target, libraries, defines, duration)
    spec = importlib.util.spec_from_file_location(name, target)
    if spec is None or spec.loader is None:
        raise NativeBuildError(f"cannot import {target}")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        raise NativeBuildError(f"cannot import the compiled extension {target}: {exc}") from None
    _loaded[name] = module
    return module


def _compile_extension(source: Path, target: Path, libraries: tuple[str, ...], defines: tuple[str, ...],
                       duration: str) -> None:
    compiler = os.environ.get("CXX", "c++")
    if shutil.which(compiler) is None:
        raise NativeBuildError(f"no C++ compiler '{compiler}' on PATH (set CXX, or use the python node backend)")
    prefix = cmeel_prefix()
    python_include = sysconfig.get_paths()["include"]
    if not (Path(python_include) / "Python.h").exists():
        raise NativeBuildError(f"Python's headers are not under {python_include}")
    library_dir = prefix / "lib"
    boost_python = f"boost_python{sys.version_info.major}{sys.version_info.minor}"
    target.parent.mkdir(parents=True, exist_ok=True)
    _LOG.info("compiling svmpc's %s once (about %s) into %s", source.name, duration, target)
    with tempfile.NamedTemporaryFile(dir=target.parent, suffix=".tmp", delete=False) as handle:
        temporary = Path(handle.name)
    command = [
        compiler, "-O2", "-std=c++17", "-shared", "-fPIC",
        "-DPINOCCHIO_ENABLE_COMPATIBILITY_WITH_VERSION_2", *(f"-D{define}" for define in defines),
        f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'eigen3'}", f"-I{python_include}",
        # pinocchio 4 keeps its version-2 header paths (which Crocoddyl includes) under include/pinocchio/deprecated
        f"-I{prefix / 'include' / 'pinocchio' / 'deprecated'}",
        str(source), "-o", str(temporary),
        f"-L{library_dir}", *(f"-l{library}" for library in libraries), f"-l{boost_python}", "-ldl",
        f"-Wl,-rpath,{library_dir}",
    ]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
        if result.returncode != 0:
            errors = [line for line in result.stderr.splitlines() if "error" in line]
            first = errors[0] if errors else (result.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise NativeBuildError(f"{compiler} could not build {source.name}: {first.strip()}")
        os.replace(temporary, target)
    except subprocess.TimeoutExpired:
        raise NativeBuildError(f"{compiler} did not finish building {source.name} in 600 s") from None
    finally:
        temporary.unlink(missing_ok=True)


def loaded_native_module() -> ModuleType | None:
    """The node-model extension if this process has loaded it (never builds it)."""
    return _loaded.get("svmpc_native_nodes")


def native_available(build: Callable[[], ModuleType] | None = None) -> tuple[bool, str]:
    """(True, "") when the extension ``build`` makes (default: the node model) can be built and loaded here,
    else (False, why)."""
    try:
        (build or native_module)()
    except NativeBuildError as exc:
        return False, str(exc)
    return True, ""
