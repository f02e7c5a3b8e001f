"""The 5-D value (examples/kinematic_car5d.toml) sharded over 1, 2 and 4 forced CPU devices: a table.

Run: python benchmarks/sharded_value.py [--devices 1,2,4] [--scenario F]

Each count runs in a child process started with XLA_FLAGS=--xla_force_host_platform_device_count=N
(JAX reads it at start).  It prints wall time (the whole solve, JIT included), the solver's steps,
the largest difference from the 1-device value, the process's peak RSS, and the bytes XLA's
compiled step holds per device (arguments + temporaries + output, from its memory analysis).
Forced host devices share the machine's cores: on a 2-core machine this measures correctness
and overhead, not speedup.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def child(scenario_path: str, devices: int, out: str) -> None:
    import jax.numpy as jnp
    import numpy as np

    from svmpc.safety.fused_scheme import build_advance
    from svmpc.safety.grid_sharding import grid_sharding
    from svmpc.safety.scenario_value import compute_value, scenario_grid_spec
    from svmpc.scenarios import load_scenario

    scenario = load_scenario(scenario_path)
    start = time.perf_counter()
    value = compute_value(scenario, progress=False, devices=devices)
    wall = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    spec = scenario_grid_spec(scenario)
    margin = np.asarray(scenario.failure.margin_grid(spec.node_states()), dtype=np.float32)
    sharding = grid_sharding(devices, spec.shape)
    advance, _ = build_advance(scenario.system, spec, jnp.asarray(margin), None, scenario.value_grid.accuracy,
                               sharding)
    values = jnp.asarray(margin) if sharding is None else sharding.put(margin)
    analysis = advance.lower(jnp.float32(0), values, jnp.float32(-0.1)).compile().memory_analysis()
    step_bytes = analysis.argument_size_in_bytes + analysis.temp_size_in_bytes + analysis.output_size_in_bytes
    np.save(out, value.values)
    report = value.metadata["convergence"]
    print(json.dumps({"devices": devices, "wall_s": wall, "steps": report["solver_steps"],
                      "converged": report["converged"], "peak_rss": rss, "step_bytes_per_device": step_bytes,
                      "nodes": int(np.prod(spec.shape))}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devices", default="1,2,4")
    parser.add_argument("--scenario", default=str(REPO / "examples" / "kinematic_car5d.toml"))
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.scenario, int(args.child[0]), args.child[1])
        return
    import numpy as np

    rows, reference = [], None
    with tempfile.TemporaryDirectory() as folder:
        for devices in (int(n) for n in args.devices.split(",")):
            out = str(Path(folder) / f"v{devices}.npy")
            env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
                       JAX_PLATFORMS="cpu", PYTHONPATH=str(REPO))
            done = subprocess.run([sys.executable, __file__, "--scenario", args.scenario, "--child", str(devices), out],
                                  env=env, capture_output=True, text=True, check=True)
            row = json.loads(done.stdout.strip().splitlines()[-1])
            values = np.load(out)
            reference = values if reference is None else reference
            row["max_diff"] = float(np.max(np.abs(values - reference)))
            rows.append(row)
    print(f"{Path(args.scenario).name}: {rows[0]['nodes']:,} nodes, {os.cpu_count()} cores")
    print("| devices | wall (s) | steps | converged | max diff from 1 device | peak RSS (MiB) | XLA step per device (MiB) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['devices']} | {r['wall_s']:.1f} | {r['steps']} | {r['converged']} | {r['max_diff']:.1e} | "
              f"{r['peak_rss'] / 2**20:,.0f} | {r['step_bytes_per_device'] / 2**20:,.1f} |")


if __name__ == "__main__":
    main()
