"""Does the grid resolve the zero level?  The value solved again on a grid of half the nodes, compared.

A first-order grid solve erodes {V >= 0} by numerical dissipation, by an amount that shrinks with
the node spacing; a grid that is too coarse can empty the safe set of a system that has one (an
inverted pendulum at 181x121).  Converged in time (the residual test) is not converged in space.
:func:`compare_resolutions` solves the same scenario on the grid with every other node of each
axis (the coarse nodes are fine nodes: a non-periodic axis of n nodes keeps (n + 1) // 2, a
periodic one n // 2) and compares the two values at the coarse nodes:

- the safe fraction of each, and the nodes whose sign differs (either way);
- the *change*, the differing nodes over the fine grid's safe nodes.  If the error of a first-order
  scheme halves with the spacing, the fine grid's own error is about this change (Richardson), so a
  small change says the zero level is resolved; a large one says refine.
- nodes safe on the coarse grid but not on the fine one are reported apart: dissipation only
  shrinks the safe set, so such nodes mean the coarse grid was optimistic there (interpolation
  across a thin shape or a corner), not merely conservative.

This is evidence under refinement, not a proof: two grids can agree and both be wrong.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from svmpc.errors import ConfigError, EmptySafeSetError

if TYPE_CHECKING:
    from svmpc.safety.grid_value_function import GridValueFunction
    from svmpc.scenarios.scenario import Scenario

DEFAULT_RESOLUTION_TOLERANCE = 0.05  # the change (differing nodes / fine safe nodes) called resolved
MIN_COARSE_NODES = 4  # the smallest axis a value grid takes (there, coarse nodes need not be fine ones)


def coarser_shape(shape: tuple[int, ...], periodic: tuple[bool, ...]) -> tuple[int, ...]:
    """Every other node of each axis: (n + 1) // 2 on a non-periodic axis, n // 2 on a periodic one."""
    return tuple(max(MIN_COARSE_NODES, n // 2 if per else (n + 1) // 2) for n, per in zip(shape, periodic))


def finer_shape(shape: tuple[int, ...], periodic: tuple[bool, ...]) -> tuple[int, ...]:
    """Twice the nodes of each axis, keeping every node (2n - 1 non-periodic, 2n periodic)."""
    return tuple(2 * n if per else 2 * n - 1 for n, per in zip(shape, periodic))


@dataclass(frozen=True)
class ResolutionReport:
    """The value on the scenario's grid against the value on the grid of half its nodes."""

    fine_shape: tuple[int, ...]
    coarse_shape: tuple[int, ...]
    compared_nodes: int  # the coarse grid's nodes
    fine_safe: int  # compared nodes with V_fine >= 0
    coarse_safe: int  # compared nodes with V_coarse >= 0
    gained: int  # safe on the fine grid, not on the coarse one (the coarse grid's dissipation)
    optimistic: int  # safe on the coarse grid, not on the fine one
    max_difference: float  # max |V_fine - V_coarse| over the compared nodes
    tolerance: float
    suggested_shape: tuple[int, ...]

    @property
    def change(self) -> float:
        """Differing nodes over the fine grid's safe nodes (inf when the fine safe set is empty)."""
        return (self.gained + self.optimistic) / self.fine_safe if self.fine_safe else float("inf")

    @property
    def resolved(self) -> bool:
        """The change is within the tolerance."""
        return self.change <= self.tolerance

    def summary(self) -> str:
        """One line: both safe fractions, the change, and the verdict with a finer grid where needed."""
        n = self.compared_nodes
        head = (f"resolution check: at the {n:,} nodes of the grid {list(self.coarse_shape)}, safe fraction "
                f"{self.coarse_safe / n:.1%} there against {self.fine_safe / n:.1%} on {list(self.fine_shape)}; "
                f"{self.gained:,} nodes gained and {self.optimistic:,} lost with the finer grid, a change of "
                f"{self.change:.1%} of its safe set (max |dV| {self.max_difference:.3g})")
        if self.resolved:
            return f"{head}: the zero level is resolved within {self.tolerance:.0%}"
        return (f"{head}: NOT resolved within {self.tolerance:.0%}; the grid is too coarse for this value: "
                f"solve on a finer grid (e.g. [value_grid] shape = {list(self.suggested_shape)}) and check again")

    def to_dict(self) -> dict:
        """The report for results files (JSON types only)."""
        record = dataclasses.asdict(self)
        record.update(change=self.change, resolved=self.resolved)
        record["fine_shape"], record["coarse_shape"] = list(self.fine_shape), list(self.coarse_shape)
        record["suggested_shape"] = list(self.suggested_shape)
        return record


def with_grid_shape(scenario: "Scenario", shape: tuple[int, ...]) -> "Scenario":
    """The scenario with its value grid's node counts replaced (bounds, accuracy and tolerance kept)."""
    return dataclasses.replace(scenario, value_grid=dataclasses.replace(scenario.value_grid, shape=tuple(shape)))


def compare_values(fine: "GridValueFunction", coarse: "GridValueFunction",
                   tolerance: float = DEFAULT_RESOLUTION_TOLERANCE) -> ResolutionReport:
    """Compare two values of one scenario at the nodes of the coarser grid."""
    if not 0.0 < tolerance < 1.0:
        raise ConfigError(f"resolution tolerance {tolerance} must lie in (0, 1)")
    nodes = coarse.spec.node_states().reshape(-1, coarse.spec.ndim)
    v_fine = np.asarray(fine.values_at(nodes, extrapolate=True), dtype=float).ravel()
    v_coarse = np.asarray(coarse.values, dtype=float).ravel()
    safe_fine, safe_coarse = v_fine >= 0.0, v_coarse >= 0.0
    periodic = tuple(fine.spec.periodic)
    return ResolutionReport(
        fine_shape=tuple(fine.spec.shape), coarse_shape=tuple(coarse.spec.shape), compared_nodes=int(nodes.shape[0]),
        fine_safe=int(safe_fine.sum()), coarse_safe=int(safe_coarse.sum()),
        gained=int((safe_fine & ~safe_coarse).sum()), optimistic=int((safe_coarse & ~safe_fine).sum()),
        max_difference=float(np.max(np.abs(v_fine - v_coarse))), tolerance=float(tolerance),
        suggested_shape=finer_shape(tuple(fine.spec.shape), periodic))


def compare_resolutions(scenario: "Scenario", fine: "GridValueFunction",
                        tolerance: float = DEFAULT_RESOLUTION_TOLERANCE, progress: bool = True) -> ResolutionReport:
    """Solve ``scenario`` again on the grid of half its nodes and compare with its value ``fine``.

    A coarse grid whose safe set comes out empty counts as nothing safe there (every fine safe node
    is then gained), not as an error: it is what the check exists to show.
    """
    from svmpc.safety.scenario_value import compute_value

    periodic = tuple(a.periodic for a in scenario.system.state_axes)
    coarse_scenario = with_grid_shape(scenario, coarser_shape(tuple(scenario.value_grid.shape), periodic))
    try:
        # one device: the coarse grid has 2^-d of the nodes, and its leading axis need not divide
        coarse = compute_value(coarse_scenario, progress=progress, allow_unconverged=True, devices=1)
    except EmptySafeSetError:
        from svmpc.safety.grid_value_function import GridValueFunction
        from svmpc.safety.scenario_value import scenario_grid_spec

        spec = scenario_grid_spec(coarse_scenario)
        coarse = GridValueFunction(np.full(spec.shape, -1.0, dtype=np.float32), spec, scenario.system, {})
    return compare_values(fine, coarse, tolerance)
