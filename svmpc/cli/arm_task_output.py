"""``svmpc run --scenario ARM --goal G | --task F | --command TEXT``: an arm task, printed and written.

Each method (the baseline and SV-MPC with the braking set) runs the task from
the same start (:func:`~svmpc.studies.arm_task_run.run_arm_task`): one line
each -- arrived (in how long), timed out (how far from the goal) or failed
(why) -- and ``task_rollout.json`` and ``rollout.png`` in the output folder.
With ``--command`` the task comes from a language model
(:func:`~svmpc.studies.arm_planner_run.run_arm_planner_rollouts`): every
request is printed and recorded (latency, the task or why it was rejected);
the API key never is (server text comes back redacted from the client, and
every line and the record pass its ``redact`` once more).  A command for
which the planner gave no valid task ends with one line and exit status 2,
after the results are written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np
import typer

from svmpc.cli.planner_options import PlannerOptions
from svmpc.cli.planner_run_output import redacted, request_line
from svmpc.errors import ConfigError


def given_task(scenario: Any, robot: Any, goal: Optional[str], task: Optional[Path]) -> Any:
    """The :class:`~svmpc.tasks.arm_task_spec.ArmTaskSpec` of ``--goal`` (a reach task) or ``--task FILE``."""
    from svmpc.studies.arm_task_run import arm_workspace
    from svmpc.tasks.arm_task_spec import ArmTaskSpec, load_arm_task_spec, parse_arm_goal

    places, workspace = scenario.place_positions(), arm_workspace(scenario, robot)
    if goal is not None:
        return ArmTaskSpec(goal=parse_arm_goal(goal, places, workspace), label="reach")
    from svmpc.config.input_files import check_path_argument

    return load_arm_task_spec(check_path_argument(task, "--task", ConfigError), places, workspace)


def _method_record(run: Any) -> dict[str, Any]:
    result = run.result
    walls = np.array(run.step_wall_s) if run.step_wall_s else np.zeros(1)
    record = {
        "status": run.outcome.status, "summary": run.outcome.summary(),
        "time_to_goal_s": run.outcome.arrival_time, "outcome": run.outcome.to_dict(),
        "failed": not result.success, "collided": result.collided,
        "joint_limits_violated": result.joint_limits_violated, "min_clearance_m": result.min_distance,
        "fallback_steps": result.fallbacks, "final_distance_m": result.final_distance,
        "final_joint_speed_rad_s": run.extras["final_joint_speed_rad_s"],
        "task_applied_step": run.extras["task_applied_step"], "task": run.extras["task"],
        "targets": run.extras["targets"], "final_ee_position": list(result.ee_path[-1]),
        "step_wall_s": {"median": float(np.median(walls)), "max": float(walls.max())},
        "ee_path": [list(p) for p in result.ee_path],
    }
    if "accepted" in run.extras:
        record.update(planner_requests=list(run.requests), planner_accepted=run.extras["accepted"],
                      planner_rejected=run.extras["rejected"])
    return record


def _method_line(name: str, run: Any) -> str:
    result = run.result
    why = [what for what, bad in (("collision", result.collided), ("joint limit violated",
                                                                  result.joint_limits_violated)) if bad]
    return (f"{name}: {run.outcome.summary()}; min clearance {result.min_distance:.3f} m, "
            f"{result.fallbacks} fallback steps" + "".join(f"; {w}" for w in why))


def _write(scenario: Any, braking: Any, x0: np.ndarray, runs: Mapping[str, Any],
           record: dict[str, Any], out: Path, echo: Callable[[str], None],
           redact: Callable[[str], str] = lambda text: text) -> dict[str, Any]:
    """task_rollout.json and rollout.png (the paths, the goal the last task's) in ``out``."""
    from dataclasses import replace

    from svmpc.atomic_files import write_json_atomic
    from svmpc.plots.arm_figures import plot_ee_trajectories
    from svmpc.studies.arm_study import StudyResult, summarise

    record["methods"] = {name: _method_record(run) for name, run in runs.items()}
    out.mkdir(parents=True, exist_ok=True)
    json_path = write_json_atomic(out / "task_rollout.json", redacted(record, redact))
    goal = tuple(next(iter(runs.values())).extras["targets"][-1])
    shown = scenario.with_task(replace(scenario.task, goal=goal))
    trials = {name: [run.result] for name, run in runs.items()}
    lo, hi = np.array(scenario.acceleration_lower), np.array(scenario.acceleration_upper)
    study = StudyResult(shown, x0[None, :], trials, {m: summarise(m, r) for m, r in trials.items()},
                        braking.torque_margin(x0), braking.box_margin(x0, lo, hi))
    figure = out / "rollout.png"
    plot_ee_trajectories(study, figure)
    echo(f"wrote {json_path}, {figure}")
    return record


def run_arm_task_and_report(scenario: Any, robot: Any, braking: Any, methods: Mapping[str, Any], spec: Any,
                            x0: np.ndarray, timeout: Optional[float], out: Path,
                            record: dict[str, Any]) -> dict[str, Any]:
    """Every method on the given task ``spec`` (``timeout`` overrides its own), printed and written."""
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.studies.arm_task_run import run_arm_task

    typer.echo(f"task: {spec.describe() if timeout is None else spec.describe() + f' (run for {timeout:g} s)'}")
    settings = arm_settings(scenario)
    runs = {}
    for name, vf in methods.items():
        runs[name] = run_arm_task(name, scenario, robot, vf, settings, x0, task=spec, timeout=timeout)
        typer.echo(_method_line(name, runs[name]))
    record.update(task=spec.to_dict(), timeout_s=timeout)
    return _write(scenario, braking, x0, runs, record, out, typer.echo)


def run_arm_planner_and_report(scenario: Any, robot: Any, braking: Any, methods: Mapping[str, Any],
                               planner: PlannerOptions, command: str, x0: np.ndarray, timeout: Optional[float],
                               out: Path, record: dict[str, Any]) -> dict[str, Any]:
    """Every method with its task from the model (the first asks it, the others get its replies replayed)."""
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.studies.arm_planner_run import obstacle_words, run_arm_planner_rollouts
    from svmpc.tasks import TaskError
    from svmpc.tasks.arm_task_spec import arm_task_schema
    from svmpc.tasks.planner_prompts import arm_prompt_section

    places = scenario.place_positions()
    client = planner.client(arm_task_schema(tuple(places)))
    redact = client.redact

    def echo(line: str) -> None:
        typer.echo(redact(line))

    echo(f"planner: {client.model} at {client.url}; command {command!r}")
    echo(f"places: {', '.join(sorted(places)) or 'none (add [[places]] to the scenario)'}")
    notes = arm_prompt_section(scenario.name, places, obstacle_words(scenario))
    runs = run_arm_planner_rollouts(scenario, robot, dict(methods), arm_settings(scenario), client, command, x0,
                                    planner.timeout, timeout, notes)
    for name, run in runs.items():
        for request in run.requests:
            echo(f"{name}: {request_line(request)}")
        echo(_method_line(name, run))
    record.update(planner=planner.record(client), timeout_s=timeout)
    summary = _write(scenario, braking, x0, runs, record, out, echo, redact)
    if all(m["task_applied_step"] is None for m in summary["methods"].values()):
        reasons = [r["reason"] for m in summary["methods"].values() for r in m["planner_requests"] if r["reason"]]
        reason = reasons[0] if reasons else "no reply"
        raise TaskError(redact(f"refused: the planner gave no valid task ({reason})"))
    return summary
