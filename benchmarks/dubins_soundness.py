"""Soundness of the grid safe set by simulation (full default grid).

Samples states uniformly from {V >= margin} inside the scenario's sampling box
(the arena, every other axis over its bounds), drives each with the HJ safe
policy (``safe_controls``) for DURATION seconds with RK4 at a fine step, and
counts the ones that ever enter the failure set.  Reports the rate per margin
and what the failing states look like.  The scenario is a planar scenario file
(default: the shipped ``dubins``, svmpc/config/scenarios/dubins.toml).

Run:  .venv/bin/python benchmarks/dubins_soundness.py [--scenario FILE] [--samples 5000] [--seed 0]
(needs the cached value function: run ``svmpc value dubins`` first, or ``svmpc value --scenario FILE``)
"""

from __future__ import annotations

import argparse

import numpy as np

from svmpc.safety.scenario_value import cached_value_path, load_value
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.simulation.safe_policy_rollouts import check_safe_policy
from dubins_bench import load_planar  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=None, help="planar scenario TOML (default: the shipped dubins)")
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--time-step", type=float, default=0.005)
    parser.add_argument("--margins", default="0,0.02,0.05,0.1")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = load_planar(args.scenario)
    vf = load_value(cached_value_path(scenario), scenario)
    failure = scenario.failure
    lower, upper = scenario.sampling_box()
    a0, a1 = scenario.system.position_axes
    names = scenario.system.state_names
    speed = names.index("v") if "v" in names else None
    cell = max(vf.spec.spacings[a0], vf.spec.spacings[a1])
    print(f"scenario {scenario.name}, grid {vf.spec.shape}, planar cell {cell:.3f} m, seed {args.seed}")
    for margin in (float(m) for m in args.margins.split(",")):
        rng = np.random.default_rng(args.seed)
        states = sample_superlevel_set(vf, args.samples, margin, rng, lower, upper)
        result = check_safe_policy(vf, states, failure.margin_grid, args.duration, args.time_step, margin)
        print(result.summary())
        if result.failures:
            bad = result.failed_initial_states
            line = (f"   failing states: initial V in [{result.failure_initial_values.min():.3f}, "
                    f"{result.failure_initial_values.max():.3f}]")
            if speed is not None:
                line += f", speed in [{bad[:, speed].min():.2f}, {bad[:, speed].max():.2f}] m/s"
            print(line)


if __name__ == "__main__":
    main()
