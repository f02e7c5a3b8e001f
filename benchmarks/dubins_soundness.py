"""Soundness of the grid safe set by simulation (full default grid).

Samples states uniformly from {V >= margin} inside the arena, drives each with
the HJ safe policy (``safe_controls``) for DURATION seconds with RK4 at a fine
step, and counts the ones that ever enter the failure set.  Reports the rate
per margin and what the failing states look like.

Run:  .venv/bin/python benchmarks/dubins_soundness.py [--samples 5000] [--seed 0]
(needs the cached value function: run ``svmpc value dubins`` first)
"""

from __future__ import annotations

import argparse

import numpy as np

from svmpc.config import load_dubins_scenario
from svmpc.config.dubins_scenario import arena_state_bounds
from svmpc.safety.dubins_value import cached_value_path, load_value_function
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from svmpc.simulation.safe_policy_rollouts import check_safe_policy
from svmpc.systems.planar_failure_set import PlanarFailureSet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--time-step", type=float, default=0.005)
    parser.add_argument("--margins", default="0,0.02,0.05,0.1")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = load_dubins_scenario(args.scenario)
    vf = load_value_function(cached_value_path(scenario), scenario)
    failure = PlanarFailureSet.from_scenario(scenario)
    lower, upper = (np.array(bound) for bound in arena_state_bounds(scenario))
    cell = max(vf.spec.spacings[:2])
    print(f"grid {vf.spec.shape}, planar cell {cell:.3f} m, seed {args.seed}")
    for margin in (float(m) for m in args.margins.split(",")):
        rng = np.random.default_rng(args.seed)
        states = sample_superlevel_set(vf, args.samples, margin, rng, lower, upper)
        result = check_safe_policy(
            vf, states, lambda s: failure.margin_grid(s[:, 0], s[:, 1]),
            args.duration, args.time_step, margin,
        )
        print(result.summary())
        if result.failures:
            bad = result.failed_initial_states
            print(f"   failing states: initial V in [{result.failure_initial_values.min():.3f}, "
                  f"{result.failure_initial_values.max():.3f}], speed in [{bad[:, 3].min():.2f}, "
                  f"{bad[:, 3].max():.2f}] m/s")


if __name__ == "__main__":
    main()
