"""A deterministic certificate of a grid value: an invariant union of grid cells, checked with sound bounds.

The scenario approach (:mod:`svmpc.safety.grid_certificate`) bounds the failure *rate* of sampled
states.  This check makes a statement about every state.  A set S of cells of the value's grid is
certified when, for every cell c in S, for every state x in the closed box of c, under the HJ
safe policy held for one control period T (zero-order hold):

1. **controls**: the policy's control at x lies in a set computed for the whole cell.  V is the
   multilinear interpolant of the node values, so over the closed cell dV/dx_i lies between the
   smallest and largest edge difference along axis i (exact).  The switching function
   (grad V . G(x))_j is bounded by interval arithmetic, with the policy's own float64 round-off
   (:func:`control_options`); where it is surely above the tie band of ``TIE_TOLERANCE``, the
   control is the box's upper bound, surely below it the lower bound; otherwise every control it can
   take (lower bound, the tie's control nearest 0, upper bound) is checked;
2. **flow**: for each such control, held, the flow from the whole cell is enclosed by validated
   interval steps (:mod:`svmpc.systems.flow_enclosure`, ``substeps`` per period, every operation
   rounded outward by 4 ulp);
3. **margin**: l >= 0 over every path box (:mod:`svmpc.geometry.margin_bounds`: l is 1-Lipschitz
   for planar shapes), so the continuous path between the samples is safe;
4. **set**: every cell whose closed box meets the end-of-period box is in S (and the end box is on
   the grid).

Starting from the cells of {V >= delta} (every node >= delta, so V >= delta on the whole cell),
cells that fail are removed until nothing changes: the greatest such S inside the candidate.  By
induction, from every state all of whose cells are in S (its interior, and faces between cells of S:
whichever cell's formula the policy's rounding picks is in S) the safe policy keeps l >= 0 along the
continuous path forever, and every sample stays in S.  Every cell of S has all nodes >= delta; S
contains {V > L} for L = the largest node value of any cell outside S, reported as the certified
level ``delta_det`` (None when S is empty or L is the value's maximum).

What it assumes: the plant is the continuous-time model x' = f(x) + G(x) u (+ d in the file's
bound) with saturated axes, not its RK4 integration; the policy is ``safe_controls`` with its tie
rule; the control period is the scenario's time step.

Why it can come out empty: a union of grid cells can only be invariant if the flow enters it, or
runs along it, across every face of its boundary.  A robot that cannot stop at once (every cell of a
car holds states with v > 0, heading one way) leaves any union of cells through the face ahead of
it whenever one period moves a state less than half a cell along every axis (docs/verification.md
has the argument); the check then reports how close each level came.
"""

from __future__ import annotations

import math
import resource
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from svmpc.errors import ConfigError
from svmpc.progress_report import ProgressReport
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.systems.control_affine import TIE_TOLERANCE

if TYPE_CHECKING:  # the interval code imports jax: loaded when a check runs, not with the CLI
    from svmpc.geometry.margin_bounds import MarginBound
    from svmpc.systems.flow_enclosure import FlowEnclosure

DETERMINISTIC_KEY = "deterministic_certificate"
DEFAULT_SUBSTEPS = 4
CHUNK = 32768  # cells per batch of interval work
_INDEX_SLACK = 1e-9  # in cells: a box end this close to a face counts as touching the next cell
_SHARE_SAMPLES = 200_000
_FLAG_ENCLOSURE, _FLAG_GRID, _FLAG_MARGIN = 1, 2, 4
METHOD = ("deterministic: every cell of {V >= level} with every control the HJ safe policy can pick in it, "
          "the flow over one control period enclosed by validated interval steps, l >= 0 on the path boxes "
          "(1-Lipschitz planar margin), the end box inside the set's cells; failing cells removed to a fixpoint")
ASSUMPTIONS = ("continuous-time model x' = f(x) + G(x) u (+ d within the file's bound), saturated axes as "
               "limits; zero-order hold over the scenario's time step; the policy safe_controls with its tie "
               "rule; round-off covered by outward rounding of 4 ulp per operation")


@dataclass(frozen=True)
class DeterministicCertificate:
    """What the deterministic check certified (``level`` None: no nonempty invariant set covers a level)."""

    level: float | None
    invariant_cells: int
    share_of_safe_set: float  # vol(S) / vol{V >= 0} on the grid
    time_step: float
    substeps: int
    grid_shape: list[int]
    cells: int
    levels_tried: list[dict[str, Any]] = field(default_factory=list)
    checks: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0
    peak_memory_mb: float = 0.0
    method: str = METHOD
    assumptions: str = ASSUMPTIONS
    disturbance: dict[str, float] | None = None
    seed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        """One line: the certified level, or how close the check came."""
        if self.level is not None:
            return (f"deterministic certificate: delta_det = {self.level:g}: every state with V > {self.level:g} lies "
                    f"in an invariant set of {self.invariant_cells:,} cells ({100 * self.share_of_safe_set:.1f}% of "
                    f"{{V >= 0}}) from which the safe policy keeps l >= 0 along the continuous path forever")
        best = max(self.levels_tried, key=lambda row: row["fixpoint_cells"], default=None)
        if best is not None and best["fixpoint_cells"] > 0:
            return (f"deterministic certificate: an invariant set of {best['fixpoint_cells']:,} cells "
                    f"({100 * self.share_of_safe_set:.2f}% of {{V >= 0}}) at level {best['level']:g}, but it "
                    f"contains no level set {{V > L}}: no delta_det")
        checks = self.checks
        return (f"deterministic certificate: none: no nonempty invariant set at any level tried; at the lowest, "
                f"{100 * checks.get('local_pass', 0.0):.1f}% of the cells passed the cell checks and "
                f"{100 * checks.get('first_pass', 0.0):.1f}% the first set check (end box in the set's cells); "
                f"most failing: {checks.get('most_failing', '?')}")


def deterministic_certificate_of(vf: Any) -> DeterministicCertificate | None:
    """The deterministic certificate stored in a value's metadata, or None."""
    data = getattr(vf, "metadata", {}).get(DETERMINISTIC_KEY)
    if not isinstance(data, dict):
        return None
    try:
        return DeterministicCertificate(**data)
    except TypeError:
        return None


@dataclass
class _CellData:
    """Per candidate cell (flat cell ids ``cells``): the local checks' outcome and the successor ranges."""

    cells: np.ndarray  # (K,) flat ids in the cell array
    flags: np.ndarray  # (K,) int8: failed checks (_FLAG_*)
    lo: np.ndarray  # (K, d) int32 first successor cell per axis (periodic: in [0, c))
    hi: np.ndarray  # (K, d) int32 last successor cell per axis (periodic: may pass c, at most lo + c - 1)
    ambiguous: np.ndarray  # (K,) bool: more than one control possible
    end_growth: np.ndarray  # (K, d) float32: end box width / cell width


class GridCells:
    """The cells of a value's grid: their shape, boxes, corner values and the min / max node of each."""

    def __init__(self, vf: GridValueFunction):
        spec = vf.spec
        self.vf = vf
        self.ndim = spec.ndim
        self.nodes = tuple(int(n) for n in spec.shape)
        self.periodic = tuple(bool(p) for p in spec.periodic)
        self.shape = tuple(n if p else n - 1 for n, p in zip(self.nodes, self.periodic))
        self.lower = np.asarray(spec.lower, dtype=float)
        self.spacing = np.asarray(spec.spacings, dtype=float)
        self.count = int(np.prod(self.shape))
        values = np.asarray(vf.values, dtype=float)
        low, high = values, values
        for axis in range(self.ndim):  # min / max over the 2^d corners, one axis at a time
            low = np.minimum(self._lower_nodes(low, axis), self._upper_nodes(low, axis))
            high = np.maximum(self._lower_nodes(high, axis), self._upper_nodes(high, axis))
        self.cell_min, self.cell_max = low, high

    def _lower_nodes(self, array: np.ndarray, axis: int) -> np.ndarray:
        if self.periodic[axis]:
            return array
        return np.take(array, np.arange(self.nodes[axis] - 1), axis=axis)

    def _upper_nodes(self, array: np.ndarray, axis: int) -> np.ndarray:
        n = self.nodes[axis]
        index = (np.arange(n) + 1) % n if self.periodic[axis] else np.arange(1, n)
        return np.take(array, index, axis=axis)

    def boxes(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(multi-index (K, d), lower corners (K, d), upper corners (K, d)) of flat cell ids."""
        index = np.stack(np.unravel_index(cells, self.shape), axis=1)
        lo = self.lower + index * self.spacing
        return index, lo, lo + self.spacing

    def corner_values(self, index: np.ndarray) -> np.ndarray:
        """V at the 2^d corners of each cell (K, 2^d); bit (d - 1 - axis) of the corner number is the axis."""
        d = self.ndim
        values = self.vf.values
        out = np.empty((index.shape[0], 1 << d))
        for corner in range(1 << d):
            node = []
            for axis in range(d):
                step = (corner >> (d - 1 - axis)) & 1
                k = index[:, axis] + step
                node.append(k % self.nodes[axis] if self.periodic[axis] else k)
            out[:, corner] = values[tuple(node)]
        return out

    def gradient_ranges(self, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dV/dx over each closed cell: (lo, hi), each (K, d), from the edge differences."""
        d = self.ndim
        lo = np.empty((corners.shape[0], d))
        hi = np.empty_like(lo)
        for axis in range(d):
            bit = 1 << (d - 1 - axis)
            low_corners = [c for c in range(1 << d) if not c & bit]
            edges = np.stack([corners[:, c | bit] - corners[:, c] for c in low_corners], axis=1) / self.spacing[axis]
            lo[:, axis], hi[:, axis] = edges.min(axis=1), edges.max(axis=1)
        return lo, hi


def check_deterministic_inputs(system: Any, failure: Any, substeps: Any, time_step: float) -> None:
    """ConfigError (one line) for what the deterministic check cannot run on: dynamics or a margin that
    interval arithmetic cannot bound, a bad substep count or control period (before any long work)."""
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or not 1 <= substeps <= 64:
        raise ConfigError(f"--det-substeps must be an integer in [1, 64], got {substeps!r}")
    if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and time_step > 0.0):
        raise ConfigError(f"the deterministic certificate needs a positive control period, got {time_step}")
    from svmpc.geometry.margin_bounds import MarginBound
    from svmpc.systems.flow_enclosure import FlowEnclosure

    FlowEnclosure(system)
    MarginBound(failure, system.state_dim)


def deterministic_certificate(
    vf: GridValueFunction,
    failure: Any,
    time_step: float,
    substeps: int = DEFAULT_SUBSTEPS,
    levels: Sequence[float] = (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5),
    disturbance: Any = None,
    state_names: tuple[str, ...] | None = None,
    log: Callable[[str], None] = print,
    progress: bool = True,
    seed: int = 0,
) -> DeterministicCertificate:
    """The deterministic check of the module docstring at each of ``levels``, and the certified level.

    ``failure``: the scenario's failure margin (planar geometry, jax function or both);
    ``disturbance``: a :class:`~svmpc.systems.rate_disturbance.RateDisturbance` whose whole box the
    enclosure covers (every disturbance, not only the worst case).
    """
    start = time.perf_counter()
    if not isinstance(vf, GridValueFunction):
        raise ConfigError("the deterministic certificate needs a grid value function")
    check_deterministic_inputs(vf.system, failure, substeps, time_step)
    levels = sorted(float(v) for v in levels)
    if not levels or not all(math.isfinite(v) for v in levels):
        raise ConfigError(f"the deterministic certificate needs finite levels, got {levels}")
    from svmpc.geometry.margin_bounds import MarginBound
    from svmpc.systems.flow_enclosure import FlowEnclosure

    system = vf.system
    axes = tuple(disturbance.axes) if disturbance is not None else ()
    bounds = tuple(disturbance.bounds) if disturbance is not None else ()
    flow = FlowEnclosure(system, axes, bounds)
    margin = MarginBound(failure, system.state_dim)
    grid = GridCells(vf)
    candidates = np.flatnonzero(grid.cell_min.reshape(-1) >= levels[0])
    log(f"deterministic check: {candidates.size:,} of {grid.count:,} cells in {{V >= {levels[0]:g}}}, "
        f"one control period of {time_step:g} s in {substeps} validated substeps")
    data = _local_checks(grid, flow, margin, candidates, float(time_step), int(substeps), progress, log)
    rows, checks = _fixpoints(grid, data, levels, log)
    safe_volume = _safe_volume(vf, seed)
    cell_volume = float(np.prod(grid.spacing))
    certified, cells_in_set = None, 0
    for row in rows:
        row["share_of_safe_set"] = row["fixpoint_cells"] * cell_volume / safe_volume if safe_volume else 0.0
        covered = row["covered_level"]
        if row["fixpoint_cells"] and covered is not None and (certified is None or covered < certified):
            certified, cells_in_set = covered, row["fixpoint_cells"]
    if certified is None:
        cells_in_set = max((row["fixpoint_cells"] for row in rows), default=0)
    described = None
    if disturbance is not None:
        names = state_names or tuple(f"x{i}" for i in range(system.state_dim))
        described = disturbance.describe(names)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
    return DeterministicCertificate(
        level=certified, invariant_cells=int(cells_in_set),
        share_of_safe_set=(cells_in_set * cell_volume / safe_volume) if safe_volume else 0.0,
        time_step=float(time_step), substeps=int(substeps), grid_shape=list(grid.nodes), cells=grid.count,
        levels_tried=rows, checks=checks, wall_time_s=time.perf_counter() - start, peak_memory_mb=peak,
        disturbance=described, seed=seed)


# ---------------------------------------------------------------------------------------------- cells
def control_options(system: Any, grad_lo: np.ndarray, grad_hi: np.ndarray, matrix: list[Any],
                    value_size: np.ndarray, inverse_spacing: np.ndarray) -> np.ndarray:
    """Which of (lower bound, tie control, upper bound) the safe policy can pick for each control
    anywhere in each cell: bool (K, m, 3).

    ``grad_lo``/``grad_hi`` (K, n): dV/dx over the closed cell; ``matrix``: G's entries over the cell
    (row-major Intervals); ``value_size`` (K,): the largest |V| at the cell's corners.  The policy
    computes its gradient in float64 (a sum of 2^d corner terms), so a component whose exact range is
    0 comes out as round-off: each component is widened by 1e-13 (inverse spacing x |V| + |dV/dx|),
    far above that round-off and far below the tie band (1e-9 of |grad V| |G_j|).  So a cell where V is
    flat along every axis gets every control (the policy may bang on round-off there), and a cell where
    only the switching function is 0 gets the tie's control alone.
    """
    from svmpc.systems.interval_code import Interval

    n, m = system.state_dim, system.control_dim
    error = 1e-13 * (np.asarray(inverse_spacing)[None, :] * np.asarray(value_size)[:, None]
                     + np.maximum(np.abs(grad_lo), np.abs(grad_hi)))
    g_lo, g_hi = grad_lo - error, grad_hi + error
    gradient = [Interval(g_lo[:, i], g_hi[:, i]) for i in range(n)]
    size_sup = np.sqrt(np.sum(np.maximum(np.abs(g_lo), np.abs(g_hi)) ** 2, axis=1))
    size_inf = np.sqrt(np.sum(np.maximum(0.0, np.maximum(g_lo, -g_hi)) ** 2, axis=1))
    options = np.zeros((grad_lo.shape[0], m, 3), dtype=bool)
    for j in range(m):
        switching = Interval(np.zeros(grad_lo.shape[0]))
        column_sup = np.zeros(grad_lo.shape[0])
        column_inf = np.zeros(grad_lo.shape[0])
        products = np.zeros(grad_lo.shape[0])
        for i in range(n):
            g = matrix[i * m + j]
            switching = switching + gradient[i] * g
            magnitude = np.maximum(np.abs(g.lo), np.abs(g.hi))
            column_sup += magnitude ** 2
            column_inf += np.maximum(0.0, np.maximum(g.lo, -g.hi)) ** 2
            products += magnitude * np.maximum(np.abs(g_lo[:, i]), np.abs(g_hi[:, i]))
        slack = 1e-13 * products  # the policy's own matrix product and its G, in float64
        s_lo, s_hi = switching.lo - slack, switching.hi + slack
        band_inf = TIE_TOLERANCE * size_inf * np.sqrt(column_inf) * (1.0 - 1e-12)
        band_sup = TIE_TOLERANCE * size_sup * np.sqrt(column_sup) * (1.0 + 1e-12)
        options[:, j, 0] = s_lo < -band_inf  # a switching function below minus the tie band
        options[:, j, 1] = np.maximum(0.0, np.maximum(s_lo, -s_hi)) <= band_sup
        options[:, j, 2] = s_hi > band_inf
    return options


def _local_checks(grid: GridCells, flow: FlowEnclosure, margin: MarginBound, candidates: np.ndarray,
                  time_step: float, substeps: int, progress: bool, log: Callable[[str], None]) -> _CellData:
    system = grid.vf.system
    d = grid.ndim
    choices = np.stack([system.control_lower, np.clip(0.0, system.control_lower, system.control_upper),
                        system.control_upper], axis=1)  # (m, 3)
    count = candidates.size
    data = _CellData(candidates, np.zeros(count, np.int8), np.zeros((count, d), np.int32),
                     np.zeros((count, d), np.int32), np.zeros(count, bool), np.zeros((count, d), np.float32))
    with ProgressReport("deterministic check: cells", count, enabled=progress, log=log) as bar:
        for begin in range(0, count, CHUNK):
            chunk = slice(begin, min(begin + CHUNK, count))
            _check_chunk(grid, flow, margin, candidates[chunk], time_step, substeps, choices, data, chunk)
            bar.advance(chunk.stop - chunk.start)
    return data


def _check_chunk(grid: GridCells, flow: FlowEnclosure, margin: MarginBound, cells: np.ndarray, time_step: float,
                 substeps: int, choices: np.ndarray, data: _CellData, chunk: slice) -> None:
    from svmpc.systems.interval_code import Interval

    system = grid.vf.system
    d, m = grid.ndim, system.control_dim
    index, lo, hi = grid.boxes(cells)
    corners = grid.corner_values(index)
    g_lo, g_hi = grid.gradient_ranges(corners)
    matrix = flow.control_matrix([Interval(lo[:, i], hi[:, i]) for i in range(d)])
    options = control_options(system, g_lo, g_hi, matrix, np.max(np.abs(corners), axis=1), 1.0 / grid.spacing)
    k = cells.size
    flags = np.zeros(k, np.int8)
    end_lo = np.full((k, d), np.inf)
    end_hi = np.full((k, d), -np.inf)
    combos = np.zeros(k, np.int32)
    for combo in np.ndindex(*(3,) * m):
        rows = np.flatnonzero(np.all(options[:, np.arange(m), list(combo)], axis=1))
        if not rows.size:
            continue
        combos[rows] += 1
        control = choices[np.arange(m), list(combo)]
        enclosed = flow.enclose(lo[rows], hi[rows], control, control, time_step, substeps)
        flags[rows] |= np.where(enclosed.valid, 0, _FLAG_ENCLOSURE).astype(np.int8)
        worst = np.minimum.reduce([margin.lower(p_lo, p_hi) for p_lo, p_hi in enclosed.path])
        flags[rows] |= np.where(worst >= 0.0, 0, _FLAG_MARGIN).astype(np.int8)
        end_lo[rows] = np.minimum(end_lo[rows], enclosed.end[0])
        end_hi[rows] = np.maximum(end_hi[rows], enclosed.end[1])
    if np.any(combos == 0):  # cannot happen (the options cover the sign of every switching function)
        raise AssertionError("a cell with no possible control")
    s_lo, s_hi, off_grid = _successor_ranges(grid, end_lo, end_hi)
    flags |= np.where(off_grid, _FLAG_GRID, 0).astype(np.int8)
    data.flags[chunk] = flags
    data.lo[chunk], data.hi[chunk] = s_lo, s_hi
    data.ambiguous[chunk] = combos > 1
    data.end_growth[chunk] = (end_hi - end_lo) / grid.spacing


def _successor_ranges(grid: GridCells, end_lo: np.ndarray, end_hi: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells whose closed boxes meet each end box: per axis [lo, hi] (periodic: hi may pass the
    axis's cell count), and whether the box leaves the grid on a non-periodic axis."""
    k, d = end_lo.shape
    lo = np.zeros((k, d), np.int32)
    hi = np.zeros((k, d), np.int32)
    off = np.zeros(k, bool)
    for axis in range(d):
        c = grid.shape[axis]
        a = (end_lo[:, axis] - grid.lower[axis]) / grid.spacing[axis]
        b = (end_hi[:, axis] - grid.lower[axis]) / grid.spacing[axis]
        first = np.ceil(a - _INDEX_SLACK) - 1
        last = np.floor(b + _INDEX_SLACK)
        if grid.periodic[axis]:
            span = last - first + 1
            whole = ~np.isfinite(span) | (span >= c)
            start = np.where(whole, 0, np.mod(np.where(whole, 0, first), c))
            lo[:, axis] = start
            hi[:, axis] = np.where(whole, c - 1, start + np.where(whole, 0, span) - 1)
        else:
            off |= ~np.isfinite(a) | ~np.isfinite(b) | (a < -_INDEX_SLACK) | (b > c + _INDEX_SLACK)
            lo[:, axis] = np.clip(np.nan_to_num(first), 0, c - 1)
            hi[:, axis] = np.clip(np.nan_to_num(last), 0, c - 1)
    return lo, hi, off


# ------------------------------------------------------------------------------------------- fixpoint
def _fixpoints(grid: GridCells, data: _CellData, levels: list[float], log: Callable[[str], None]
               ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The greatest invariant subset of each level's candidate cells, and the first-pass diagnostics."""
    cell_min = grid.cell_min.reshape(-1)[data.cells]
    cell_max_all = grid.cell_max.reshape(-1)
    local = data.flags == 0
    rows: list[dict[str, Any]] = []
    previous: np.ndarray | None = None
    checks: dict[str, Any] = {}
    for level in levels:
        candidate = cell_min >= level
        passing = candidate & local
        first = int(np.count_nonzero(passing)) - int(_leaving(grid, data, passing, np.flatnonzero(passing)).size)
        if previous is not None and not np.any(previous):  # inside the lower level's empty set
            members, sizes = previous, []
        else:  # the greatest invariant set only shrinks as the level rises: start from the last one
            members, sizes = _shrink(grid, data, passing if previous is None else passing & previous)
        covered = None
        if np.any(members):
            outside = np.ones(grid.count, bool)
            outside[data.cells[members]] = False
            # every cell in the set: {V > min V} is (up to the states where V is its minimum)
            covered = float(cell_max_all[outside].max()) if np.any(outside) else float(grid.cell_min.min())
            if covered >= float(cell_max_all.max()):
                covered = None
        total = int(np.count_nonzero(candidate))
        row = {"level": level, "candidate_cells": total, "local_pass": int(np.count_nonzero(passing)),
               "first_pass": first, "fixpoint_cells": int(np.count_nonzero(members)), "rounds": len(sizes),
               "covered_level": covered}
        rows.append(row)
        covered_text = "" if covered is None else f", contains {{V > {covered:.4g}}}"
        how = (f"after {len(sizes)} removal rounds" if previous is None or np.any(previous)
               else "within the lower level's, which is empty")
        log(f"level {level:g}: {total:,} cells; {row['local_pass']:,} pass the cell checks, {first:,} "
            f"also the set check on the first pass; invariant set {how}: {row['fixpoint_cells']:,} cells"
            f"{covered_text}")
        if previous is None:
            checks = _diagnostics(data, candidate, first, grid)
            checks["cells left after each round"] = sizes
        previous = members
    return rows, checks


def _leaving(grid: GridCells, data: _CellData, members: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The ``rows`` (indices into the candidate cells) whose successor cells are not all members."""
    if not rows.size:
        return rows
    inside = np.zeros(grid.count, np.int32)
    inside[data.cells[members]] = 1
    return rows[_box_counts(grid, 1 - inside.reshape(grid.shape), data.lo[rows], data.hi[rows]) > 0]


def _shrink(grid: GridCells, data: _CellData, members: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Remove members whose successor cells are not all members until none is: (members, the member
    count after each round that removed some)."""
    members = members.copy()
    sizes: list[int] = []
    while True:
        leaving = _leaving(grid, data, members, np.flatnonzero(members))
        if not leaving.size:
            return members, sizes
        members[leaving] = False
        sizes.append(int(np.count_nonzero(members)))


def _box_counts(grid: GridCells, indicator: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sum of ``indicator`` (cell array) over each box of cells [lo, hi] (periodic axes wrap)."""
    table = indicator.astype(np.int32)
    for axis in range(grid.ndim):
        if grid.periodic[axis]:
            table = np.concatenate([table, table], axis=axis)
    for axis in range(grid.ndim):
        table = np.cumsum(table, axis=axis, dtype=np.int32)
        table = np.concatenate([np.zeros_like(np.take(table, [0], axis=axis)), table], axis=axis)
    strides = np.array([int(np.prod(table.shape[a + 1:])) for a in range(grid.ndim)], dtype=np.int64)
    flat = table.reshape(-1)
    total = np.zeros(lo.shape[0], np.int64)
    for corner in range(1 << grid.ndim):
        offset = np.zeros(lo.shape[0], np.int64)
        sign = 1
        for axis in range(grid.ndim):
            if (corner >> axis) & 1:
                offset += (hi[:, axis].astype(np.int64) + 1) * strides[axis]
            else:
                offset += lo[:, axis].astype(np.int64) * strides[axis]
                sign = -sign
        total += sign * flat[offset].astype(np.int64)
    return total


def _diagnostics(data: _CellData, candidate: np.ndarray, first: int, grid: GridCells) -> dict[str, Any]:
    """Shares of the lowest level's candidate cells failing each check (a cell may fail several)."""
    total = max(1, int(np.count_nonzero(candidate)))
    flags = data.flags[candidate]
    local = int(np.count_nonzero(flags == 0))
    failing = {
        "enclosure": np.count_nonzero(flags & _FLAG_ENCLOSURE) / total,
        "leaves the grid": np.count_nonzero(flags & _FLAG_GRID) / total,
        "l < 0 on the path": np.count_nonzero(flags & _FLAG_MARGIN) / total,
        "end box outside the set": (local - first) / total,
    }
    own = np.all((data.lo == np.stack(np.unravel_index(data.cells, grid.shape), axis=1))
                 & (data.hi == np.stack(np.unravel_index(data.cells, grid.shape), axis=1)), axis=1)
    growth = data.end_growth[candidate]
    return {
        "local_pass": local / total, "first_pass": first / total,
        **{f"fails: {name}": float(share) for name, share in failing.items()},
        "most_failing": (max(failing, key=failing.get) if any(failing.values())
                         else "none" if np.any(candidate) else "none (no cell in the set)"),
        "ambiguous_controls": float(np.count_nonzero(data.ambiguous[candidate]) / total),
        "end box within its own cell": float(np.count_nonzero(own[candidate]) / total),
        "end box width / cell width (median, per axis)": [float(v) for v in np.median(growth, axis=0)]
        if growth.size else [],
    }


def _safe_volume(vf: GridValueFunction, seed: int) -> float:
    """Monte-Carlo vol{V >= 0} over the grid's box (200,000 uniform states, seeded)."""
    spec = vf.spec
    lower = np.asarray(spec.lower, dtype=float)
    upper = np.asarray(spec.upper, dtype=float)
    x = np.random.default_rng([seed, 7]).uniform(lower, upper, size=(_SHARE_SAMPLES, lower.size))
    share = np.count_nonzero(vf.values_at(x, extrapolate=True) >= 0.0) / _SHARE_SAMPLES
    return float(share * np.prod(upper - lower))
