"""Benchmark: wall time and peak memory to the converged V on the default grid, and query time.

Run:  .venv/bin/python benchmarks/dubins_value_function.py [--scenario FILE] [--out PATH] [--peer-seconds S]
``--scenario`` is a planar scenario file (default: the shipped ``dubins``,
svmpc/config/scenarios/dubins.toml).  Prints the convergence report, peak
resident memory of this process, and the time of one value-and-gradient query
(scalar path) and of a batched query.  The artifact is written to the cache
path the main job reuses (``svmpc value dubins``'s).  Then, as a peer in the
same run, it times hj_reachability's own step against the fused kernel over the
first S simulated seconds (default 0.3) on the same grid (the scenario's own
system and failure margin) and prints the largest difference of their results.
"""

from __future__ import annotations

import argparse
import resource
import time
import timeit

import numpy as np

from svmpc.safety.scenario_value import cached_value_path, compute_value
from svmpc.safety.value_artifact import save_value_function
from dubins_bench import load_planar  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=None, help="planar scenario TOML (default: the shipped dubins)")
    parser.add_argument("--out", default=None)
    parser.add_argument("--peer-seconds", type=float, default=0.3)
    args = parser.parse_args()
    scenario = load_planar(args.scenario)
    start = time.perf_counter()
    vf = compute_value(scenario, progress=True, report_to=lambda r: print(r.summary()))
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
    if args.peer_seconds > 0:
        compare_kernels(scenario, args.peer_seconds)


def compare_kernels(scenario, seconds: float) -> None:
    """ms per step of hj_reachability's step and of the fused kernel over ``seconds`` simulated (after JIT).

    Both run the scenario's own system (``scenario.system``) from its failure margin l on the value grid.
    """
    import jax.numpy as jnp

    from svmpc.safety.converged_solve import ConvergenceSettings, _advance_function
    from svmpc.safety.scenario_value import scenario_grid_spec

    spec = scenario_grid_spec(scenario)
    nodes = spec.node_states()
    target = jnp.asarray(scenario.failure.margin_grid(nodes), dtype=jnp.float32)
    system = scenario.system
    disturbance = scenario.disturbance if scenario.robust else None
    accuracy = scenario.value_grid.accuracy
    results = {}
    for kernel in ("hj_reachability", "fused"):
        advance = _advance_function(system, spec, target, ConvergenceSettings(accuracy=accuracy, kernel=kernel),
                                    disturbance)
        advance(jnp.float32(0.0), target, jnp.float32(-0.01))[0].block_until_ready()  # compile
        start = time.perf_counter()
        values, steps = advance(jnp.float32(0.0), target, jnp.float32(-seconds))
        values.block_until_ready()
        elapsed = time.perf_counter() - start
        results[kernel] = values
        print(f"kernel {kernel}: {int(steps)} steps over {seconds:g} s simulated, "
              f"{1e3 * elapsed / int(steps):.1f} ms per step")
    difference = float(jnp.max(jnp.abs(results["fused"] - results["hj_reachability"])))
    print(f"max |V_fused - V_hj| after {seconds:g} s simulated: {difference:.2e}")


if __name__ == "__main__":
    main()
