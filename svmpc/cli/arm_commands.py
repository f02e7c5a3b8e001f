"""``svmpc study --scenario F`` for an arm scenario ([robot] table): baseline MPC vs SV-MPC on any arm."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from svmpc.cli.execution_options import batch_executor, cluster_option, job_record, resume_option
from svmpc.cli.verbs import study_app


PLANT = "Plant"


@study_app.command("arm", hidden=True)  # reached as 'svmpc study --scenario F' for a [robot] file
def arm(
    scenario: Path = typer.Option(..., "--scenario", help="Arm scenario TOML (examples/arms/*.toml)."),
    trials: Optional[int] = typer.Option(None, "--trials", min=1, help="Initial states (default: the scenario's)."),
    value: str = typer.Option("braking", "--value", help="SV-MPC's value: braking, none, extended[:DIR] "
                              "or learned[:DIR]."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: results/arm/NAME)."),
    steps: Optional[int] = typer.Option(None, "--steps", min=1, help="Timeout in steps (default: the task's)."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="Horizon (default: the scenario's)."),
    route: Optional[str] = typer.Option(None, "--route", help="joint or none (default: the scenario's)."),
    workers: int = typer.Option(1, "--workers", min=0, help="Processes (0: one per core)."),
    replay: bool = typer.Option(False, "--replay", help="Also write replay_<method>.html (3-D)."),
    referee: str = typer.Option("mesh", "--referee", help="mesh (URDF meshes, docs/arms.md) or none."),
    plant: str = typer.Option("svmpc", "--plant", help="svmpc (ABA) or mujoco (docs/arms.md).",
                              rich_help_panel=PLANT),
    damping: float = typer.Option(0.0, "--plant-damping", help="Unmodelled joint damping (N·m·s/rad).",
                                  rich_help_panel=PLANT),
    friction: float = typer.Option(0.0, "--plant-friction", help="Unmodelled Coulomb friction (N·m).",
                                   rich_help_panel=PLANT),
    inertia: Optional[float] = typer.Option(None, "--plant-inertia", help="Link inertias off by +/- this share "
                                            "(uniform then seeded corners; default: the scenario's model_error).", rich_help_panel=PLANT),
    observer: bool = typer.Option(False, "--torque-observer", help="Add the last period's missed torque to "
                                  "every command.", rich_help_panel=PLANT),
    baseline: bool = typer.Option(True, "--baseline/--no-baseline",
                                  help="Also run the baseline."),
    starts: str = typer.Option("uniform", "--starts", help="uniform or band (docs/arms.md)."),
    cluster: Optional[str] = cluster_option(),
    resume: bool = resume_option(),
) -> None:
    """The arm study: results.json, table.md, ee_trajectories.png and spheres.png (docs/arms.md); the trials
    on the local pool or Ray (--cluster), recorded in OUT/jobs.jsonl for --resume."""
    from svmpc.cli.output_paths import check_output_dir
    from dataclasses import replace

    from svmpc.config.arm_task import ROUTES
    from svmpc.config.limits import check_horizon, check_steps, check_trials, resolve_workers
    from svmpc.progress_report import named_progress
    from svmpc.scenarios.arm_scenario import load_arm_scenario
    from svmpc.plots.arm_figures import write_figures
    from svmpc.errors import ConfigError
    from svmpc.studies.arm_study import run_study
    from svmpc.studies.arm_trial import ARM_STARTS, PLANTS, REFEREES, PlantError

    if trials is not None:
        check_trials(trials)
    if steps is not None:
        check_steps(steps, allow_zero=False)
    if referee not in REFEREES:
        raise ConfigError(f"--referee must be one of {', '.join(REFEREES)}, got {referee!r}")
    if plant not in PLANTS:
        raise ConfigError(f"--plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    if starts not in ARM_STARTS:
        raise ConfigError(f"--starts must be one of {', '.join(ARM_STARTS)} for an arm, got {starts!r}")
    if route is not None and route not in ROUTES:
        raise ConfigError(f"--route must be one of {', '.join(ROUTES)}, got {route!r}")
    if horizon is not None:
        check_horizon(horizon, "--horizon")
    loaded = load_arm_scenario(scenario)
    stated = loaded.model_error
    if inertia is None:
        inertia = 0.0 if stated is None else stated.inertia
    plant_friction = PlantError(damping, friction, inertia)
    if route is not None or horizon is not None:
        loaded = replace(loaded, task=replace(loaded.task, route=route or loaded.task.route,
                                              planning_horizon=horizon or loaded.task.planning_horizon))
    out = out or Path("results") / "arm" / loaded.name
    check_output_dir(out)
    workers = resolve_workers(workers, 2 * (trials or loaded.initial_states.count), typer.echo)
    with batch_executor(cluster, workers) as executor, named_progress(log=typer.echo) as report:
        result = run_study(loaded, trials=trials, value=value, steps=steps, progress=report,
                           record_replay=replay, friction=plant_friction, executor=executor,
                           record=job_record(out, resume), log=typer.echo, referee=referee,
                           torque_observer=observer, plant=plant, baseline=baseline, starts=starts)
    paths = result.write(out) + write_figures(result, out)
    paths.append(_spheres_figure(result, out / "spheres.png"))
    if replay:
        from svmpc.plots.arm_study_replay import write_study_replay

        paths += write_study_replay(result, out)
    typer.echo(result.table)
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


def _spheres_figure(result, path: Path) -> Path:  # type: ignore[no-untyped-def]
    """The scenario's spheres at the study's first initial state, with the URDF's collision surfaces."""
    from svmpc.plots.arm_sphere_figures import plot_arm_spheres
    from svmpc.scenarios.arm_setup import arm_collision, build_arm
    from svmpc.systems.robot_descriptions import RobotDescription, load_collision_model

    scenario = result.scenario
    robot = build_arm(scenario)
    collision = arm_collision(scenario, robot)
    description = RobotDescription(name=scenario.robot_name, urdf_path=scenario.robot.urdf_path,
                                   package_dirs=scenario.robot.package_dirs, source="scenario")
    geometry = load_collision_model(description, robot.model)
    plot_arm_spheres(collision.spheres, result.initial_states[0][: robot.nq], scenario.obstacles, path, geometry,
                     title=f"{scenario.name}: {collision.spheres.size} spheres at trial 0's start")
    return path

