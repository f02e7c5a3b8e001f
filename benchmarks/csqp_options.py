"""Benchmark: SV-MPC with the previous CSQP options against the current defaults, paired in one process.

    python benchmarks/csqp_options.py [--rollouts N] [--steps N] [--horizons 20,40] [--seed S]
        [--budget-ms B] [--ablate]

"previous" is main before issue 17 (KKT tolerance 1e-4, rho checked and adapted every 25 ADMM
iterations by a factor 5, value row x10); "current" is :class:`svmpc.control.MpcSettings`' defaults;
with ``--budget-ms`` a third controller runs the current options in real-time mode.  Each start
state (``svmpc bench mpc``'s) is run by every controller in turn, so machine load hits them alike.
The scenario is the shipped ``dubins`` (svmpc/config/scenarios/dubins.toml) with its cached value.
Printed per controller: solve wall ms median / p99 / max, CPU ms per whole step (median / p99),
mean QP and SQP iterations per step, rejected plans, budget hits, failures and mean closed-loop cost.
With ``--ablate`` the controllers are instead the current defaults with one previous option at a time
(which option changes the rejected plans?).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.scenario_study import Method, build_controller

from dubins_bench import dubins_bench  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)

PREVIOUS = {"termination_tolerance": 1e-4, "rho_update_interval": 25, "adaptive_rho_tolerance": 5,
            "value_scale": 10.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=0)
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget-ms", type=float, default=0.0)
    parser.add_argument("--ablate", action="store_true", help="current options with one previous option each")
    args = parser.parse_args()
    bench = dubins_bench(args.rollouts, args.seed, args.steps)
    scenario, vf, steps, starts, plant, cost = (bench.scenario, bench.vf, bench.steps, bench.starts, bench.plant,
                                                bench.cost)
    for horizon in (int(h) for h in args.horizons.split(",")):
        current = build_controller(scenario, Method(True, horizon), vf)
        controllers = {"previous": current.with_settings(**PREVIOUS), "current": current}
        if args.ablate:
            rho = {key: PREVIOUS[key] for key in ("rho_update_interval", "adaptive_rho_tolerance")}
            controllers["current, KKT 1e-4"] = current.with_settings(
                termination_tolerance=PREVIOUS["termination_tolerance"])
            controllers["current, rho 25 / 5"] = current.with_settings(**rho)
            controllers["current, value row x10"] = current.with_settings(value_scale=PREVIOUS["value_scale"])
        if args.budget_ms > 0:
            controllers[f"current, {args.budget_ms:g} ms budget"] = current.with_settings(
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
        for name, rollouts in runs.items():
            records = [r for rollout in rollouts for r in rollout.records]
            solve = 1e3 * np.array([r.solve_time for r in records])
            step_cpu = 1e3 * cpu[name] / len(records)
            print(f"h={horizon:<3} {name:<28} solve ms {np.median(solve):6.2f} / {np.percentile(solve, 99):6.2f} / "
                  f"{solve.max():6.2f}  CPU ms/step {step_cpu:6.2f}  QP it. {np.mean([r.qp_iterations for r in records]):6.1f}"
                  f"  SQP it. {np.mean([r.sqp_iterations for r in records]):4.2f}"
                  f"  rejected {sum(r.used_fallback for r in records):4d}/{len(records)}"
                  f"  budget hits {sum(r.budget_hit for r in records):4d}"
                  f"  failures {sum(r.failed for r in rollouts)}  cost {np.mean([r.cost for r in rollouts]):.4f}")


if __name__ == "__main__":
    main()
