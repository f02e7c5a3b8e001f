"""Figure of ``svmpc sweep --scenario ARM``: success and solve time against the horizon, one line per method
and margin."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from svmpc.plots.figure_files import plt, save_figure_atomic


def arm_sweep_figure(results: dict[str, Any], path: Path) -> None:
    """Left: success rate; right: median solve time; both against the MPC horizon."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    lines: dict[tuple[str, Any], list[dict[str, Any]]] = {}
    for row in results["table"]:
        lines.setdefault((row["method"], row["margin"]), []).append(row)
    for (method, margin), rows in lines.items():
        rows = sorted(rows, key=lambda r: r["horizon"])
        label = method if margin is None else f"{method}, margin {margin:g}"
        style = "^--" if method == "baseline" else "o-"
        horizons = [r["horizon"] for r in rows]
        left.plot(horizons, [100 * r["success_rate"] for r in rows], style, label=label)
        right.plot(horizons, [r["solve_ms_median"] for r in rows], style, label=label)
    left.set_xlabel("MPC horizon (steps)")
    left.set_ylabel("success rate (%)")
    left.set_ylim(-2, 102)
    left.legend(loc="lower left", fontsize=8)
    right.set_xlabel("MPC horizon (steps)")
    right.set_ylabel("solve time, median (ms)")
    config = results["config"]
    fig.suptitle(f"{results['scenario']['name']}: {config['trials']} trials per cell, {config['steps']} steps, "
                 f"seed {config['seed']}", fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
