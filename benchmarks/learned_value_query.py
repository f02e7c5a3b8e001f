"""Time the learned arm value's queries: single-state (the MPC's hot path) and batched.

Usage: python benchmarks/learned_value_query.py [--checkpoint DIR]
Prints median microseconds per value_and_gradient call and per batched state.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.safety.learned.learned_value_function import LearnedValueFunction


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--checkpoint", default=None)
    args = parser.parse_args()
    scenario = load_kuka_scenario()
    vf = LearnedValueFunction.load(scenario, path=args.checkpoint, delta=0.0)
    lo, hi = vf.spec.state_box()
    states = np.random.default_rng(0).uniform(lo, hi, size=(2000, 12))
    times = []
    for x in states:
        t0 = time.perf_counter()
        vf.value_and_gradient(x)
        times.append(time.perf_counter() - t0)
    print(f"single-state value_and_gradient (numpy + pinocchio FK): median {1e6 * np.median(times):.1f} us, "
          f"p95 {1e6 * np.percentile(times, 95):.1f} us")
    vf.batch_value_and_gradient(states)
    t0 = time.perf_counter()
    for _ in range(10):
        vf.batch_value_and_gradient(states)
    per_state = (time.perf_counter() - t0) / (10 * len(states))
    print(f"batched (JAX, 2000 states): {1e6 * per_state:.2f} us per state")


if __name__ == "__main__":
    main()
