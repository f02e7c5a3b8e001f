"""``svmpc run --scenario F`` for an arm scenario ([robot] table): one rollout of SV-MPC and of the baseline,
or a task run until done (``--goal``, ``--task``, ``--command``; docs/arms.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.planner_options import api_key_env_option, model_option, planner_timeout_option, planner_url_option
from svmpc.cli.verbs import run_app

TASK = "Task rollout (--goal, --task, --command)"


@run_app.command("arm", hidden=True)  # reached as 'svmpc run --scenario F' for a [robot] file
def arm_run(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    start: Optional[str] = typer.Option(None, "--start", help="Initial state q1,...,qn,v1,...,vn (default: "
                                        "drawn as the study draws its states)."),
    seed: Optional[int] = typer.Option(None, "--seed", show_default=False,
                                       help="Seed of the drawn state (default: the scenario's \\[initial_states] "
                                            "seed, so the study's trial 0)."),
    value: str = typer.Option("braking", "--value", help="SV-MPC's value: braking (certified), none (baseline only)."),
    steps: Optional[int] = typer.Option(None, "--steps", show_default=False,
                                        help="MPC steps to simulate (default: the task's; with a task: its "
                                             "timeout in steps)."),
    out: Optional[Path] = typer.Option(None, "--out", show_default=False,
                                       help="Output folder (default: runs/run-<scenario name>)."),
    replay: bool = typer.Option(False, "--replay", help="Also write replay_<method>.html (3-D, offline)."),
    plant: str = typer.Option("svmpc", "--plant", help="svmpc: pinocchio ABA; mujoco: the rollout in MuJoCo from "
                              "the same URDF, with MuJoCo's contact verdicts (the plain rollout; docs/arms.md)."),
    goal: Optional[str] = typer.Option(None, "--goal", show_default=False, rich_help_panel=TASK,
                                       help="Reach x,y,z (m) or a place of the file and stop there."),
    task: Optional[Path] = typer.Option(None, "--task", show_default=False, rich_help_panel=TASK,
                                        help="Arm task file (JSON: goal, waypoints...; docs/arms.md)."),
    command: Optional[str] = typer.Option(None, "--command", show_default=False, rich_help_panel=TASK,
                                          help='Command naming the file\'s places ("reach the shelf"), for a '
                                               'language model (--planner-url).'),
    timeout: Optional[float] = typer.Option(None, "--timeout", show_default=False, rich_help_panel=TASK,
                                            help="Seconds before a task gives up (default: the task's, 10)."),
    planner_url: Optional[str] = planner_url_option(TASK),
    model: Optional[str] = model_option(TASK),
    api_key_env: Optional[str] = api_key_env_option(TASK),
    planner_timeout: float = planner_timeout_option(TASK),
) -> None:
    """One rollout of SV-MPC and of the baseline from the same state: rollout.json, rollout.png; or a task until
    done (--goal, --task, --command): task_rollout.json, rollout.png (docs/arms.md)."""
    from svmpc.cli.output_paths import check_output_dir
    from svmpc.cli.output_paths import default_run_dir
    from svmpc.cli.planner_options import planner_options
    from svmpc.config.limits import check_seed, check_steps
    from svmpc.errors import ConfigError
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_rollout import check_value_name, parse_start, with_steps

    check_value_name(value)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    if seed is not None:
        check_seed(seed)
        if start is not None:
            raise ConfigError("give either --start or --seed (the seed of a drawn start), not both")
    if sum(option is not None for option in (goal, task, command)) > 1:
        raise ConfigError("give one of --goal, --task or --command")
    planner = planner_options(planner_url, model, api_key_env, planner_timeout, command)
    if command is not None and planner is None:
        raise ConfigError("--command needs --planner-url URL --model NAME (a language model reads it); "
                          "or give --goal PLACE or --task FILE")
    tasked = goal is not None or task is not None or command is not None
    if tasked:
        from svmpc.cli.task_run_output import check_timeout
        from svmpc.tasks.arm_task_spec import MAX_ARM_TIMEOUT

        check_timeout(timeout, MAX_ARM_TIMEOUT)
        if steps is not None and timeout is not None:
            raise ConfigError("give either --steps or --timeout, not both")
        if replay:
            raise ConfigError("--replay draws the plain rollout: drop it with --goal, --task or --command")
    elif timeout is not None:
        raise ConfigError("--timeout needs --goal, --task or --command")
    from svmpc.studies.arm_trial import PLANTS

    if plant not in PLANTS:
        raise ConfigError(f"--plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    if tasked and plant != "svmpc":
        raise ConfigError("--plant mujoco runs the plain rollout: drop it with --goal, --task or --command")
    loaded = load_arm_scenario(scenario)
    loaded = loaded if tasked else with_steps(loaded, steps)
    out = check_output_dir(out or default_run_dir(f"run-{loaded.name}"))
    robot = build_arm(loaded)
    x0 = parse_start(start, robot) if start is not None else None  # before the value and the rollouts
    drawn_seed = seed if seed is not None else loaded.initial_states.seed
    if tasked:
        _run_task(loaded, robot, x0, drawn_seed, value, goal, task, command, planner,
                  steps * loaded.task.time_step if steps is not None else timeout, out)
        return
    from svmpc.plots.arm_figures import plot_ee_trajectories
    from svmpc.studies.arm_rollout import method_line, run_rollout, write_rollout

    rollout = run_rollout(loaded, robot, x0, drawn_seed, value, record=replay, announce=typer.echo, plant=plant)
    for method, result in rollout.results.items():
        typer.echo(method_line(method, result))
    paths = [write_rollout(rollout, out), out / "rollout.png"]
    plot_ee_trajectories(rollout.study, paths[1])
    if replay:
        from svmpc.plots.arm_study_replay import write_study_replay

        paths += write_study_replay(rollout.study, out)
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


def _run_task(loaded, robot, x0, seed, value, goal, task, command, planner, timeout, out) -> None:
    """The task of --goal/--task (checked before anything runs) or of --command, from the given or a drawn start."""
    from svmpc.cli.arm_task_output import given_task, run_arm_planner_and_report, run_arm_task_and_report
    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.studies.arm_rollout import describe_start, draw_start

    spec = given_task(loaded, robot, goal, task) if command is None else None
    braking = braking_value_function(loaded, robot)
    start = x0 if x0 is not None else draw_start(loaded, robot, braking, seed)
    level, clearance, line = describe_start(loaded, robot, braking, start)
    typer.echo(line)
    record = {"scenario": loaded.to_dict(), "goal": goal, "task_file": None if task is None else str(task),
              "command": command, "start": start.tolist(), "seed": None if x0 is not None else seed,
              "start_braking_value": level, "start_clearance_m": clearance, "value": value,
              "time_step": loaded.task.time_step}
    if spec is not None:
        methods = {"baseline": None, **({"sv-mpc-braking": braking} if value == "braking" else {})}
        run_arm_task_and_report(loaded, robot, braking, methods, spec, start, timeout, out, record)
        return
    methods = {**({"sv-mpc-braking": braking} if value == "braking" else {}), "baseline": None}
    run_arm_planner_and_report(loaded, robot, braking, methods, planner, command, start, timeout, out, record)
