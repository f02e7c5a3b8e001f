"""Figure 2 of the paper: 3D end-effector paths of each method around the cylinder."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from svmpc.plots.figure_files import save_figure_atomic  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from svmpc.studies.kuka_study import StudyResult

_COLOURS = {"baseline": "tab:red", "sv-mpc-braking": "tab:blue", "sv-mpc-learned": "tab:purple"}


def plot_ee_trajectories(result: "StudyResult", path: Path, highlight: int = 0) -> None:
    """All trials faint, trial ``highlight`` bold, the cylinder and the goal."""
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    cyl = result.scenario.cylinder
    theta, z = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(cyl.z_min, cyl.z_max, 2))
    ax.plot_surface(
        cyl.center[0] + cyl.radius * np.cos(theta), cyl.center[1] + cyl.radius * np.sin(theta), z,
        color="grey", alpha=0.3, linewidth=0,
    )
    for method, trials in result.trials.items():
        colour = _COLOURS.get(method, "tab:blue")
        for r in trials:
            p = np.array(r.ee_path)
            bold = r.trial == highlight
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, alpha=1.0 if bold else 0.2,
                    linewidth=2.0 if bold else 0.8, label=method if bold else None)
            top.plot(p[:, 0], p[:, 1], color=colour, alpha=1.0 if bold else 0.2, linewidth=2.0 if bold else 0.8)
            if bold:
                ax.scatter(*p[0], color=colour, marker="o")
                top.scatter(p[0, 0], p[0, 1], color=colour, marker="o")
    goal = result.scenario.task.goal
    ax.scatter(*goal, color="green", marker="*", s=150, label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("End-effector paths around the cylinder")
    top.add_patch(plt.Circle(cyl.center, cyl.radius, color="grey", alpha=0.4))
    top.scatter(goal[0], goal[1], color="green", marker="*", s=150)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("Top view (trial %d bold)" % highlight)
    ax.legend(loc="upper left")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=120)
