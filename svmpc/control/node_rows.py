"""The inequality rows of one shooting node of a scenario's MPC, and their bounds.

Rows g in [g_lb, g_ub], each multiplied by its scale
(:mod:`svmpc.control.constraint_scaling`), in this order:
controls (m) | saturated axes (one per axis) | arena walls (2, linear in the position) |
obstacles (one per shape: exact signed distance) | user failure function (1) | value (1);
each family present or not depending on the node (see :mod:`svmpc.control.problem_builder`).
SV-MPC's terminal node has both the failure rows and the value row: the true V_s is <= l
everywhere, so demanding l(x_h) >= level beside V_s(x_h) >= level is sound, and it keeps an
interpolated V that reads above l (near corners and thin shapes) from passing a plan
(:func:`terminal_level_bounds`).
The Python node model (:mod:`svmpc.control.system_action_model`) and the compiled one
(:mod:`svmpc.control.native_action_model`) share this layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.problem_builder import TerminalValueRow


@dataclass(frozen=True)
class NodeRows:
    """Which rows a node has, where each family starts (-1: absent), and their scaled bounds."""

    names: tuple[str, ...]
    scales: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    control_rows: bool
    saturated: tuple[Any, ...]
    saturation_row: int
    wall_row: int
    obstacles: tuple[Any, ...]
    obstacle_row: int
    failure_function: Any
    function_row: int
    value_row: int
    path_margin: float = 0.0  # the failure rows' level: l(x) >= path_margin


def terminal_level_bounds(rows: NodeRows, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Scaled (lower, upper) bounds of ``rows`` demanding V_s >= level and min over l >= level.

    The failure rows (walls, obstacles, the user's function) keep their path margin where that is
    higher than ``level``; the value row takes ``level``.
    """
    lower, upper = rows.lower.copy(), rows.upper.copy()
    if rows.value_row >= 0:
        lower[rows.value_row] = level * rows.scales[rows.value_row]
    shift = max(0.0, float(level) - rows.path_margin)
    if shift > 0.0:
        if rows.wall_row >= 0:
            walls = slice(rows.wall_row, rows.wall_row + 2)
            lower[walls] += shift * rows.scales[walls]
            upper[walls] -= shift * rows.scales[walls]
        obstacles = slice(rows.obstacle_row, rows.obstacle_row + len(rows.obstacles))
        lower[obstacles] += shift * rows.scales[obstacles]
        if rows.function_row >= 0:
            lower[rows.function_row] += shift * rows.scales[rows.function_row]
    return lower, upper


def node_rows(
    system: Any,
    scaling: ConstraintScaling,
    *,
    terminal: bool,
    arena: Any,
    obstacles: tuple,
    failure_function: Any,
    control_rows: bool,
    path_rows: bool,
    saturation_rows: bool,
    value_row: TerminalValueRow | None,
    path_margin: float,
) -> NodeRows:
    """The row layout of one node (see the module docstring for the order)."""
    names: list[str] = []
    scales: list[float] = []
    lower: list[float] = []
    upper: list[float] = []

    def add(name: str, scale: float, lo: float, hi: float) -> None:
        names.append(name)
        scales.append(scale)
        lower.append(lo * scale)
        upper.append(hi * scale)

    with_controls = control_rows and not terminal
    if with_controls:
        for k, name in enumerate(system.control_names):
            add(name, scaling.control, float(system.control_lower[k]), float(system.control_upper[k]))
    saturation_row = len(names)
    saturated = tuple(system.saturated_axes) if saturation_rows else ()
    for axis in saturated:
        add(f"limit_{system.state_names[axis.state_index]}", scaling.speed, axis.lower, axis.upper)
    wall_row = len(names) if (path_rows and arena is not None) else -1
    if wall_row >= 0:
        add("wall_x", scaling.wall, arena.x_min + path_margin, arena.x_max - path_margin)
        add("wall_y", scaling.wall, arena.y_min + path_margin, arena.y_max - path_margin)
    shapes = tuple(obstacles) if path_rows else ()
    obstacle_row = len(names)
    for k, shape in enumerate(shapes):
        add(f"obstacle_{k}:{shape.kind}", scaling.obstacle, path_margin, math.inf)
    function = failure_function if path_rows else None
    function_row = len(names) if function is not None else -1
    if function is not None:
        add("failure_function", scaling.obstacle, path_margin, math.inf)
    value_index = len(names) if value_row is not None else -1
    if value_row is not None:
        add("value", value_row.scale, value_row.margin, math.inf)
    return NodeRows(
        names=tuple(names), scales=np.array(scales, dtype=float), lower=np.array(lower, dtype=float),
        upper=np.array(upper, dtype=float), control_rows=with_controls, saturated=saturated,
        saturation_row=saturation_row, wall_row=wall_row, obstacles=shapes, obstacle_row=obstacle_row,
        failure_function=function, function_row=function_row, value_row=value_index,
        path_margin=float(path_margin),
    )
