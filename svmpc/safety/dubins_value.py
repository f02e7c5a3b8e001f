"""The converged safety value function of a Dubins-car scenario, and its cache."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario, grid_bounds
from svmpc.config.limits import check_grid_fits
from svmpc.errors import ArtifactError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.scenario_value import solve_grid_value, software_versions  # noqa: F401  (re-exported)
from svmpc.safety.value_artifact import (  # noqa: F401  (save_value_function: re-exported, as before)
    check_value_for,
    load_or_compute,
    read_value_function,
    save_value_function,
)
from svmpc.systems.dubins_car import DubinsCar
from svmpc.systems.planar_failure_set import PlanarFailureSet

if TYPE_CHECKING:  # the solver imports jax; loading an artifact must not
    from svmpc.safety.converged_solve import ConvergenceReport

DEFAULT_CACHE_DIR = Path("cache")


def dubins_grid_spec(scenario: DubinsScenario) -> GridSpec:
    """The value grid of a scenario: walls padded inside, heading periodic."""
    lower, upper = grid_bounds(scenario)
    return GridSpec(lower, upper, scenario.value_grid.shape, (False, False, True, False),
                    ("px", "py", "theta", "v"))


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
    check_grid_fits(tuple(scenario.value_grid.shape))
    spec = dubins_grid_spec(scenario)
    nodes = spec.node_states()
    failure = PlanarFailureSet.from_scenario(scenario)
    margin = failure.margin_grid(nodes[..., 0], nodes[..., 1]).astype(np.float32)
    return solve_grid_value(DubinsCar(scenario.vehicle), spec, margin, scenario.value_grid, scenario.to_dict(),
                            scenario.safety_hash(), progress, allow_unconverged, report_to)


def load_value_function(
    path: str | Path, scenario: DubinsScenario | None = None, require_converged: bool = True
) -> GridValueFunction:
    """Load an artifact; refuse one made for another scenario or one that did not converge."""
    vf = read_value_function(path)
    if scenario is not None:
        check_value_for(vf, str(path), scenario.safety_hash(), dubins_grid_spec(scenario),
                        "svmpc value dubins --scenario FILE --out PATH", require_converged)
    elif require_converged and not vf.metadata.get("convergence", {}).get("converged", False):
        raise ArtifactError(f"{path} holds a value function that did not converge; recompute it")
    return vf


def cached_value_path(scenario: DubinsScenario, cache_dir: Path = DEFAULT_CACHE_DIR) -> Path:
    """Where the cached value function of a scenario lives (named by its safety hash)."""
    return Path(cache_dir) / f"dubins-{scenario.safety_hash()[:16]}.npz"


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
    return load_or_compute(
        value_path, cached_value_path(scenario, cache_dir), lambda path: load_value_function(path, scenario),
        lambda: compute_dubins_value(scenario, progress=progress,
                                     report_to=lambda r: log(f"value function: {r.summary()}")),
        scenario.value_grid.shape, log)
