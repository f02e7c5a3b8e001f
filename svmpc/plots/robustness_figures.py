"""Figure of the robustness study: success and cost against the disturbance scale, one line per controller."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from svmpc.plots.compare_figures import plot_success_and_cost
from svmpc.plots.figure_files import plt, save_figure_atomic

STYLES = {"svmpc-robust": ("#3182bd", "o-"), "svmpc-nominal": ("#9ecae1", "s--"), "baseline": ("#e6550d", "^-")}


def robustness_figure(results: dict[str, Any], path: Path) -> None:
    """Left: success rate against the scale of the disturbance bound; right: mean cost of successful trials."""
    config = results["config"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for key in STYLES:
        rows = sorted((r for r in results["table"] if r["controller"] == key), key=lambda r: r["scale"])
        if not rows:
            continue
        color, style = STYLES[key]
        plot_success_and_cost(left, right, rows, "scale", style, color, rows[0]["name"])
    bounds = ", ".join(f"{k} {v:g}" for k, v in (results["disturbance_bounds"] or {}).items())
    left.set_xlabel(f"disturbance scale (1 = the robust value's bound: {bounds})")
    left.set_ylabel("success rate (%)")
    left.set_ylim(-2, 102)
    left.axvline(1.0, color="grey", lw=0.8, ls=":")
    left.legend(loc="lower left", fontsize=8)
    right.set_xlabel("disturbance scale")
    right.set_ylabel("mean cost of successful trials (m s)")
    right.axvline(1.0, color="grey", lw=0.8, ls=":")
    fig.suptitle(f"{results['scenario']['name']}: {config['mode']} disturbance, {config['trials']} trials per "
                 f"scale, horizon {config['horizon']}, seed {config['seed']}", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
