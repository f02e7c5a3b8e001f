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
import dataclasses
import time
from pathlib import Path

import numpy as np

from svmpc.control import MpcController
from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller, draw_initial_states, goal_distance_cost

PREVIOUS = {"termination_tolerance": 1e-4, "rho_update_interval": 25, "adaptive_rho_tolerance": 5,
            "value_scale": 10.0}


def _with(controller: MpcController, **changes) -> MpcController:
    """The same controller with other settings (rebuilt so the value row's scale takes effect)."""
    settings = dataclasses.replace(controller.settings, **changes)
    return MpcController(controller.builder, controller.task, settings, controller.value_function)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=0)
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget-ms", type=float, default=0.0)
    parser.add_argument("--ablate", action="store_true", help="current options with one previous option each")
    args = parser.parse_args()
    scenario = load_shipped("dubins")
    vf, _ = resolve_value(scenario, None, Path("cache"), log=print)
    steps = args.steps or scenario.task.steps
    starts = draw_initial_states(scenario, vf, args.rollouts, args.seed, level=0.0)
    plant = scenario_plant(scenario)
    cost = goal_distance_cost(scenario)
    for horizon in (int(h) for h in args.horizons.split(",")):
        current = build_controller(scenario, Method(True, horizon), vf)
        controllers = {"previous": _with(current, **PREVIOUS), "current": current}
        if args.ablate:
            rho = {key: PREVIOUS[key] for key in ("rho_update_interval", "adaptive_rho_tolerance")}
            controllers["current, KKT 1e-4"] = _with(current, termination_tolerance=PREVIOUS["termination_tolerance"])
            controllers["current, rho 25 / 5"] = _with(current, **rho)
            controllers["current, value row x10"] = _with(current, value_scale=PREVIOUS["value_scale"])
        if args.budget_ms > 0:
            controllers[f"current, {args.budget_ms:g} ms budget"] = _with(current, time_budget=args.budget_ms / 1e3)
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
