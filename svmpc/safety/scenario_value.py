"""The converged grid safety value of any scenario, its memory check, artifact and cache.

Same solver, stopping rule and artifact format as the Dubins study's value
(:mod:`svmpc.safety.converged_solve`, :mod:`svmpc.safety.value_artifact`): the
avoid problem with value postprocessor min(V, l), advanced until
max|dV|/dt < tolerance, saturated axes handled in the Hamiltonian.  Before
anything is allocated the solve's memory is estimated and compared with the
machine's available memory.
"""

from __future__ import annotations

import datetime
import platform
from importlib import metadata as package_metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from svmpc.config.limits import check_grid_fits, check_value_devices
from svmpc.config.scenario_tables import ValueGridConfig
from svmpc.errors import ConvergenceError, EmptySafeSetError
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.safety.value_artifact import check_value_for, load_or_compute, read_value_function
from svmpc.scenarios.scenario import Scenario
from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.registry import describe_system

if TYPE_CHECKING:
    from svmpc.safety.converged_solve import ConvergenceReport
    from svmpc.safety.grid_sharding import GridSharding
    from svmpc.systems.rate_disturbance import RateDisturbance

DEFAULT_CACHE_DIR = Path("cache")


def scenario_grid_spec(scenario: Scenario) -> GridSpec:
    """The value grid of a scenario (see :meth:`Scenario.grid_bounds`)."""
    lower, upper = scenario.grid_bounds()
    periodic = tuple(a.periodic for a in scenario.system.state_axes)
    return GridSpec(tuple(float(v) for v in lower), tuple(float(v) for v in upper),
                    tuple(scenario.value_grid.shape), periodic, scenario.system.state_names)


def compute_value(
    scenario: Scenario,
    progress: bool = True,
    allow_unconverged: bool = False,
    report_to: Callable[["ConvergenceReport"], None] | None = None,
    devices: int | None = None,
    devices_option: str = "--devices",
) -> GridValueFunction:
    """Solve the scenario's avoid problem on its grid until converged (an arm scenario: its braking set).

    ``devices`` (default: the scenario's ``[value] devices``, 1) shards the solve over that many JAX
    devices (docs/scale.md); one device is the unsharded solve.

    Raises ConvergenceError when the residual is still above tolerance at the
    time cap (unless ``allow_unconverged``), ConfigError when the grid does not
    fit in memory (per device), the devices do not divide its leading axis, or the safe set is empty.
    """
    from svmpc.scenarios.arm_scenario import ArmScenario

    if isinstance(scenario, ArmScenario):  # no grid: the certified braking set V_b (docs/arms.md)
        from svmpc.safety.braking_value import BrakingValueFunction

        return BrakingValueFunction.from_scenario(scenario)  # type: ignore[return-value]
    if devices is None:
        devices, devices_option = scenario.value_solve.devices, f"{scenario.source}: [value] devices ="
    else:
        devices = check_value_devices(devices, devices_option)
    shape = tuple(scenario.value_grid.shape)
    sharding = None
    if devices == 1:
        check_grid_fits(shape)
    else:
        from svmpc.safety.grid_sharding import grid_sharding, memory_pool

        sharding = grid_sharding(devices, shape, devices_option, f"{scenario.system.state_names[0]}")
        available, sharing, pool = memory_pool(sharding)
        check_grid_fits(shape, available, devices, sharing, pool)
    spec = scenario_grid_spec(scenario)
    nodes = spec.node_states()
    margin = np.asarray(scenario.failure.margin_grid(nodes), dtype=np.float32)
    return solve_grid_value(scenario.system, spec, margin, scenario.value_grid, scenario.to_dict(),
                            scenario.safety_hash(), progress, allow_unconverged, report_to,
                            scenario.disturbance if scenario.robust else None, sharding)


def check_safe_set(scenario_name: str, symbol: str, values: np.ndarray, admissible: int = 0) -> None:
    """Refuse an empty safe set: no grid node with ``symbol`` (l or V) >= 0, reported with the fraction.

    For V, ``admissible`` is the number of nodes with l >= 0: a V that is negative everywhere although
    they exist means either that no state can stay safe, or that the grid is too coarse (a coarse
    grid's numerical dissipation erodes {V >= 0}); the message says both and names a finer grid."""
    safe = int(np.count_nonzero(values >= 0.0))
    if safe > 0:
        return
    if symbol == "l":
        cause = "the failure set covers the whole grid"
    else:
        finer = [2 * n - 1 for n in values.shape]
        cause = (f"no state can avoid the failure set, or the grid is too coarse: l >= 0 at {admissible:,} nodes, "
                 f"and a coarse grid's numerical dissipation erodes the safe set; solve again on a finer grid "
                 f"(e.g. [value_grid] shape = {finer}) before concluding that none is safe")
    raise EmptySafeSetError(f"scenario '{scenario_name}': the safe set is empty ({symbol} >= 0 at 0 of "
                      f"{values.size:,} grid nodes, safe fraction 0.0%): {cause}")


def software_versions() -> dict[str, str]:
    """Versions of the packages that determine the computed value."""
    versions = {"python": platform.python_version()}
    for name in ("svmpc", "numpy", "jax", "jaxlib", "hj-reachability"):
        try:
            versions[name] = package_metadata.version(name)
        except package_metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def solve_grid_value(
    system: ControlAffineSystem,
    spec: GridSpec,
    failure_margin: np.ndarray,
    grid: ValueGridConfig,
    scenario_record: dict[str, Any],
    safety_hash: str,
    progress: bool = True,
    allow_unconverged: bool = False,
    report_to: Callable[["ConvergenceReport"], None] | None = None,
    disturbance: "RateDisturbance | None" = None,
    sharding: "GridSharding | None" = None,
) -> GridValueFunction:
    """The converged avoid solve on ``spec`` for the margin l at its nodes, with the artifact's metadata.

    With a ``disturbance`` the solve is the robust avoid game (the disturbance minimises V); with a
    ``sharding`` it runs on that device mesh.

    Raises ConvergenceError when the residual is still above tolerance at the time cap, unless
    ``allow_unconverged`` (then the metadata says converged=False).
    """
    from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid

    settings = ConvergenceSettings(grid.accuracy, grid.tolerance, grid.max_time, grid.check_interval)
    name = scenario_record.get("name", "?")
    check_safe_set(name, "l", np.asarray(failure_margin))  # V <= l: no state with l >= 0, no safe set
    values, report = solve_converged_avoid(system, spec, np.asarray(failure_margin, dtype=np.float32), settings,
                                           progress=progress, disturbance=disturbance, sharding=sharding)
    check_safe_set(name, "V", values, int(np.count_nonzero(np.asarray(failure_margin) >= 0.0)))
    if report_to is not None:
        report_to(report)
    if not report.converged and not allow_unconverged:
        raise ConvergenceError(
            f"safety value did NOT converge: residual {report.residual:.2e} > tolerance {report.tolerance:.0e} "
            f"after {report.simulated_time:.2f} s simulated; raise value_grid.max_time or the tolerance in the "
            f"scenario (or pass --allow-unconverged)"
        )
    metadata = {
        "system": describe_system(system),
        "scenario": scenario_record,
        "safety_hash": safety_hash,
        "solver": {"package": "hj_reachability", "kernel": report.kernel,
                   "accuracy": settings.accuracy, "tolerance": settings.tolerance,
                   "max_time": settings.max_time, "check_interval": settings.check_interval,
                   "value_postprocessor": "min(V, l)", "saturated_axes": "saturated in the Hamiltonian",
                   "disturbance": None if disturbance is None else disturbance.describe(system.state_names),
                   **({} if sharding is None else {"devices": sharding.devices})},
        "convergence": report.to_dict(),
        "software": software_versions(),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return GridValueFunction(values, spec, system, metadata)


def load_value(path: str | Path, scenario: Scenario, require_converged: bool = True) -> GridValueFunction:
    """Load a value artifact for ``scenario``: refuse one made for another scenario or one that did not converge."""
    vf = read_value_function(path, scenario.system)
    check_value_for(vf, str(path), scenario.safety_hash(), scenario_grid_spec(scenario),
                    "svmpc value --scenario FILE --out PATH", require_converged)
    return vf


def cached_value_path(scenario: Scenario, cache_dir: Path = DEFAULT_CACHE_DIR) -> Path:
    """Where the cached value of a scenario lives (named by its safety hash)."""
    safe_name = "".join(c if c.isalnum() or c in "-_" else "-" for c in scenario.system.name)
    return Path(cache_dir) / f"{safe_name}-{scenario.safety_hash()[:16]}.npz"


def resolve_value(
    scenario: Scenario,
    value_path: Path | None = None,
    cache_dir: Path = DEFAULT_CACHE_DIR,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> tuple[GridValueFunction, Path]:
    """The value a command uses, and its file: ``value_path`` if given, else the cache (computed if missing)."""
    return load_or_compute(
        value_path, cached_value_path(scenario, cache_dir), lambda path: load_value(path, scenario),
        lambda: compute_value(scenario, progress=progress, report_to=lambda r: log(f"value function: {r.summary()}"),
                              devices=devices_here(scenario, log)),
        scenario.value_grid.shape, log)


def devices_here(scenario: Scenario, log: Callable[[str], None] = print) -> int:
    """The scenario's ``[value] devices`` where JAX sees that many, else 1 (said in ``log``).

    Only ``svmpc value`` can ask XLA for CPU devices before JAX starts; a run or a study that has to
    compute a missing value solves it on the devices there are (the same value to round-off).
    """
    wanted = scenario.value_solve.devices
    if wanted == 1:
        return 1
    import jax

    seen = len(jax.devices())
    if seen >= wanted:
        return wanted
    log(f"value function: [value] devices = {wanted}, but JAX sees {seen} device(s) here: solving on one "
        f"(`svmpc value --scenario F` shards it; docs/scale.md)")
    return 1
