"""Figures of the task interface: one task's rollouts, and the adversarial stress suite."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from svmpc.plots.scenario_figures import draw_rollout, draw_scene, draw_zero_level_set, view_box
from svmpc.plots.figure_files import plt, save_figure_atomic
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.scenarios.scenario import Scenario

COLORS = {"svmpc": "#3182bd", "baseline": "#e6550d"}


def _scene_without_default_goal(ax, scenario: Scenario) -> None:
    """Walls and obstacles (the scenario's own goal star is removed: the task sets the goal)."""
    draw_scene(ax, scenario)
    for line in list(ax.lines):
        if line.get_label() == "goal":
            line.remove()


def _draw_targets(ax, targets: Sequence[tuple[float, float]], scenario: Scenario, label: str) -> None:
    """Targets as numbered markers; those outside the view as arrows on its edge."""
    x0, x1, y0, y1 = view_box(scenario)
    inset = 0.02 * (x1 - x0)
    for index, (x, y) in enumerate(targets):
        cx = float(np.clip(x, x0 + inset, x1 - inset))
        cy = float(np.clip(y, y0 + inset, y1 - inset))
        outside = (cx, cy) != (x, y)
        ax.plot(cx, cy, marker=">" if outside else "*", ms=9 if outside else 13, color="gold", mec="black",
                zorder=7, label=label if index == 0 else None)
        if len(targets) <= 12:
            ax.annotate(str(index + 1), (cx, cy), xytext=(4, 4), textcoords="offset points", fontsize=7)


def task_rollout_figure(
    scenario: Scenario,
    vf: GridValueFunction,
    title: str,
    rollouts: dict[str, tuple[np.ndarray, bool]],
    targets: Sequence[tuple[float, float]],
    path: Path,
) -> None:
    """One task, SV-MPC and the baseline from the same start (X = entered the failure set)."""
    fig, ax = plt.subplots(figsize=(8, 8))
    _scene_without_default_goal(ax, scenario)
    first = next(iter(rollouts.values()))[0]
    draw_zero_level_set(ax, scenario, vf, np.asarray(first[0]))
    for name, (states, failed) in rollouts.items():
        color = COLORS["svmpc" if name.startswith("SV") else "baseline"]
        draw_rollout(ax, scenario, states, failed, color, f"{name}{' (failed)' if failed else ''}")
    _draw_targets(ax, targets, scenario, "task targets (> : outside the view)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8)
    save_figure_atomic(fig, path)


def stress_figure(scenario: Scenario, results: dict[str, Any], outcomes: Sequence[Any], path: Path) -> None:
    """Left: failures and rollouts with a fallback per family. Right: one trial both methods ran."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(16, 7))
    rows = results["families"]
    families = list(dict.fromkeys(r["family"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    width = 0.8 / (2 * len(methods))
    x = np.arange(len(families))
    for m_index, method in enumerate(methods):
        color = COLORS["svmpc" if method.startswith("SV") else "baseline"]
        by_family = {r["family"]: r for r in rows if r["method"] == method}
        failures = [by_family[f]["failures"] for f in families]
        fallbacks = [by_family[f]["rollouts_with_fallback"] for f in families]
        base = x - 0.4 + width * (2 * m_index)
        bars = left.bar(base + width / 2, failures, width, color=color, label=f"{method}: failures")
        left.bar(base + 1.5 * width, fallbacks, width, color=color, alpha=0.35, hatch="//",
                 label=f"{method}: rollouts with a fallback step")
        left.bar_label(bars, fontsize=8)
    left.set_xticks(x, [f.replace("_", "\n") for f in families], fontsize=8)
    per_family = rows[0]["rollouts"] if rows else 0
    left.set_ylabel(f"rollouts (about {per_family} per family and method)")
    totals = "\n".join(f"{r['method']}: {r['failures']}/{r['rollouts']} failed "
                       f"({r.get('failures_also_with_nominal_task', '?')} also with the nominal task)"
                       for r in results["table"])
    left.set_title(f"Adversarial tasks, horizon {results['config']['horizon']}:\n{totals}", fontsize=10)
    left.legend(fontsize=8)

    example = _example_trial(outcomes)
    _scene_without_default_goal(right, scenario)
    if example is not None:
        for outcome in example:
            color = COLORS["svmpc" if outcome.method.startswith("svmpc") else "baseline"]
            name = "SV-MPC" if outcome.method.startswith("svmpc") else "Baseline"
            draw_rollout(right, scenario, outcome.states, outcome.failed, color,
                         f"{name}{' (failed)' if outcome.failed else ''}")
        _draw_targets(right, example[0].goals, scenario, "targets the planner set, in order")
        right.set_title(f"Trial {example[0].trial} ({example[0].family}); X = entered the failure set", fontsize=10)
        right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8)
    save_figure_atomic(fig, path)


def _example_trial(outcomes: Sequence[Any]) -> list[Any] | None:
    """A trial where the baseline failed and SV-MPC did not (else the first trial)."""
    by_trial: dict[int, dict[str, Any]] = {}
    for o in outcomes:
        by_trial.setdefault(o.trial, {})["svmpc" if o.method.startswith("svmpc") else "baseline"] = o
    pairs = [p for p in by_trial.values() if len(p) == 2]
    if not pairs:
        return None
    contrast = [p for p in pairs if p["baseline"].failed and not p["svmpc"].failed]
    preferred = ([p for p in contrast if p["svmpc"].family == "jumping_goal" and p["baseline"].failure_step > 40]
                 or contrast or pairs)
    chosen = preferred[0]
    return [chosen["svmpc"], chosen["baseline"]]
