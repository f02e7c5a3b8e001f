"""Figure 1 of the Dubins study: obstacles, goal, the V_s zero level set, example rollouts."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from svmpc.config.dubins_scenario import DubinsScenario  # noqa: E402
from svmpc.plots.figure_files import save_figure_atomic  # noqa: E402
from svmpc.safety.grid_value_function import GridValueFunction  # noqa: E402

METHOD_COLORS = {
    "svmpc-10": "#9ecae1", "svmpc-20": "#3182bd", "svmpc-40": "#08519c",
    "baseline-10": "#fdae6b", "baseline-20": "#e6550d", "baseline-40": "#a63603",
}


def draw_scene(ax, scenario: DubinsScenario) -> None:
    """Walls, obstacles and goal."""
    a = scenario.arena
    ax.add_patch(Rectangle((a.x_min, a.y_min), a.x_max - a.x_min, a.y_max - a.y_min,
                           fill=False, lw=2.0, color="black"))
    for obstacle in scenario.obstacles:
        ax.add_patch(Circle(obstacle.center, obstacle.radius, color="0.45", alpha=0.8, lw=0))
    ax.plot(*scenario.task.goal, marker="*", ms=16, color="gold", mec="black", zorder=5, label="goal")
    pad = 0.3
    ax.set_xlim(a.x_min - pad, a.x_max + pad)
    ax.set_ylim(a.y_min - pad, a.y_max + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def draw_zero_level_set(ax, vf: GridValueFunction, heading: float, speed: float, resolution: int = 220) -> None:
    """Contour V_s = 0 of the slice at one heading and speed (states inside it are safe)."""
    a = vf.spec
    xs = np.linspace(a.lower[0], a.upper[0], resolution)
    ys = np.linspace(a.lower[1], a.upper[1], resolution)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    states = np.stack([X.ravel(), Y.ravel(), np.full(X.size, heading), np.full(X.size, speed)], axis=1)
    values = vf.values_at(states).reshape(X.shape)
    ax.contourf(X, Y, values, levels=[-1e9, 0.0], colors=["#fcbba1"], alpha=0.45)
    ax.contour(X, Y, values, levels=[0.0], colors=["#cb181d"], linewidths=1.2, linestyles="--")
    ax.plot([], [], color="#cb181d", ls="--",
            label=f"V_s = 0 slice: heading {np.degrees(heading):.0f} deg, v = {speed:.2f} m/s")


def draw_rollout(ax, states: np.ndarray, failed: bool, color: str, label: str, lw: float = 1.8) -> None:
    ax.plot(states[:, 0], states[:, 1], color=color, lw=lw, label=label)
    ax.plot(states[0, 0], states[0, 1], "o", color=color, ms=5)
    if failed:
        ax.plot(states[-1, 0], states[-1, 1], "X", color="red", mec="black", ms=10, zorder=6)


def rollouts_figure(
    scenario: DubinsScenario,
    vf: GridValueFunction,
    example: dict[str, tuple[np.ndarray, bool]],
    example_trial: int,
    all_rollouts: dict[str, Sequence[tuple[np.ndarray, bool]]],
    names: dict[str, str],
    path: Path,
) -> None:
    """Left: one trial, every method. Right: every trial of two methods, failures marked."""
    fig, axes = plt.subplots(1, 2, figsize=(15, 7))
    left, right = axes
    heading = float(example[next(iter(example))][0][0, 2]) if example else 0.0
    speed = float(example[next(iter(example))][0][0, 3]) if example else 1.5
    draw_scene(left, scenario)
    draw_zero_level_set(left, vf, heading, speed)
    for key, (states, failed) in example.items():
        draw_rollout(left, states, failed, METHOD_COLORS.get(key, "C0"), names.get(key, key))
    left.set_title(f"Trial {example_trial}: all methods (X = entered the failure set)")
    left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8)

    draw_scene(right, scenario)
    draw_zero_level_set(right, vf, 0.0, scenario.vehicle.max_speed / 2)
    for key, rollouts in all_rollouts.items():
        color = METHOD_COLORS.get(key, "C1")
        failures = 0
        for states, failed in rollouts:
            failures += failed
            right.plot(states[:, 0], states[:, 1], color=color, lw=0.6, alpha=0.5)
            if failed:
                right.plot(states[-1, 0], states[-1, 1], "X", color="red", mec="black", ms=7, zorder=6)
        right.plot([], [], color=color, lw=2, label=f"{names.get(key, key)}: {failures} failures")
    right.set_title("All trials of two methods (X = entered the failure set)")
    right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8)
    save_figure_atomic(fig, path)
