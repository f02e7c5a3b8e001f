"""Figure of ``svmpc sweep``: success and cost against the swept parameter with the most values."""

from __future__ import annotations

from pathlib import Path
from typing import Any


from svmpc.plots.compare_figures import STYLES, plot_success_and_cost
from svmpc.plots.figure_files import plt, save_figure_atomic

AXIS_LABELS = {"horizon": "planning horizon (steps)", "disturbance": "disturbance bound B",
               "mismatch": "model mismatch K", "margin": "SV-MPC's value margin m"}
PARAMETERS = ("horizon", "disturbance", "mismatch", "margin")


def sweep_axis(grid: dict[str, list]) -> str:
    """The x axis: the parameter with the most values (disturbance first on a tie)."""
    return max(("disturbance", "horizon", "mismatch", "margin"), key=lambda name: len(grid.get(name, [None])))


def _text(value: Any) -> str:
    return "scenario's" if value is None else f"{value:g}"


def sweep_figure(results: dict[str, Any], path: Path) -> None:
    """Left: success rate; right: mean cost of successful trials; one line per controller and other cell."""
    grid, config = results["grid"], results["config"]
    axis = sweep_axis(grid)
    others = [name for name in PARAMETERS if name != axis and len(grid.get(name, [None])) > 1]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    series: dict[tuple, list[dict[str, Any]]] = {}
    for row in results["table"]:
        series.setdefault((row["controller"], *(row[name] for name in others)), []).append(row)
    dashes = ["-", "--", ":", "-."]
    variants = sorted({key[1:] for key in series}, key=str)  # one dash style per combination of the other parameters
    for key, rows in sorted(series.items(), key=lambda item: str(item[0])):
        color, marker_style = STYLES.get(key[0], ("black", "x-"))
        style = marker_style[0] + dashes[variants.index(key[1:]) % len(dashes)]
        label = rows[0]["name"] + "".join(f", {name} {value:g}" for name, value in zip(others, key[1:])
                                          if value is not None)
        if rows[0][axis] is None:  # the baseline has no margin: one value, drawn across the margins
            rows = [{**rows[0], axis: x} for x in grid[axis]]
        rows.sort(key=lambda r: r[axis])
        plot_success_and_cost(left, right, rows, axis, style, color, label)
    for panel in (left, right):
        panel.set_xlabel(AXIS_LABELS[axis])
    left.set_ylabel("success rate (%)")
    left.set_ylim(-2, 102)
    left.legend(loc="lower left", fontsize=7)
    right.set_ylabel("mean cost of successful trials (m s)")
    fixed = [f"{name} {_text(grid[name][0])}" for name in PARAMETERS if name != axis and len(grid.get(name, [None])) == 1]
    fig.suptitle(f"{results['scenario']['name']}: sweep over {axis}" + (f" ({', '.join(fixed)})" if fixed else "")
                 + f", {config['mode']} disturbance, {config['trials']} trials per cell, seed {config['seed']}",
                 fontsize=10)
    fig.tight_layout()
    save_figure_atomic(fig, path)
