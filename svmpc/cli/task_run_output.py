"""The task rollout behind ``svmpc dubins --task/--command`` and ``svmpc run --task/--command``.

Both methods run the task (routed around the failure set unless ``--no-route``)
until it is done or times out; each prints one summary line (arrived, timed
out, or failed), and the rollout is written as ``task_rollout.json`` and
``task_rollout.png``.  A command the planner refuses is one line and exit 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import typer

from svmpc.errors import ConfigError


def read_task(task: Optional[Path], command: Optional[str], landmarks: Mapping[str, tuple[float, float]]):
    """The task of ``--task FILE`` or ``--command TEXT`` (exactly one); a refused command is a TaskError."""
    from svmpc.tasks import LandmarkPlanner, TaskError, load_task_spec

    if task is not None:
        return load_task_spec(task, landmarks)
    try:
        return LandmarkPlanner(landmarks).plan(command or "")
    except TaskError as exc:
        raise TaskError(f"refused: {exc}") from None


def check_timeout(timeout: Optional[float], maximum: float) -> None:
    """``--timeout`` must be a positive number of seconds, at most ``maximum`` (a task format's bound)."""
    if timeout is not None and not (math.isfinite(timeout) and 0.0 < timeout <= maximum):
        raise ConfigError(f"--timeout must be in (0, {maximum:g}] s, got {timeout:g}")


def run_task_and_report(scenario: Any, value_function: Any, spec: Any, initial_state: np.ndarray, horizon: int,
                        timeout: Optional[float], use_route: bool, clearance: float, out: Path,
                        record: Mapping[str, Any]) -> dict[str, Any]:
    """Run both methods on the task, print their summaries, write the figure and the JSON; the summary."""
    from svmpc.atomic_files import write_text_atomic
    from svmpc.plots.stress_figures import task_rollout_figure
    from svmpc.studies.task_rollouts import run_task_rollouts

    from dataclasses import replace

    if not (math.isfinite(clearance) and 0.0 <= clearance <= 5.0):
        raise ConfigError(f"--clearance must be in [0, 5] m, got {clearance:g}")
    if timeout is not None:
        spec = replace(spec, timeout=timeout)
    typer.echo(f"task: {spec.describe()}")
    if spec.stop_at_goal and not getattr(scenario.system, "velocity_axes", ()):
        typer.echo(f"note: system '{scenario.system.name}' names no velocity axes (it cannot stop): "
                   "arriving means reaching the goal's radius")
    value = float(value_function.values_at(np.asarray(initial_state)[None, :], extrapolate=True)[0])
    typer.echo(f"start {np.round(initial_state, 3).tolist()}, V_s = {value:.3f}"
               + ("" if value >= 0.0 else " (outside the safe set: no safety guarantee)"))
    routed, runs = run_task_rollouts(scenario, value_function, spec, initial_state, horizon, timeout,
                                     use_route, clearance)
    if use_route:
        points = ", ".join(f"({x:.1f}, {y:.1f})" for x, y in (t.position for t in routed.spec.waypoints if t.planned))
        typer.echo(f"route: {routed.planned_waypoints} planned waypoint(s){': ' + points if points else ''}")
    for note in routed.notes:
        typer.echo(f"note: {note}")
    for name, run in runs.items():
        typer.echo(f"{name}: {run['status_line']}; "
                   f"min margin {run['min_margin']:.3f} m, {run['fallback_steps']} fallback steps")
    out.mkdir(parents=True, exist_ok=True)
    figure = out / "task_rollout.png"
    targets = [t.position for t in routed.spec.route]
    task_rollout_figure(scenario, value_function,
                        f"{spec.describe()}\nstart V_s = {value:.3f}, horizon {horizon}",
                        {name: (run["states"], run["failed"]) for name, run in runs.items()}, targets, figure)
    summary = {**record, "task": spec.to_dict(), "routed_task": routed.spec.to_dict(),
               "route_notes": list(routed.notes),
               "initial_state": np.asarray(initial_state).tolist(), "initial_value": value, "horizon": horizon,
               "timeout_s": spec.timeout,
               "methods": {name: {k: v for k, v in run.items() if k not in ("states", "status_line")}
                            for name, run in runs.items()}}
    write_text_atomic(out / "task_rollout.json", json.dumps(summary, indent=1) + "\n")
    typer.echo(f"wrote {figure}, {out / 'task_rollout.json'}")
    return summary
