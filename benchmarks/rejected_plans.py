"""Benchmark: SV-MPC's rejected plans with CSQP's line searches and cold-start budgets, paired in one process.

    python benchmarks/rejected_plans.py [--rollouts N] [--steps N] [--horizons 20,40] [--seed S] [--json PATH]

A plan is rejected when its worst dynamics gap or unscaled row violation exceeds the scenario's
constraint tolerance (the fallback then acts).  Controllers, each from :class:`svmpc.control.MpcSettings`'
defaults with one change: "current" (the defaults: merit line search, 10 SQP iterations on a cold
start, a cold start after a rejected plan), "filter" (CSQP's own filter line search), "cold 3" (3 SQP
iterations on a cold start too), "no restart" (the rejected plan, shifted, is the next warm start) and
"previous" (all three: main before this change); with ``--variants``, also "sqp 2", "rti" (one SQP
iteration a step), "admm" (CSQP's own ADMM QP in place of the default interior-point QP), "cold qp" (every
interior-point QP from its cold start, MpcSettings.qp_warm_start = False), "qp 100" (ADMM, at most 100
iterations a QP) and "rti qp 100".  Each start state (``svmpc bench mpc``'s) is run
by every controller in turn.  The scenario is the shipped ``dubins`` with its cached value.

Printed per controller: rejected plans, of which in the first 3 steps of a rollout (after the cold
start), whose worst violation is a row of node 1 (x_1's position is x_0's Euler step: no control
moves it, so no solver can repair it) or a dynamics gap; failures (the plant's l < 0), the mean
closed-loop cost and its change against "current", QP iterations per step (mean, 99th percentile, max:
a step's time is about proportional to them) and SQP iterations per step.  The counts do not depend on
machine load; no times are printed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.control import MpcController
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.studies.scenario_study import Method, build_controller

from dubins_bench import dubins_bench  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)

VARIANTS: dict[str, dict[str, Any]] = {
    "current": {},
    "filter": {"line_search": "filter"},
    "cold 3": {"cold_start_sqp_iterations": 3},
    "no restart": {"restart_after_rejection": False},
    "previous": {"line_search": "filter", "cold_start_sqp_iterations": 3, "restart_after_rejection": False},
    "sqp 2": {"max_sqp_iterations": 2},
    "rti": {"max_sqp_iterations": 1},  # real-time iteration: one SQP iteration a step, the plan check behind it
    # ADMM iteration caps (on CSQP's ADMM QP)
    "qp 100": {"qp_solver": "admm", "max_qp_iterations": 100},
    "rti qp 100": {"qp_solver": "admm", "max_sqp_iterations": 1, "max_qp_iterations": 100},
    "sqp 2 qp 100": {"qp_solver": "admm", "max_sqp_iterations": 2, "max_qp_iterations": 100},
    "qp 50": {"qp_solver": "admm", "max_qp_iterations": 50},
    "admm": {"qp_solver": "admm"},  # CSQP's own ADMM QP (the default before the interior-point QP)
    "cold qp": {"qp_warm_start": False},  # every interior-point QP from its cold start
}
DEFAULT_VARIANTS = "current,filter,cold 3,no restart,previous"


class _Classified:
    """A controller whose rejected plans are sorted by where their worst violation is (on a probe's models)."""

    def __init__(self, controller: MpcController, probe: MpcController):
        self.controller, self.probe = controller, probe
        self.kinds: dict[str, int] = {"node-1 row": 0, "dynamics gap": 0, "other row": 0, "no plan": 0}

    @property
    def records(self) -> list:
        return self.controller.records

    def reset(self) -> None:
        self.controller.reset()

    def step(self, state: Any) -> tuple[np.ndarray, Any]:
        control, record = self.controller.step(state)
        if record.used_fallback:
            self.kinds[self._kind(record)] += 1
        return control, record

    def _kind(self, record: Any) -> str:
        try:  # the solver's last iterate: the rejected plan
            xs, us = np.array(self.controller.solver.xs), np.array(self.controller.solver.us)
        except Exception:  # noqa: BLE001
            return "no plan"
        if record.terminal_margin is None or not (np.all(np.isfinite(xs)) and np.all(np.isfinite(us))):
            return "no plan"
        probe = self.probe
        probe.builder.set_value_margin(probe.models, record.terminal_margin)
        probe.problem.x0 = xs[0]
        probe.problem.calc(list(xs), list(us))
        datas = [*probe.problem.runningDatas, probe.problem.terminalData]
        models = [*probe.models.running, probe.models.terminal]
        worst, kind = 0.0, "dynamics gap"
        for k, (model, data) in enumerate(zip(models, datas)):
            if k < len(models) - 1:
                gap = float(np.max(np.abs(np.asarray(data.xnext) - xs[k + 1])))
                if gap > worst:
                    worst, kind = gap, "dynamics gap"
            g = np.asarray(data.g, dtype=float).reshape(-1)
            if g.size:
                excess = np.maximum(np.asarray(model.g_lb) - g, g - np.asarray(model.g_ub)) / probe.models.row_scales[k]
                if float(np.max(excess)) > worst:
                    worst, kind = float(np.max(excess)), "node-1 row" if k == 1 else "other row"
        return kind


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=32)
    parser.add_argument("--steps", type=int, default=0, help="steps per rollout (0: the task's 200)")
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--variants", default=DEFAULT_VARIANTS,
                        help=f"comma separated, 'current' first or added (of: {', '.join(VARIANTS)})")
    args = parser.parse_args()
    chosen = ["current"] + [v for v in args.variants.split(",") if v != "current"]
    unknown = [v for v in chosen if v not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}")
    if args.rollouts < 1 or args.steps < 0:
        parser.error("--rollouts must be >= 1 and --steps >= 0")
    bench = dubins_bench(args.rollouts, args.seed, args.steps)
    scenario, vf, steps, starts, plant, cost = (bench.scenario, bench.vf, bench.steps, bench.starts, bench.plant,
                                                bench.cost)
    result: dict[str, Any] = {"rollouts": args.rollouts, "steps": steps, "seed": args.seed, "horizons": {}}
    print(f"{'h':>3} {'controller':<11} {'rejected':>9} {'steps 0-2':>9} {'node 1':>7} {'gap':>5} {'other':>6} "
          f"{'fails':>5} {'mean cost':>10} {'vs current':>10} {'QP/step mean/p99/max':>21} {'SQP/step':>8}")
    for horizon in (int(h) for h in args.horizons.split(",")):
        reference = build_controller(scenario, Method(True, horizon), vf)
        controllers = {name: _Classified(reference.with_settings(**changes), reference.with_settings(**changes))
                       for name, changes in ((v, VARIANTS[v]) for v in chosen)}
        done: dict[str, list] = {name: [] for name in controllers}
        for x0 in starts:
            for name, controller in controllers.items():
                done[name].append(run_closed_loop(controller, plant, x0, steps, running_cost=cost))
        entry: dict[str, Any] = {}
        for name, rollouts in done.items():
            records = [r for rollout in rollouts for r in rollout.records]
            entry[name] = {
                "rejected": sum(r.used_fallback for r in records),
                "rejected_first_steps": sum(r.used_fallback for rollout in rollouts for r in rollout.records[:3]),
                **{k.replace(" ", "_").replace("-", "_"): v for k, v in controllers[name].kinds.items()},
                "failures": sum(1 for r in rollouts if r.failed),
                "mean_cost": float(np.mean([r.cost for r in rollouts])),
                "qp_per_step": float(np.mean([r.qp_iterations for r in records])),
                "qp_per_step_p99": float(np.percentile([r.qp_iterations for r in records], 99)),
                "qp_per_step_max": int(max(r.qp_iterations for r in records)),
                "sqp_per_step": float(np.mean([r.sqp_iterations for r in records])),
            }
        base = entry["current"]["mean_cost"]
        for name, s in entry.items():
            print(f"{horizon:>3} {name:<11} {s['rejected']:>9d} {s['rejected_first_steps']:>9d} {s['node_1_row']:>7d} "
                  f"{s['dynamics_gap']:>5d} {s['other_row'] + s['no_plan']:>6d} {s['failures']:>5d} "
                  f"{s['mean_cost']:>10.4f} {100 * (s['mean_cost'] / base - 1):>+9.2f}% "
                  f"{s['qp_per_step']:>8.1f} / {s['qp_per_step_p99']:>5.0f} / {s['qp_per_step_max']:>4d} "
                  f"{s['sqp_per_step']:>8.2f}")
        result["horizons"][str(horizon)] = entry
    if args.json is not None:
        from svmpc.atomic_files import write_text_atomic

        write_text_atomic(args.json, json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
