"""The tables every scenario file shares: [task], [value_grid], [value], [mpc], [study] and [[landmarks]].

They do not depend on the system: the Dubins study's scenario and any
generic scenario (:mod:`svmpc.scenarios`) parse them with these functions.
``inside`` predicates let the caller refuse goals and landmarks outside its
arena.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from svmpc.config.limits import (DEFAULT_VALUE_MARGIN, MAX_CONVERGENCE_CHECKS, MAX_HORIZON, MAX_TRIALS,
                                 MAX_VALUE_DEVICES, MIN_HORIZON, check_grid_nodes, check_run_length)
from svmpc.config.toml_fields import (
    read_choice,
    read_float,
    read_int,
    read_vector,
    reject_unknown_keys,
)
from svmpc.errors import ConfigError

ACCURACY_CHOICES = ("low", "medium", "high", "very_high")
LANDMARK_NAME_PATTERN = r"[a-z][a-z0-9_]{0,31}"
MIN_GRID_NODES = 4  # per axis: the multilinear interpolant and the upwind scheme need a few nodes

Inside = Callable[[tuple[float, ...]], bool]


@dataclass(frozen=True)
class TaskConfig:
    """Goal (a position in the plane), timing of the reach task, and the goal cost's heading weight.

    ``heading_weight`` > 0 adds the goal cost's heading term (see
    :class:`svmpc.control.task_cost.GoalDistanceCost`): a short-horizon plan on the
    plain distance cannot turn a slow car that faces away from the goal.  The
    paper's cost is 0.
    """

    goal: tuple[float, float]
    duration: float
    time_step: float
    heading_weight: float = 0.0

    @property
    def steps(self) -> int:
        """Number of control steps in the task horizon."""
        return int(round(self.duration / self.time_step))


@dataclass(frozen=True)
class ValueGridConfig:
    """Grid and solver settings of the HJ safety value function (one node count per state axis).

    Only ``shape`` is required: ``ValueGridConfig((31, 31, 24))``.  ``padding`` (m) extends the
    position axes past the arena's walls; the solve stops when max|dV|/dt < ``tolerance``, checked
    every ``check_interval`` s of simulated time, and fails after ``max_time`` s.
    """

    shape: tuple[int, ...]
    padding: float = 0.5
    accuracy: str = "low"
    tolerance: float = 1e-3
    max_time: float = 12.0
    check_interval: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", tuple(self.shape))
        if self.accuracy not in ACCURACY_CHOICES:
            raise ConfigError(f"value grid accuracy: expected one of {', '.join(ACCURACY_CHOICES)}, "
                              f"got {self.accuracy!r}")
        if not all(isinstance(n, int) and not isinstance(n, bool) and n >= MIN_GRID_NODES for n in self.shape):
            raise ConfigError(f"value grid shape: expected integers >= {MIN_GRID_NODES}, got {self.shape!r}")
        for name in ("padding", "tolerance", "max_time", "check_interval"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"value grid {name}: expected a finite number > 0, got {value!r}")
        if self.max_time / self.check_interval > MAX_CONVERGENCE_CHECKS:
            raise ConfigError(f"value grid: max_time / check_interval = {self.max_time / self.check_interval:.3g} "
                              f"convergence checks, more than {MAX_CONVERGENCE_CHECKS:,}: raise check_interval")


@dataclass(frozen=True)
class ValueSolveConfig:
    """How the grid value is solved, not what it is (so not in the safety hash).

    ``devices``: how many JAX devices the solve is sharded over (its leading grid axis split evenly;
    docs/scale.md).  1 is the unsharded solve.
    """

    devices: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.devices, bool) or not isinstance(self.devices, int) or \
                not 1 <= self.devices <= MAX_VALUE_DEVICES:
            raise ConfigError(f"value devices: expected an integer in [1, {MAX_VALUE_DEVICES:,}], got {self.devices!r}")


def parse_value_solve(table: Any, where: str, shape: Sequence[int]) -> ValueSolveConfig:
    """``[value]``: ``devices`` (default 1), which must divide the leading axis of ``shape``."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table, e.g. devices = 2")
    reject_unknown_keys(table, {"devices"}, where)
    devices = read_int(table, "devices", where, minimum=1, default=1)
    if devices > MAX_VALUE_DEVICES:
        raise ConfigError(f"{where}.devices: must be <= {MAX_VALUE_DEVICES:,}, got {devices}")
    first = int(shape[0])
    if first % devices:
        below, above = first - first % devices, first + devices - first % devices
        raise ConfigError(f"{where}.devices: {devices} devices do not divide the leading value_grid axis "
                          f"({first} nodes), which is split evenly: give it {below or devices} or {above} nodes")
    return ValueSolveConfig(devices)


# which implementation runs the MPC's shooting nodes (svmpc.control.node_backend says what each means)
NODE_BACKENDS = ("python", "native", "auto")


LINE_SEARCHES = ("merit", "filter")  # [mpc] line_search, MpcSettings.line_search
# the QP inside CSQP's SQP: svmpc's interior-point method (the planar default) or CSQP's own ADMM
QP_SOLVERS = ("interior-point", "admm")  # [mpc] qp_solver, MpcSettings.qp_solver


@dataclass(frozen=True)
class MpcConfig:
    """Controller settings shared by SV-MPC and the baseline (not part of the safety hash)."""

    max_sqp_iterations: int = 3
    max_qp_iterations: int = 200
    constraint_tolerance: float = 1e-3
    value_margin: float = DEFAULT_VALUE_MARGIN
    path_margin: float = 0.01
    # which implementation runs the shooting nodes: "python", "native" (compiled) or "auto"
    # (svmpc.control.node_backend)
    node_backend: str = "auto"
    # how CSQP accepts an SQP step: "merit" (the default; the filter let the SQP cycle at long
    # horizons, docs/performance.md section 7) or "filter"
    line_search: str = "merit"
    # the QP of each SQP iteration: "interior-point" (the default: its tail is 4x shorter than ADMM's and it
    # rejects no plan more, docs/performance.md, "The QP") or "admm" (CSQP's own)
    qp_solver: str = "interior-point"


@dataclass(frozen=True)
class StudyDefaults:
    """What ``svmpc study`` runs on a scenario unless its options say otherwise (not in the safety hash).

    ``reference_horizon``: the SV-MPC horizon that the cost column compares every method with
    (None: the middle horizon).
    """

    trials: int = 20
    horizons: tuple[int, ...] = (10, 20)
    reference_horizon: int | None = None


def parse_study(table: Any, where: str) -> StudyDefaults:
    """``[study]``: every field optional; the reference horizon must be one of the horizons."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(table, {"trials", "horizons", "reference_horizon"}, where)
    default = StudyDefaults()
    trials = read_int(table, "trials", where, minimum=1, default=default.trials)
    if trials > MAX_TRIALS:
        raise ConfigError(f"{where}.trials: at most {MAX_TRIALS}, got {trials}")
    raw = table.get("horizons", list(default.horizons))
    if (not isinstance(raw, list) or not raw or len(set(raw)) != len(raw)
            or not all(isinstance(h, int) and not isinstance(h, bool) and MIN_HORIZON <= h <= MAX_HORIZON
                       for h in raw)):
        raise ConfigError(f"{where}.horizons: expected distinct integers in [{MIN_HORIZON}, {MAX_HORIZON}], "
                          f"got {raw!r}")
    reference = table.get("reference_horizon")
    if reference is not None and reference not in raw:
        raise ConfigError(f"{where}.reference_horizon: must be one of the horizons {raw}, got {reference!r}")
    return StudyDefaults(trials=trials, horizons=tuple(raw), reference_horizon=reference)


@dataclass(frozen=True)
class Landmark:
    """A named point in the arena that tasks may refer to ("go to the dock").

    Landmarks are labels only: they change no constraint and are not part of
    the safety hash.  A landmark may lie inside an obstacle (a task naming it is
    valid but adversarial; the MPC then gets as close as safety allows).
    """

    name: str
    position: tuple[float, float]


def parse_named_points(raw: Any, where: str, dimension: int, kind: str,
                       problem: Callable[[tuple[float, ...]], str | None] | None = None
                       ) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """``[[<kind>s]]`` of ``name`` + ``position``: unique lower-case names, ``dimension`` finite numbers each.

    ``problem(position)`` returns why a position is refused (one line), or None."""
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: expected an array of tables [[{kind}s]]")
    points: list[tuple[str, tuple[float, ...]]] = []
    for index, table in enumerate(raw):
        here = f"{where}[{index}]"
        if not isinstance(table, Mapping):
            raise ConfigError(f"{here}: expected a table with name and position")
        reject_unknown_keys(table, {"name", "position"}, here)
        name = table.get("name")
        if not isinstance(name, str) or re.fullmatch(LANDMARK_NAME_PATTERN, name) is None:
            raise ConfigError(
                f"{here}.name: expected lower-case letters, digits and '_' (1-32, starting with a letter), "
                f"got {name!r}"
            )
        if any(existing == name for existing, _ in points):
            raise ConfigError(f"{here}.name: duplicate {kind} '{name}'")
        position = read_vector(table, "position", here, dimension)
        why = problem(position) if problem is not None else None
        if why:
            raise ConfigError(f"{here}.position: {position} {why}")
        points.append((name, position))
    return tuple(points)


def parse_landmarks(raw: Any, where: str, inside: Inside | None = None) -> tuple[Landmark, ...]:
    """``[[landmarks]]``: unique lower-case names, positions inside the arena."""
    def problem(position: tuple[float, ...]) -> str | None:
        return "lies outside the arena walls" if inside is not None and not inside(position) else None

    points = parse_named_points(raw, where, 2, "landmark", problem)
    return tuple(Landmark(name=name, position=(position[0], position[1])) for name, position in points)


def parse_mpc(table: Any, where: str) -> MpcConfig:
    """``[mpc]``: every field optional."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(
        table, {"max_sqp_iterations", "max_qp_iterations", "constraint_tolerance", "value_margin",
                "path_margin", "node_backend", "line_search", "qp_solver"}, where,
    )
    default = MpcConfig()
    return MpcConfig(
        max_sqp_iterations=read_int(table, "max_sqp_iterations", where, minimum=1,
                                    default=default.max_sqp_iterations),
        max_qp_iterations=read_int(table, "max_qp_iterations", where, minimum=1,
                                   default=default.max_qp_iterations),
        constraint_tolerance=read_float(table, "constraint_tolerance", where, strictly_positive=True,
                                        default=default.constraint_tolerance),
        value_margin=read_float(table, "value_margin", where, minimum=0.0, default=default.value_margin),
        path_margin=_path_margin(table, where, default.path_margin),
        node_backend=read_node_backend(table, where, default.node_backend),
        line_search=read_choice(table, "line_search", where, LINE_SEARCHES, default.line_search),
        qp_solver=read_choice(table, "qp_solver", where, QP_SOLVERS, default.qp_solver),
    )


def read_node_backend(table: Mapping[str, Any], where: str, default: str = "auto") -> str:
    """``table.node_backend``: one of :data:`NODE_BACKENDS` (a planar or an arm scenario's ``[mpc]``)."""
    return read_choice(table, "node_backend", where, NODE_BACKENDS, default)


def _path_margin(table: Mapping[str, Any], where: str, default: float) -> float:
    margin = read_float(table, "path_margin", where, minimum=0.0, default=default)
    if margin >= 0.5:
        raise ConfigError(f"{where}.path_margin: must be < 0.5 m (it tightens every obstacle), got {margin}")
    return margin


def parse_task(table: Mapping[str, Any], where: str, inside: Inside | None = None) -> TaskConfig:
    """``[task]``: goal, duration, time step (a whole number of steps)."""
    reject_unknown_keys(table, {"goal", "duration", "time_step", "heading_weight"}, where)
    goal = read_vector(table, "goal", where, 2)
    if inside is not None and not inside(goal):
        raise ConfigError(f"{where}.goal: {goal} lies outside the arena walls")
    duration = read_float(table, "duration", where, strictly_positive=True)
    time_step = read_float(table, "time_step", where, strictly_positive=True)
    steps = duration / time_step
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(
            f"{where}: duration ({duration}) must be a whole number of time steps ({time_step})"
        )
    check_run_length(duration, time_step, where)
    heading_weight = read_float(table, "heading_weight", where, minimum=0.0, default=0.0)
    return TaskConfig(goal=(goal[0], goal[1]), duration=duration, time_step=time_step,
                      heading_weight=heading_weight)


_GRID_DEFAULTS = {name: f.default for name, f in ValueGridConfig.__dataclass_fields__.items() if name != "shape"}


def parse_value_grid(table: Mapping[str, Any], where: str, axis_names: Sequence[str]) -> ValueGridConfig:
    """``[value_grid]``: one node count per state axis (named in ``axis_names``); the solver settings default
    to :class:`ValueGridConfig`'s."""
    reject_unknown_keys(
        table, {"shape", "padding", "accuracy", "tolerance", "max_time", "check_interval"}, where
    )
    ndim = len(axis_names)
    raw_shape = table.get("shape")
    if (
        not isinstance(raw_shape, list)
        or len(raw_shape) != ndim
        or not all(isinstance(n, int) and not isinstance(n, bool) for n in raw_shape)
    ):
        raise ConfigError(
            f"{where}.shape: expected {ndim} integers ({', '.join(axis_names)}), got {raw_shape!r}"
        )
    if min(raw_shape) < MIN_GRID_NODES:
        raise ConfigError(f"{where}.shape: every axis needs at least {MIN_GRID_NODES} nodes, got {raw_shape}")
    check_grid_nodes(raw_shape, f"{where}.shape")
    grid = ValueGridConfig(
        shape=tuple(raw_shape),
        padding=read_float(table, "padding", where, strictly_positive=True, default=_GRID_DEFAULTS["padding"]),
        accuracy=read_choice(table, "accuracy", where, ACCURACY_CHOICES, _GRID_DEFAULTS["accuracy"]),
        tolerance=read_float(table, "tolerance", where, strictly_positive=True, default=_GRID_DEFAULTS["tolerance"]),
        max_time=read_float(table, "max_time", where, strictly_positive=True, default=_GRID_DEFAULTS["max_time"]),
        check_interval=read_float(table, "check_interval", where, strictly_positive=True,
                                  default=_GRID_DEFAULTS["check_interval"]),
    )
    if grid.check_interval > grid.max_time:
        raise ConfigError(f"{where}: check_interval must not exceed max_time")
    return grid


def parse_disturbance(table: Any, where: str, axis_names: Sequence[str]) -> dict[str, float]:
    """``[disturbance]``: {state axis name: bound b >= 0} on that axis's rate, |d| <= b.

    An empty table (or every bound 0) means no disturbance.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table of state axis = bound, e.g. v = 0.3")
    reject_unknown_keys(table, set(axis_names), where)
    return {name: read_float(table, name, where, minimum=0.0) for name in axis_names if name in table}
