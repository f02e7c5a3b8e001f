"""``svmpc dubins|run --command TEXT --planner-url URL --model NAME``: the planar task from a language model.

The command goes to an OpenAI-compatible chat-completions server
(:mod:`svmpc.tasks.chat_completions_client`) from a background thread while
the robot already runs (holding where it is); the model's task is applied at
the first step after its reply (:mod:`svmpc.studies.planner_rollouts`).  Every
request is printed and written to ``task_rollout.json`` (latency, the task or
why it was rejected); the API key never is: the client returns server text
already redacted, and every line printed and the record written here pass
its :meth:`~svmpc.tasks.ChatCompletionsClient.redact` once more (the
command and the URL are the user's text, which the client never sees come
back).  A run in which the planner gave no valid task ends with one line and
exit status 2 (after the results are written).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np
import typer

from svmpc.errors import ConfigError


def redacted(data: Any, redact: Callable[[str], str]) -> Any:
    """``data`` (JSON-like: dicts, lists, text) with ``redact`` applied to every string, keys included."""
    if isinstance(data, str):
        return redact(data)
    if isinstance(data, Mapping):
        return {redacted(k, redact) if isinstance(k, str) else k: redacted(v, redact) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [redacted(item, redact) for item in data]
    return data


def request_line(request: Mapping[str, Any]) -> str:
    """``planner: request 0 accepted after 1.23 s (step 123): goal ...`` (or rejected, and why)."""
    latency = request["latency_s"]
    after = "" if latency is None else f" after {latency:.2f} s"
    step = "" if request["settled_step"] is None else f" (step {request['settled_step']})"
    if request["status"] == "accepted":
        return f"planner: request {request['index']} accepted{after}{step}: {request['task_text']}"
    return f"planner: request {request['index']} {request['status']}{after}{step}: {request['reason']}"


def run_planner_task_and_report(scenario: Any, value_function: Any, client: Any, command: str,
                                initial_state: np.ndarray, horizon: int, timeout: Optional[float],
                                planner_timeout: float, use_route: bool, clearance: float, out: Path,
                                record: Mapping[str, Any], planner_info: Mapping[str, Any]) -> dict[str, Any]:
    """Run both methods with the model's task, print the requests and outcomes, write the figure and JSON."""
    from svmpc.atomic_files import write_text_atomic
    from svmpc.plots.stress_figures import task_rollout_figure
    from svmpc.studies.planner_rollouts import landmarks_in_failure, run_planner_rollouts
    from svmpc.tasks import TaskError
    from svmpc.tasks.planner_prompts import scenario_prompt_section

    if not (math.isfinite(clearance) and 0.0 <= clearance <= 5.0):
        raise ConfigError(f"--clearance must be in [0, 5] m, got {clearance:g}")
    redact = client.redact

    def echo(line: str) -> None:
        typer.echo(redact(line))

    landmarks = scenario.landmark_positions()
    arena = scenario.arena
    bounds = None if arena is None else (arena.x_min, arena.x_max, arena.y_min, arena.y_max)
    value = float(value_function.values_at(np.asarray(initial_state)[None, :], extrapolate=True)[0])
    echo(f"planner: {planner_info['model']} at {planner_info['url']}; command {command!r}")
    echo(f"start {np.round(initial_state, 3).tolist()}, V_s = {value:.3f}"
               + ("" if value >= 0.0 else " (outside the safe set: no safety guarantee)"))
    section = scenario_prompt_section(scenario.name, landmarks, landmarks_in_failure(scenario, landmarks),
                                      f"The robot (a {scenario.system.name})")
    runs = run_planner_rollouts(scenario, value_function, client, landmarks, command, initial_state, horizon,
                                planner_timeout, timeout, use_route, clearance, section, bounds)
    methods: dict[str, Any] = {}
    for name, run in runs.items():
        requests = list(run.requests)
        walls = np.array(run.step_wall_s) if run.step_wall_s else np.zeros(1)
        methods[name] = {
            "outcome": run.outcome.to_dict(), "summary": run.outcome.summary(), "failed": run.result.failed,
            "min_margin": run.result.min_margin, "fallback_steps": run.result.fallback_count,
            "planner_requests": requests, "planner_accepted": run.extras["accepted"],
            "planner_rejected": run.extras["rejected"], "task_applied_step": run.extras["task_applied_step"],
            "task": run.extras["task"], "route_notes": list(run.route_notes), "reroutes": run.extras["reroutes"],
            "step_wall_s": {"median": float(np.median(walls)), "max": float(walls.max())},
            "final_state": run.result.states[-1].tolist(),
        }
        for request in requests:
            echo(f"{name}: {request_line(request)}")
        for note in run.route_notes:
            echo(f"{name}: note: {note}")
        echo(f"{name}: {run.outcome.summary(with_notes=False)}; min margin {run.result.min_margin:.3f} m, "
             f"{run.result.fallback_count} fallback steps")
    out.mkdir(parents=True, exist_ok=True)
    figure = out / "task_rollout.png"
    first = next(iter(runs.values()))
    task_rollout_figure(scenario, value_function,
                        f"{redact(command)[:80]}\n{planner_info['model']}; start V_s = {value:.3f}, horizon {horizon}",
                        {name: (run.result.states, run.result.failed) for name, run in runs.items()},
                        first.extras["targets"], figure)
    summary = {**record, "planner": dict(planner_info), "initial_state": np.asarray(initial_state).tolist(),
               "initial_value": value, "horizon": horizon, "timeout_s": timeout, "methods": methods}
    write_text_atomic(out / "task_rollout.json", json.dumps(redacted(summary, redact), indent=1) + "\n")
    echo(f"wrote {figure}, {out / 'task_rollout.json'}")
    if all(m["task_applied_step"] is None for m in methods.values()):
        reasons = [r["reason"] for m in methods.values() for r in m["planner_requests"] if r["reason"]]
        reason = reasons[0] if reasons else "no reply"
        raise TaskError(redact(f"refused: the planner gave no valid task ({reason})"))
    return summary
