"""Per-step solve time of the arm MPC (baseline and SV-MPC with V_b) on any arm scenario.

Usage: python benchmarks/arm_solve_time.py [--scenario F] [--trials N] [--profile]
The default scenario is the paper's iiwa file.  Targets (issues 14 and 17): the
iiwa at h = 15 median <= 2.5 ms, p99 <= 8 ms; the Panda with >= 20 spheres and
3 obstacles median <= 3 ms, p99 <= 10 ms.  ``--profile`` prints where an
SV-MPC step's time goes (cProfile, top functions by own time).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import numpy as np

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.scenarios.arm_scenario import arm_scenario_from_kuka, load_any_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.studies.arm_study import initial_states, run_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default=None, help="arm scenario TOML (default: the paper's iiwa)")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    scenario = (load_any_arm_scenario(args.scenario) if args.scenario
                else arm_scenario_from_kuka(load_kuka_scenario()))
    robot = build_arm(scenario)
    collision = arm_collision(scenario, robot)
    braking = braking_value_function(scenario, robot)
    settings = arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking, args.trials)
    print(f"{scenario.name}: {robot.nq} joints, {collision.spheres.size} spheres, {len(scenario.obstacles)} "
          f"obstacles; h = {settings.horizon}, dt = {settings.time_step}, SQP <= {settings.max_sqp_iterations}, "
          f"QP <= {settings.max_qp_iterations}, {args.trials} rollouts of {scenario.task.steps} steps")
    for name, vf in (("baseline", None), ("sv-mpc-braking", braking)):
        profile = cProfile.Profile() if args.profile and vf is not None else None
        if profile:
            profile.enable()
        times = np.concatenate(
            [run_trial(name, i, x, scenario, robot, vf, settings).solve_times for i, x in enumerate(x0s)]
        ) * 1e3
        if profile:
            profile.disable()
        print(f"{name:16s} median {np.median(times):6.2f} ms   p99 {np.percentile(times, 99):6.2f} ms   "
              f"max {np.max(times):6.2f} ms   over 10 ms {np.mean(times > 10.0):6.1%}   ({times.size} steps)")
        if profile:
            pstats.Stats(profile).sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
