"""``svmpc kuka --command TEXT --planner-url URL --model NAME``: the arm's task from a language model.

The command goes to an OpenAI-compatible chat-completions server from a
background thread while the arm already runs (braking to rest where it is);
the model's arm task (a named place of the scenario or [x, y, z]; targets in
the cylinder or out of reach are refused) is applied at the first step after
its reply (:mod:`svmpc.studies.arm_planner_run`).  Every request is printed
and written to ``task_rollout.json`` (latency, the task or why it was
rejected); the API key never is (server text comes back redacted from the
client, and every line and the record pass its ``redact`` once more).  A run
in which the planner gave no valid task ends with one line and exit status 2,
after the results are written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import numpy as np
import typer

from svmpc.cli.planner_options import PlannerOptions
from svmpc.cli.planner_run_output import redacted, redactor, request_line


def run_arm_planner_and_report(scenario: Any, planner: PlannerOptions, command: str, value: str,
                               timeout: Optional[float], out: Path) -> dict[str, Any]:
    """The baseline and SV-MPC (``value``) from the study's first initial state, the task from the model."""
    from svmpc.atomic_files import write_json_atomic
    from svmpc.control.arm_controllers import arm_settings, braking_value_function
    from svmpc.studies.arm_planner_run import obstacle_words, run_arm_planner_rollouts
    from svmpc.studies.arm_study import initial_states
    from svmpc.studies.arm_values import make_value_function
    from svmpc.systems.kuka_iiwa import KukaIiwa
    from svmpc.tasks import TaskError
    from svmpc.tasks.arm_task_spec import arm_task_schema
    from svmpc.tasks.planner_prompts import arm_prompt_section

    places = scenario.place_positions()
    client = planner.client(arm_task_schema(tuple(places)))
    redact = redactor(client)

    def echo(line: str) -> None:
        typer.echo(redact(line))

    robot = KukaIiwa(scenario.arm.tool_offset)
    braking = braking_value_function(scenario, robot)
    x0 = initial_states(scenario, robot, braking, 1)[0]
    methods: dict[str, Any] = {}
    if value != "none":
        methods[f"sv-mpc-{value}"] = braking if value == "braking" else make_value_function(value, scenario, robot)
    methods["baseline"] = None
    echo(f"planner: {client.model} at {client.url}; command {command!r}")
    echo(f"places: {', '.join(sorted(places)) or 'none'}; start q = {np.round(x0[:6], 3).tolist()}, "
         f"dq = {np.round(x0[6:], 3).tolist()}")
    notes = arm_prompt_section(scenario.name, places, obstacle_words(scenario))
    runs = run_arm_planner_rollouts(scenario, robot, methods, arm_settings(scenario), client, command, x0,
                                    planner.timeout, timeout, notes)
    summary: dict[str, Any] = {}
    for name, run in runs.items():
        requests = list(run.requests)
        walls = np.array(run.step_wall_s) if run.step_wall_s else np.zeros(1)
        result = run.result
        summary[name] = {
            "outcome": run.outcome.to_dict(), "summary": run.outcome.summary(), "failed": not result.success,
            "collided": result.collided, "joint_limits_violated": result.joint_limits_violated,
            "min_distance": result.min_distance, "fallback_steps": result.fallbacks,
            "planner_requests": requests, "planner_accepted": run.extras["accepted"],
            "planner_rejected": run.extras["rejected"], "task_applied_step": run.extras["task_applied_step"],
            "task": run.extras["task"], "targets": run.extras["targets"],
            "step_wall_s": {"median": float(np.median(walls)), "max": float(walls.max())},
            "final_ee_position": list(result.ee_path[-1]),
        }
        for request in requests:
            echo(f"{name}: {request_line(request)}")
        echo(f"{name}: {run.outcome.summary()}; min distance to the cylinder {result.min_distance:.3f} m, "
             f"{result.fallbacks} fallback steps"
             + ("; joint limit violated" if result.joint_limits_violated else ""))
    record = {"command": command, "planner": planner.record(client), "scenario": scenario.to_dict(),
              "initial_state": x0.tolist(), "timeout_s": timeout, "methods": summary}
    out.mkdir(parents=True, exist_ok=True)
    path = write_json_atomic(out / "task_rollout.json", redacted(record, redact))
    echo(f"wrote {path}")
    if all(m["task_applied_step"] is None for m in summary.values()):
        reasons = [r["reason"] for m in summary.values() for r in m["planner_requests"] if r["reason"]]
        reason = reasons[0] if reasons else "no reply"
        raise TaskError(redact(f"refused: the planner gave no valid task ({reason})"))
    return record
