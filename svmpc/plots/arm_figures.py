"""The arm study's figure: end-effector paths among the obstacles, and the closest distances over time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from svmpc.plots.figure_files import save_figure_atomic  # noqa: E402

if TYPE_CHECKING:
    from svmpc.studies.arm_study import StudyResult

_COLOURS = {"baseline": "tab:red", "sv-mpc-braking": "tab:blue", "sv-mpc-learned": "tab:purple"}


def _orthonormal(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def draw_obstacle(ax: Any, shape: dict, extent: float = 1.0, center: Any = (0.0, 0.0, 0.0)) -> None:
    """Draw one obstacle (a ``describe()`` dict of svmpc.geometry.solid_shapes) on a 3-D axis (a plane as a
    square of half-side ``extent`` around the point of the plane nearest ``center``)."""
    kind = shape["type"]
    style = dict(color="grey", alpha=0.25, linewidth=0)
    if kind == "sphere":
        u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        c, r = np.array(shape["center"]), shape["radius"]
        ax.plot_surface(c[0] + r * np.cos(u) * np.sin(w), c[1] + r * np.sin(u) * np.sin(w), c[2] + r * np.cos(w), **style)
    elif kind in ("cylinder", "capsule"):
        if kind == "cylinder":
            axis, c = np.array(shape["axis"]), np.array(shape["center"])
            a, b = c - shape["half_length"] * axis, c + shape["half_length"] * axis
        else:
            a, b = np.array(shape["start"]), np.array(shape["end"])
            axis = (b - a) / max(np.linalg.norm(b - a), 1e-12)
        e1, e2 = _orthonormal(axis)
        theta, t = np.meshgrid(np.linspace(0, 2 * np.pi, 32), np.linspace(0.0, 1.0, 2))
        r = shape["radius"]
        pts = a[:, None, None] + (b - a)[:, None, None] * t + r * (e1[:, None, None] * np.cos(theta)
                                                                  + e2[:, None, None] * np.sin(theta))
        ax.plot_surface(pts[0], pts[1], pts[2], **style)
    elif kind == "box":
        c, h, rot = np.array(shape["center"]), np.array(shape["half_extents"]), np.array(shape["rotation"])
        for axis in range(3):
            for sign in (-1.0, 1.0):
                i, j = [k for k in range(3) if k != axis]
                s, t = np.meshgrid(np.linspace(-1, 1, 2), np.linspace(-1, 1, 2))
                local = np.zeros((3,) + s.shape)
                local[axis], local[i], local[j] = sign * h[axis], s * h[i], t * h[j]
                world = c[:, None, None] + np.einsum("ab,bij->aij", rot, local)
                ax.plot_surface(world[0], world[1], world[2], **style)
    elif kind == "plane":
        n, offset = np.array(shape["normal"]), shape["offset"]
        e1, e2 = _orthonormal(n)
        s, t = np.meshgrid(np.linspace(-extent, extent, 2), np.linspace(-extent, extent, 2))
        c = np.asarray(center, dtype=float)
        foot = c - (n @ c - offset) * n
        world = foot[:, None, None] + e1[:, None, None] * s + e2[:, None, None] * t
        ax.plot_surface(world[0], world[1], world[2], color="tan", alpha=0.2, linewidth=0)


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
        draw_obstacle(ax, shape.describe(), extent=half, center=middle)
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
