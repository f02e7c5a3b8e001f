"""Benchmark: wall time and peak memory to the converged V on the default grid, and query time.

Run:  .venv/bin/python benchmarks/dubins_value_function.py [--scenario FILE] [--out PATH] [--peer-seconds S]
Prints the convergence report, peak resident memory of this process, and the
time of one value-and-gradient query (scalar path) and of a batched query.
The artifact is written to the cache path the main job reuses.  Then, as a
peer in the same run, it times hj_reachability's own step against the fused
kernel over the first S simulated seconds (default 0.3) on the same grid and
prints the largest difference of their results.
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
    parser.add_argument("--peer-seconds", type=float, default=0.3)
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
    if args.peer_seconds > 0:
        compare_kernels(scenario, args.peer_seconds)


def compare_kernels(scenario, seconds: float) -> None:
    """ms per step of hj_reachability's step and of the fused kernel over ``seconds`` simulated (after JIT)."""
    import jax.numpy as jnp

    from svmpc.safety.converged_solve import ConvergenceSettings, _advance_function
    from svmpc.safety.dubins_value import dubins_grid_spec
    from svmpc.systems.dubins_car import DubinsCar
    from svmpc.systems.planar_failure_set import PlanarFailureSet

    spec = dubins_grid_spec(scenario)
    nodes = spec.node_states()
    margin = PlanarFailureSet.from_scenario(scenario).margin_grid(nodes[..., 0], nodes[..., 1])
    target = jnp.asarray(margin, dtype=jnp.float32)
    system = DubinsCar(scenario.vehicle)
    results = {}
    for kernel in ("hj_reachability", "fused"):
        advance = _advance_function(system, spec, target, ConvergenceSettings(kernel=kernel), None)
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
