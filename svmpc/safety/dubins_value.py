"""The converged safety value function of a Dubins-car scenario, and its cache."""

from __future__ import annotations

import datetime
import platform
from importlib import metadata as package_metadata
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario, grid_bounds
from svmpc.errors import ArtifactError, ConvergenceError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.value_artifact import (
    check_scenario_hash,
    read_value_function,
    save_value_function,
)
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet
from svmpc.systems.registry import describe_system

if TYPE_CHECKING:  # the solver imports jax; loading an artifact must not
    from svmpc.safety.converged_solve import ConvergenceReport

DEFAULT_CACHE_DIR = Path("cache")


def dubins_grid_spec(scenario: DubinsScenario) -> GridSpec:
    """The value grid of a scenario: walls padded inside, heading periodic."""
    lower, upper = grid_bounds(scenario)
    return GridSpec(lower, upper, scenario.value_grid.shape, (False, False, True, False),
                    ("px", "py", "theta", "v"))


def software_versions() -> dict[str, str]:
    """Versions of the packages that determine the computed value."""
    versions = {"python": platform.python_version()}
    for name in ("svmpc", "numpy", "jax", "jaxlib", "hj-reachability"):
        try:
            versions[name] = package_metadata.version(name)
        except package_metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def compute_dubins_value(
    scenario: DubinsScenario,
    progress: bool = True,
    allow_unconverged: bool = False,
    report_to: Callable[[ConvergenceReport], None] | None = None,
) -> GridValueFunction:
    """Solve the avoid problem on the scenario's grid until converged.

    Raises ConvergenceError when the residual is still above tolerance at the
    time cap, unless ``allow_unconverged`` (then metadata says converged=False).
    """
    from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid

    spec = dubins_grid_spec(scenario)
    system = DubinsCar(scenario.vehicle)
    nodes = spec.node_states()
    failure = PlanarFailureSet.from_scenario(scenario)
    margin = failure.margin_grid(nodes[..., 0], nodes[..., 1]).astype(np.float32)
    grid_cfg = scenario.value_grid
    settings = ConvergenceSettings(grid_cfg.accuracy, grid_cfg.tolerance, grid_cfg.max_time,
                                   grid_cfg.check_interval)
    values, report = solve_converged_avoid(system, spec, margin, settings, progress=progress)
    if report_to is not None:
        report_to(report)
    if not report.converged and not allow_unconverged:
        raise ConvergenceError(
            f"safety value did NOT converge: residual {report.residual:.2e} > tolerance "
            f"{report.tolerance:.0e} after {report.simulated_time:.2f} s simulated; raise "
            f"value_grid.max_time or the tolerance in the scenario (or pass --allow-unconverged)"
        )
    metadata = {
        "system": describe_system(system),
        "scenario": scenario.to_dict(),
        "safety_hash": scenario.safety_hash(),
        "solver": {"package": "hj_reachability", "accuracy": settings.accuracy,
                   "tolerance": settings.tolerance, "max_time": settings.max_time,
                   "check_interval": settings.check_interval,
                   "value_postprocessor": "min(V, l)", "speed_limits": "saturated in the Hamiltonian"},
        "convergence": report.to_dict(),
        "software": software_versions(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return GridValueFunction(values, spec, system, metadata)


def load_value_function(
    path: str | Path, scenario: DubinsScenario | None = None, require_converged: bool = True
) -> GridValueFunction:
    """Load an artifact; refuse one made for another scenario or one that did not converge."""
    vf = read_value_function(path)
    if scenario is not None:
        check_scenario_hash(vf, scenario.safety_hash(), str(path))
        if vf.spec != dubins_grid_spec(scenario):
            raise ArtifactError(f"{path}: its grid does not match the scenario's value grid")
    if require_converged and not vf.metadata.get("convergence", {}).get("converged", False):
        raise ArtifactError(f"{path} holds a value function that did not converge; recompute it")
    return vf


def cached_value_path(scenario: DubinsScenario, cache_dir: Path = DEFAULT_CACHE_DIR) -> Path:
    """Where the cached value function of a scenario lives (named by its safety hash)."""
    return Path(cache_dir) / f"dubins-{scenario.safety_hash()[:16]}.npz"


def load_or_compute_dubins_value(
    scenario: DubinsScenario,
    cache_dir: Path = DEFAULT_CACHE_DIR,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> GridValueFunction:
    """Reuse the cached value function when its hash matches, else compute and cache it."""
    path = cached_value_path(scenario, cache_dir)
    if path.exists():
        try:
            vf = load_value_function(path, scenario)
            log(f"value function: reusing cache {path}")
            return vf
        except ArtifactError as exc:
            log(f"value function: cache unusable ({exc}); recomputing")
    log(f"value function: computing on grid {scenario.value_grid.shape} (cached to {path})")
    vf = compute_dubins_value(scenario, progress=progress,
                              report_to=lambda r: log(f"value function: {r.summary()}"))
    save_value_function(vf, path)
    return vf


def resolve_dubins_value(
    scenario: DubinsScenario,
    value_path: Path | None,
    cache_dir: Path = DEFAULT_CACHE_DIR,
    log: Callable[[str], None] = print,
    progress: bool = True,
) -> tuple[GridValueFunction, Path]:
    """The value function a command uses, and the file that worker processes load it from.

    With ``value_path`` (``--value FILE``) that artifact is loaded and its path returned;
    nothing is computed or cached.  A missing file, one made for another scenario or one
    that did not converge raises ArtifactError.  Without it, the cache is used (computed
    and saved there when absent or unusable).
    """
    if value_path is not None:
        path = Path(value_path)
        vf = load_value_function(path, scenario)
        log(f"value function: using {path}")
        return vf, path
    vf = load_or_compute_dubins_value(scenario, cache_dir, progress=progress, log=log)
    return vf, cached_value_path(scenario, cache_dir)
