"""Benchmark: SV-MPC with Python node models against the compiled (native) ones, paired in one process.

    python benchmarks/native_nodes.py [--rollouts N] [--steps N] [--horizons 20,40] [--seed S]
        [--baseline] [--budget-ms B] [--json FILE]

The same controller (the shipped ``dubins`` scenario, svmpc/config/scenarios/dubins.toml, its grid
value and CSQP options) is built twice, with
``[mpc] node_backend = "python"`` and ``"native"`` (svmpc.control.node_backend), and each seeded
start state (``svmpc bench mpc``'s) is run by both in turn, so machine load hits them alike.
Printed per backend: solve wall ms median / p99 / max, whole-step ms median / p99, the share of
steps over the 10 ms control period, CPU ms per step, mean QP and SQP iterations, rejected plans,
failures, mean closed-loop cost, and the median/p99 ratio python / native.  ``--baseline`` runs the
baseline MPC (no value row) instead of SV-MPC; ``--budget-ms B`` adds the native controller in
real-time mode (``MpcSettings.time_budget``, budget hits counted).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.scenario_study import Method, build_controller

from dubins_bench import dubins_bench  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)

BACKENDS = ("python", "native")


def with_backend(scenario, backend: str):
    """``scenario`` with its ``[mpc] node_backend`` forced to ``backend``."""
    return dataclasses.replace(scenario, mpc=dataclasses.replace(scenario.mpc, node_backend=backend))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=0)
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", action="store_true", help="the baseline MPC instead of SV-MPC")
    parser.add_argument("--budget-ms", type=float, default=0.0, help="also run native with this time budget")
    parser.add_argument("--json", type=Path, default=None, help="write the per-step solve times here")
    args = parser.parse_args()
    bench = dubins_bench(args.rollouts, args.seed, args.steps)
    scenario, vf, steps, starts, plant, cost = (bench.scenario, bench.vf, bench.steps, bench.starts, bench.plant,
                                                bench.cost)
    out: dict[str, dict[str, list[float]]] = {}
    for horizon in (int(h) for h in args.horizons.split(",")):
        method = Method(not args.baseline, horizon)
        controllers = {
            backend: build_controller(with_backend(scenario, backend), method, vf) for backend in BACKENDS}
        if args.budget_ms > 0:
            native = controllers["native"]
            controllers[f"native, {args.budget_ms:g} ms budget"] = native.with_settings(
                time_budget=args.budget_ms / 1e3)
        for controller in controllers.values():  # warm up (first calls compile) before timing
            run_closed_loop(controller, plant, starts[0], 5)
        runs = {name: [] for name in controllers}
        cpu = {name: 0.0 for name in controllers}
        for x0 in starts:
            for name, controller in controllers.items():
                start = time.process_time()
                runs[name].append(run_closed_loop(controller, plant, x0, steps, running_cost=cost))
                cpu[name] += time.process_time() - start
        medians = {}
        for name, rollouts in runs.items():
            records = [r for rollout in rollouts for r in rollout.records]
            solve = 1e3 * np.array([r.solve_time for r in records])
            step = 1e3 * np.array([r.step_time for r in records])
            medians[name] = (np.median(solve), np.percentile(solve, 99))
            out[f"h={horizon} {name}"] = {"solve_ms": solve.tolist(), "step_ms": step.tolist()}
            print(f"h={horizon:<3} {name:<22} solve ms {np.median(solve):6.2f} / {np.percentile(solve, 99):6.2f} / "
                  f"{solve.max():6.2f}  step ms {np.median(step):6.2f} / {np.percentile(step, 99):6.2f}"
                  f"  >10 ms {100 * np.mean(step > 10.0):5.1f} %  CPU ms/step {1e3 * cpu[name] / len(records):6.2f}"
                  f"  QP it. {np.mean([r.qp_iterations for r in records]):6.1f}"
                  f"  SQP it. {np.mean([r.sqp_iterations for r in records]):4.2f}"
                  f"  rejected {sum(r.used_fallback for r in records):4d}/{len(records)}"
                  f"  budget hits {sum(r.budget_hit for r in records):4d}  failures {sum(r.failed for r in rollouts)}  cost {np.mean([r.cost for r in rollouts]):.4f}",
                  flush=True)
        (pm, p99), (nm, n99) = medians["python"], medians["native"]
        print(f"h={horizon:<3} python / native: median {pm / nm:.2f}x, p99 {p99 / n99:.2f}x", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps({"seed": args.seed, "rollouts": args.rollouts, "runs": out}))


if __name__ == "__main__":
    main()
