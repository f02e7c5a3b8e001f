"""Write a 3-D HTML replay of a short iiwa braking rollout (the default arm scenario).

Usage: python benchmarks/arm_replay_demo.py [--out runs/arm_replay_demo.html] [--steps N]

The arm starts from the shipped ``kuka-paper`` scenario's nominal initial state (its
``[initial_states]`` posture and velocity, no jitter: A1 turning towards the goal) and
runs the braking policy V_b.safe_control on the arm plant.  At each step the
"plan" drawn is the braking policy's own prediction of the end-effector path
over the planning horizon; the one collision sphere is the paper's end-effector
point (radius 0, drawn as a 1 cm marker); the obstacle is the scenario's cylinder.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from svmpc.plots.arm_replay import write_arm_replay
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.scenarios.arm_setup import build_arm
from svmpc.scenarios.shipped import load_shipped
from svmpc.studies.arm_trial import ArmPlant
from svmpc.systems.urdf_visuals import reduced_visual_model


def nominal_start(scenario) -> np.ndarray:
    """The scenario's initial-state box at its centre (no jitter)."""
    cfg = scenario.initial_states
    return np.concatenate([cfg.posture, cfg.velocity])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/arm_replay_demo.html"))
    parser.add_argument("--steps", type=int, default=None, help="control steps (default: the task's)")
    args = parser.parse_args()

    scenario = load_shipped("kuka-paper")
    robot = build_arm(scenario)
    NQ = robot.nq
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    plant = ArmPlant(scenario, robot).closed_loop_plant()
    steps = scenario.task.steps if args.steps is None else args.steps
    dt, horizon = scenario.task.time_step, scenario.task.planning_horizon

    x = nominal_start(scenario)
    print(f"start: V_b = {braking.value(x):.3f}, end effector at {np.round(robot.ee_position(x[:NQ]), 3).tolist()}")
    states, plans = [x], []
    for _ in range(steps):
        plans.append([robot.ee_position(braking.braking_state(x, k * dt)[:NQ]) for k in range(horizon + 1)])
        x = plant.step(x, braking.safe_control(x))
        states.append(x)
    plans.append([robot.ee_position(braking.braking_state(x, k * dt)[:NQ]) for k in range(horizon + 1)])
    states_array = np.array(states)
    q = states_array[:, :NQ]
    ee = np.array([robot.ee_position(qk) for qk in q])
    margins = [plant.failure_margin(s) for s in states_array]
    print(f"{steps} steps of {dt:g} s; final speed {np.linalg.norm(states_array[-1, NQ:]):.3g} rad/s; "
          f"min failure margin {min(margins):.3f}")

    spec = scenario.robot
    model, visual = reduced_visual_model(spec.urdf_path, spec.package_dirs, locked_joints=dict(spec.locked))
    assert np.allclose(pin.neutral(model), pin.neutral(robot.model))
    obstacles = [shape.describe() for shape in scenario.obstacles]
    started = time.perf_counter()
    path = write_arm_replay(args.out, model, visual, q, dt, (ee[:, None, :], np.zeros(1)), obstacles,
                            np.array(plans), f"iiwa braking rollout ({scenario.name})")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - started:.2f} s")


if __name__ == "__main__":
    main()
