"""Benchmark: wall time and peak memory to the converged V on the default grid, and query time.

Run:  .venv/bin/python benchmarks/dubins_value_function.py [--scenario FILE] [--out PATH]
Prints the convergence report, peak resident memory of this process, and the
time of one value-and-gradient query (scalar path) and of a batched query.
The artifact is written to the cache path the main job reuses.
"""

from __future__ import annotations

import argparse
import resource
import time
import timeit

import numpy as np

from svmpc.config import load_dubins_scenario
from svmpc.safety.dubins_value import cached_value_path, compute_dubins_value
from svmpc.safety.value_artifact import save_value_function


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    scenario = load_dubins_scenario(args.scenario)
    start = time.perf_counter()
    vf = compute_dubins_value(scenario, progress=True, report_to=lambda r: print(r.summary()))
    total = time.perf_counter() - start
    path = save_value_function(vf, args.out or cached_value_path(scenario))
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"grid {scenario.value_grid.shape}: converged V in {total:.1f} s wall "
          f"(including JIT compilation), peak RSS {peak_mib:.0f} MiB; saved {path}")
    rng = np.random.default_rng(0)
    spec = vf.spec
    states = rng.uniform(spec.lower, spec.upper, size=(1000, spec.ndim))
    single = [states[i] for i in range(1000)]
    repeats = 20
    elapsed = timeit.timeit(lambda: [vf.value_and_gradient(x) for x in single], number=repeats)
    print(f"value_and_gradient, one state: {1e6 * elapsed / (repeats * 1000):.2f} us per call")
    elapsed = timeit.timeit(lambda: vf.values_and_gradients(states), number=repeats)
    print(f"values_and_gradients, batch of 1000: {1e6 * elapsed / (repeats * 1000):.2f} us per state")


if __name__ == "__main__":
    main()
