"""Figures of any scenario: the map, a 2-D slice of the V_s zero level set, and rollouts."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.patches import Polygon, Rectangle

from svmpc.plots.figure_files import plt, save_figure_atomic
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.scenarios.scenario import Scenario

SVMPC_COLORS = ("#9ecae1", "#3182bd", "#08519c", "#08306b")
BASELINE_COLORS = ("#fdae6b", "#e6550d", "#a63603", "#7f2704")


def method_color(key: str, horizons: Sequence[int]) -> str:
    """Blues for SV-MPC, oranges for the baseline, darker for longer horizons."""
    kind, horizon = key.rsplit("-", 1)
    palette = SVMPC_COLORS if kind == "svmpc" else BASELINE_COLORS
    order = sorted(horizons).index(int(horizon)) if int(horizon) in horizons else 0
    return palette[min(order, len(palette) - 1)]


def view_box(scenario: Scenario) -> tuple[float, float, float, float]:
    """The plotted region: the arena (or the value grid's position extent) plus a margin."""
    arena = scenario.arena
    if arena is not None:
        x0, x1, y0, y1 = arena.x_min, arena.x_max, arena.y_min, arena.y_max
    else:
        lower, upper = scenario.grid_bounds()
        a0, a1 = scenario.system.position_axes
        x0, x1, y0, y1 = lower[a0], upper[a0], lower[a1], upper[a1]
    pad = 0.03 * max(x1 - x0, y1 - y0)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def draw_scene(ax, scenario: Scenario) -> None:
    """Arena walls, obstacles of every kind, goal and landmarks (with a [mover]: the agent's frame, the disc
    the agent, no goal, since the goal moves in that frame)."""
    x0, x1, y0, y1 = view_box(scenario)
    arena = scenario.arena
    if arena is not None:
        ax.add_patch(Rectangle((arena.x_min, arena.y_min), arena.x_max - arena.x_min, arena.y_max - arena.y_min,
                               fill=False, lw=2.0, color="black"))
    planar = scenario.planar_geometry
    for shape in (planar.obstacles if planar is not None else ()):
        outline = shape.boundary_polyline(96)
        if outline is None:  # a half-plane: shade it over the view
            xs, ys = np.meshgrid(np.linspace(x0, x1, 200), np.linspace(y0, y1, 200))
            inside = shape.clearance(np.stack([xs, ys], axis=-1)) < 0
            ax.contourf(xs, ys, inside.astype(float), levels=[0.5, 1.5], colors=["0.45"], alpha=0.8)
        else:
            ax.add_patch(Polygon(outline, closed=True, color="0.45", alpha=0.8, lw=0))
    for landmark in scenario.landmarks:
        ax.plot(*landmark.position, marker="^", ms=7, color="0.2", zorder=4)
        ax.annotate(landmark.name, landmark.position, textcoords="offset points", xytext=(4, 4), fontsize=7)
    if scenario.mover is None:
        ax.plot(*scenario.task.goal, marker="*", ms=16, color="gold", mec="black", zorder=5, label="goal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    names = scenario.system.state_names
    a0, a1 = scenario.system.position_axes
    frame = "" if scenario.mover is None else " relative to the agent (the disc)"
    ax.set_xlabel(names[a0] + frame)
    ax.set_ylabel(names[a1] + frame)


def draw_zero_level_set(ax, scenario: Scenario, vf: GridValueFunction, slice_state: np.ndarray,
                        resolution: int = 200) -> None:
    """Contour V_s = 0 over the position plane, the other state axes fixed at ``slice_state``."""
    x0, x1, y0, y1 = view_box(scenario)
    lower, upper = np.asarray(vf.spec.lower), np.asarray(vf.spec.upper)
    a0, a1 = scenario.system.position_axes
    xs = np.linspace(max(x0, lower[a0]), min(x1, upper[a0]), resolution)
    ys = np.linspace(max(y0, lower[a1]), min(y1, upper[a1]), resolution)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    states = np.tile(np.asarray(slice_state, dtype=float), (X.size, 1))
    states[:, a0], states[:, a1] = X.ravel(), Y.ravel()
    values = vf.values_at(states, extrapolate=True).reshape(X.shape)
    ax.contourf(X, Y, values, levels=[-1e9, 0.0], colors=["#fcbba1"], alpha=0.45)
    if values.min() < 0.0 < values.max():
        ax.contour(X, Y, values, levels=[0.0], colors=["#cb181d"], linewidths=1.2, linestyles="--")
    others = [f"{n} = {slice_state[i]:.2f}" for i, n in enumerate(scenario.system.state_names) if i not in (a0, a1)]
    ax.plot([], [], color="#cb181d", ls="--", label="V_s = 0 slice" + (f" ({', '.join(others)})" if others else ""))


def draw_rollout(ax, scenario: Scenario, states: np.ndarray, failed: bool, color: str, label: str | None,
                 lw: float = 1.8, alpha: float = 1.0) -> None:
    a0, a1 = scenario.system.position_axes
    ax.plot(states[:, a0], states[:, a1], color=color, lw=lw, label=label, alpha=alpha)
    ax.plot(states[0, a0], states[0, a1], "o", color=color, ms=4 if lw < 1 else 5, alpha=alpha)
    if failed:
        ax.plot(states[-1, a0], states[-1, a1], "X", color="red", mec="black", ms=9, zorder=6)


def rollouts_figure(
    scenario: Scenario,
    vf: GridValueFunction,
    example: dict[str, tuple[np.ndarray, bool]],
    example_trial: int,
    all_rollouts: dict[str, Sequence[tuple[np.ndarray, bool]]],
    names: dict[str, str],
    horizons: Sequence[int],
    path: Path,
) -> None:
    """Left: one trial, every method, over the V_s = 0 slice at its start. Right: every trial of the methods of
    ``all_rollouts`` (SV-MPC and the baseline at the shortest horizon, or SV-MPC alone)."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(15, 7))
    start = next(iter(example.values()))[0][0] if example else (vf.spec.lower + np.array(vf.spec.upper)) / 2
    draw_scene(left, scenario)
    draw_zero_level_set(left, scenario, vf, np.asarray(start))
    for key, (states, failed) in example.items():
        draw_rollout(left, scenario, states, failed, method_color(key, horizons), names.get(key, key))
    left.set_title(f"{scenario.name}: trial {example_trial}, every method (X = entered the failure set)")
    left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8)
    draw_scene(right, scenario)
    draw_zero_level_set(right, scenario, vf, np.asarray(start))
    for key, rollouts in all_rollouts.items():
        color = method_color(key, horizons)
        failures = sum(failed for _, failed in rollouts)
        for states, failed in rollouts:
            draw_rollout(right, scenario, states, failed, color, None, lw=0.6, alpha=0.5)
        right.plot([], [], color=color, lw=2, label=f"{names.get(key, key)}: {failures} failures")
    shown = " and ".join(names.get(key, key) for key in all_rollouts) or "no method"
    right.set_title(f"Every trial of {shown} (X = entered the failure set)")
    right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8)
    save_figure_atomic(fig, path)


def single_rollout_figure(scenario: Scenario, vf: GridValueFunction, runs: dict, title: str, path: Path) -> None:
    """One start state, SV-MPC and the baseline, over the V_s = 0 slice at the start.

    ``runs`` maps a method key ("svmpc-20") to (states, failed) or to a RolloutResult.
    """
    runs = {key: (run.states, run.failed) if hasattr(run, "states") else run for key, run in runs.items()}
    fig, ax = plt.subplots(figsize=(8, 8))
    draw_scene(ax, scenario)
    start = next(iter(runs.values()))[0][0]
    draw_zero_level_set(ax, scenario, vf, np.asarray(start))
    colors = {"svmpc": SVMPC_COLORS[1], "baseline": BASELINE_COLORS[1]}
    for key, (states, failed) in runs.items():
        draw_rollout(ax, scenario, states, failed, colors.get(key.split("-")[0], "C0"), key)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8)
    save_figure_atomic(fig, path)
