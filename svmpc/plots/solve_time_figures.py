"""Histogram of per-step solve times (one panel per horizon, one series per solver)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from svmpc.plots.figure_files import plt, save_figure_atomic


def step_time_histogram(result: dict[str, Any], path: Path, period_ms: float = 10.0) -> None:
    """``result["horizons"][h][solver]["times_ms"]``: log-spaced histograms, the control period marked.

    Each legend entry gives the solver's median, p99 and share of steps over the period.
    """
    horizons = list(result["horizons"])
    fig, axes = plt.subplots(1, len(horizons), figsize=(5.5 * len(horizons), 3.8), squeeze=False)
    for ax, horizon in zip(axes[0], horizons):
        entry = result["horizons"][horizon]
        everything = np.concatenate([np.asarray(s["times_ms"]) for s in entry.values()])
        bins = np.geomspace(max(everything.min(), 1e-2), everything.max() * 1.01, 50)
        for name, s in entry.items():
            times = np.asarray(s["times_ms"])
            label = (f"{name}: median {np.median(times):.2f}, p99 {np.percentile(times, 99):.1f} ms, "
                     f"{100 * np.mean(times > period_ms):.1f}% > {period_ms:g} ms")
            ax.hist(times, bins=bins, histtype="step", linewidth=1.5, label=label)
        ax.axvline(period_ms, color="k", linestyle="--", linewidth=1)
        ax.set_xscale("log")
        ax.set_xlabel("solve time per MPC step (ms)")
        ax.set_ylabel("steps")
        ax.set_title(f"h = {horizon}, {entry[next(iter(entry))]['steps']} steps per solver")
        ax.legend(fontsize=7, loc="upper right")
    save_figure_atomic(fig, Path(path))
