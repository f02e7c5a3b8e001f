"""The arm study's figure: end-effector paths among the obstacles, and the closest distances over time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from svmpc.plots.arm_sphere_figures import draw_obstacle
from svmpc.plots.figure_files import plt, save_figure_atomic

if TYPE_CHECKING:
    from svmpc.studies.arm_study import StudyResult

_COLOURS = {"baseline": "tab:red", "sv-mpc-braking": "tab:blue", "sv-mpc-learned": "tab:purple"}


def plot_ee_trajectories(result: "StudyResult", path: Path, highlight: int = 0) -> None:
    """End-effector paths (all trials faint, trial ``highlight`` bold) among the obstacles, and each trial's
    closest sphere-obstacle distance over time."""
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    near = fig.add_subplot(1, 2, 2)
    points = np.concatenate([np.array(r.ee_path) for rs in result.trials.values() for r in rs])
    low, high = points.min(axis=0) - 0.15, points.max(axis=0) + 0.15  # equal scale on the three axes
    half = float(np.max(high - low)) / 2.0
    middle = (low + high) / 2.0
    for shape in result.scenario.obstacles:
        draw_obstacle(ax, shape, middle, half, colour="grey", alpha=0.25)
    dt = result.scenario.task.time_step
    for method, trials in result.trials.items():
        colour = _COLOURS.get(method, "tab:green")
        for r in trials:
            p = np.array(r.ee_path)
            bold = r.trial == highlight
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, alpha=1.0 if bold else 0.2,
                    linewidth=2.0 if bold else 0.8, label=method if bold else None)
            if r.closest_distances:
                d = np.array(r.closest_distances)
                near.plot(dt * np.arange(1, len(d) + 1), d, color=colour, alpha=1.0 if bold else 0.2,
                          linewidth=2.0 if bold else 0.8, label=method if bold else None)
            if bold:
                ax.scatter(*p[0], color=colour, marker="o")
    goal = result.scenario.task.goal
    ax.scatter(*goal, color="green", marker="*", s=150, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{result.scenario.name}: end-effector paths")
    ax.set_xlim(middle[0] - half, middle[0] + half)
    ax.set_ylim(middle[1] - half, middle[1] + half)
    ax.set_zlim(max(middle[2] - half, -0.05), middle[2] + half)
    ax.set_box_aspect((1.0, 1.0, (middle[2] + half - max(middle[2] - half, -0.05)) / (2 * half)))
    ax.legend(loc="upper left")
    near.axhline(0.0, color="black", linewidth=0.8)
    near.set_xlabel("time (s)")
    near.set_ylabel("closest sphere-obstacle distance (m)")
    near.set_title("Closest approach per control step (< 0: collision)")
    near.legend(loc="upper right")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=120)


def write_figures(result: "StudyResult", out: Path) -> list[Path]:
    """The arm study's figure in ``out``: ``ee_trajectories.png`` (paths and closest distances)."""
    path = Path(out) / "ee_trajectories.png"
    plot_ee_trajectories(result, path)
    return [path]
