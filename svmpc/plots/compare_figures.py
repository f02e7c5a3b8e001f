"""Figure of ``svmpc compare``: success and cost against the disturbance bound, one line per controller."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from svmpc.plots.figure_files import plt, save_figure_atomic

STYLES = {"sv-mpc": ("#3182bd", "o-"), "sv-mpc-nominal": ("#9ecae1", "o:"), "baseline": ("#e6550d", "^-"), "lr-filter": ("#31a354", "s--"),
          "cbf-filter": ("#756bb1", "D--"), "lr-filter-task": ("#a1d99b", "s:"), "cbf-filter-task": ("#bcbddc", "D:")}


def plot_success_and_cost(left, right, rows: list[dict[str, Any]], axis: str, style: str, color: str,
                          label: str) -> None:
    """One controller's success rate (``left``) and mean cost of its successful trials (``right``) against
    the rows' ``axis``."""
    left.plot([r[axis] for r in rows], [100 * r["success_rate"] for r in rows], style, color=color, label=label)
    costs = [(r[axis], r["mean_cost_successful"]) for r in rows if r["mean_cost_successful"] is not None]
    if costs:
        right.plot(*zip(*costs), style, color=color, label=label)


def compare_figure(results: dict[str, Any], path: Path) -> None:
    """Left: success rate; right: mean cost of successful trials; both against the disturbance bound B."""
    config = results["config"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for key in config["controllers"]:
        rows = sorted((r for r in results["table"] if r["controller"] == key), key=lambda r: r["disturbance_bound"])
        color, style = STYLES.get(key, ("black", "x-"))
        plot_success_and_cost(left, right, rows, "disturbance_bound", style, color, rows[0]["name"])
    left.set_xlabel(f"disturbance bound B (unit: {results.get('unit_text') or '-'})")
    left.set_ylabel("success rate (%)")
    left.set_ylim(-2, 102)
    left.legend(loc="lower left", fontsize=8)
    right.set_xlabel("disturbance bound B")
    right.set_ylabel("mean cost of successful trials (m s)")
    fig.suptitle(f"{results['scenario']['name']}: {config['mode']} disturbance, mismatch K = {config['mismatch']:g}, "
                 f"{config['trials']} trials per bound, seed {config['seed']}", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
