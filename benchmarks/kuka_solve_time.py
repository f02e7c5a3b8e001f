"""Per-step solve time of the arm MPC at h = 15 (baseline and SV-MPC with V_b).

Usage: python benchmarks/kuka_solve_time.py [--trials N]
Target (issue 5): median <= 3 ms, p95 <= 10 ms per MPC step.
"""

from __future__ import annotations

import argparse

import numpy as np

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.studies.arm_study import initial_states, run_trial
from svmpc.systems.kuka_iiwa import KukaIiwa


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args()
    scenario = load_kuka_scenario()
    robot = KukaIiwa(scenario.arm.tool_offset)
    braking = braking_value_function(scenario, robot)
    settings = arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking, args.trials)
    print(f"h = {settings.horizon}, dt = {settings.time_step}, SQP <= {settings.max_sqp_iterations}, "
          f"QP <= {settings.max_qp_iterations}, {args.trials} rollouts of {scenario.task.steps} steps")
    for name, vf in (("baseline", None), ("sv-mpc-braking", braking)):
        times = np.concatenate(
            [run_trial(name, i, x, scenario, robot, vf, settings).solve_times for i, x in enumerate(x0s)]
        ) * 1e3
        print(f"{name:16s} median {np.median(times):6.2f} ms   p95 {np.percentile(times, 95):6.2f} ms   "
              f"max {np.max(times):6.2f} ms   ({times.size} steps)")


if __name__ == "__main__":
    main()
