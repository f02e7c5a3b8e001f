"""What this machine can run: versions of the pinned stack against the pins, JAX's devices, the cores.

``svmpc doctor`` prints it.  Each package is imported in this process, in the
order the stack needs (pinocchio and crocoddyl before mim_solvers), and its
version is compared with the pin in svmpc's own metadata.
"""

from __future__ import annotations

import importlib
import os
import platform
import re
from dataclasses import dataclass
from importlib import metadata

# (distribution, module to import or None): the order matters (crocoddyl before mim_solvers, stack-facts).
STACK = (
    ("numpy", "numpy"), ("scipy", "scipy"), ("libpinocchio", None), ("pin", "pinocchio"), ("crocoddyl", "crocoddyl"),
    ("mim-solvers", "mim_solvers"), ("proxsuite", "proxsuite"), ("jax", "jax"), ("jaxlib", "jaxlib"),
    ("hj-reachability", "hj_reachability"), ("optax", "optax"), ("matplotlib", "matplotlib"),
    ("pybullet", "pybullet"), ("typer", "typer"), ("rich", "rich"),
)
OPTIONAL = (("ray", "ray"),)  # pip install 'svmpc[cluster]'


@dataclass(frozen=True)
class PackageCheck:
    """One package: installed version, pinned version (None: not pinned), and whether it imports."""

    distribution: str
    installed: str | None
    pinned: str | None
    import_error: str | None
    optional: bool = False

    @property
    def ok(self) -> bool:
        if self.installed is None:
            return self.optional
        return self.import_error is None and (self.pinned is None or self.pinned == self.installed)

    def line(self) -> str:
        if self.installed is None:
            return f"{self.distribution}: not installed" + (" (optional)" if self.optional else " (REQUIRED)")
        pin = "" if self.pinned is None else (" (pinned)" if self.pinned == self.installed
                                              else f" (pinned {self.pinned}: MISMATCH)")
        state = "imports" if self.import_error is None else f"IMPORT FAILS: {self.import_error}"
        return f"{self.distribution} {self.installed}{pin}: {state}"


def svmpc_pins() -> dict[str, str]:
    """``name -> version`` of every ``==`` pin in the installed svmpc's requirements (extras included)."""
    try:
        requirements = metadata.requires("svmpc") or []
    except metadata.PackageNotFoundError:
        return {}
    pins = {}
    for requirement in requirements:
        match = re.match(r"^\s*([A-Za-z0-9_.-]+)\s*==\s*([^\s;,]+)", requirement)
        if match:
            pins[match.group(1).lower().replace("_", "-")] = match.group(2)
    return pins


def check_package(distribution: str, module: str | None, pins: dict[str, str], optional: bool = False) -> PackageCheck:
    """Version and import of one package."""
    try:
        installed = metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return PackageCheck(distribution, None, pins.get(distribution), None, optional)
    error = None
    try:
        if module is not None:
            importlib.import_module(module)
    except Exception as exc:  # any failure to import is what the doctor reports
        error = f"{exc.__class__.__name__}: {' '.join(str(exc).split())[:160]}"
    return PackageCheck(distribution, installed, pins.get(distribution), error, optional)


def stack_checks() -> list[PackageCheck]:
    """Every package of the stack, then the optional ones."""
    pins = svmpc_pins()
    return ([check_package(d, m, pins) for d, m in STACK]
            + [check_package(d, m, pins, optional=True) for d, m in OPTIONAL])


def jax_devices() -> tuple[str, list[str]]:
    """JAX's default backend and its devices (the grid solve and the training run there)."""
    try:
        import jax

        return jax.default_backend(), [f"{d.platform}:{d.id} {getattr(d, 'device_kind', '')}".strip()
                                       for d in jax.devices()]
    except Exception as exc:
        return "unavailable", [f"{exc.__class__.__name__}: {' '.join(str(exc).split())[:160]}"]


def machine_lines() -> list[str]:
    """Python, platform, cores (all and usable by this process)."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return [f"python {platform.python_version()} ({platform.machine()}, {platform.system()})",
            f"cores: {os.cpu_count()} ({usable} usable by this process; the local pool's default)"]
