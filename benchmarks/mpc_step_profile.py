"""Profile of one SV-MPC / baseline step: Python node calls, plan check and warm start vs CSQP's own C++.

    python benchmarks/mpc_step_profile.py [--rollouts N] [--horizons 20,40] [--seed S]

Times each call of the generic node model's calc/calcDiff (and counts the calcs that were computed,
not skipped as repeats), the controller's plan check, warm-start shift and terminal-margin query,
over closed loops of the shipped ``dubins`` scenario from ``svmpc bench mpc``'s seeded states.  CSQP's C++ (Riccati passes of the
ADMM QP, line search bookkeeping) is the solve time minus the node calls made inside the solve.
Wrapping every call adds about 0.3 us per call.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from svmpc.control import mpc_controller, system_action_model
from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.simulation.closed_loop import run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller, draw_initial_states

TOTALS: dict[str, float] = {}
COUNTS: dict[str, int] = {}
INSIDE_CHECK = [False]


def _timed(cls: type, name: str, key: str) -> None:
    function = getattr(cls, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        out = function(*args, **kwargs)
        label = f"{key} (plan check)" if INSIDE_CHECK[0] and key in ("calc", "computed calc") else key
        TOTALS[label] = TOTALS.get(label, 0.0) + time.perf_counter() - start
        COUNTS[label] = COUNTS.get(label, 0) + 1
        return out

    setattr(cls, name, wrapper)


def _instrument() -> None:
    model = system_action_model.SystemActionModel
    _timed(model, "calc", "calc")
    _timed(model, "calcDiff", "calcDiff")
    _timed(model, "_state_rows", "computed calc")  # runs only when a calc is not a repeat
    controller = mpc_controller.MpcController
    check = controller._check_plan

    def checked(self, *args):
        INSIDE_CHECK[0] = True
        try:
            return check(self, *args)
        finally:
            INSIDE_CHECK[0] = False

    controller._check_plan = checked
    _timed(controller, "_check_plan", "plan check (total)")
    _timed(controller, "_warm_start", "warm start")
    _timed(controller, "_update_terminal_margin", "terminal margin")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=4)
    parser.add_argument("--horizons", default="20,40")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scenario = load_shipped("dubins")
    vf, _ = resolve_value(scenario, None, Path("cache"), log=print)
    starts = draw_initial_states(scenario, vf, args.rollouts, args.seed, level=0.0)
    plant = scenario_plant(scenario)
    _instrument()
    for horizon in (int(h) for h in args.horizons.split(",")):
        for uses_value in (True, False):
            controller = build_controller(scenario, Method(uses_value, horizon), vf)
            run_closed_loop(controller, plant, starts[0], 5)  # warm up
            TOTALS.clear()
            COUNTS.clear()
            records = []
            for x0 in starts:
                records += run_closed_loop(controller, plant, x0, scenario.task.steps).records
            n = len(records)
            solve = 1e3 * sum(r.solve_time for r in records) / n
            step = 1e3 * sum(r.step_time for r in records) / n
            inside = 1e3 * (TOTALS.get("calc", 0.0) + TOTALS.get("calcDiff", 0.0)) / n
            name = "SV-MPC" if uses_value else "baseline"
            print(f"h = {horizon} {name}: {n} steps, mean step {step:.2f} ms, of which solve {solve:.2f} ms "
                  f"(Python node calls {inside:.2f} ms = {100 * inside / solve:.0f}%, CSQP C++ {solve - inside:.2f} ms), "
                  f"QP it. {np.mean([r.qp_iterations for r in records]):.1f}, "
                  f"SQP it. {np.mean([r.sqp_iterations for r in records]):.2f}")
            for key in sorted(TOTALS):
                print(f"    {key:<26} {1e3 * TOTALS[key] / n:7.3f} ms/step  {COUNTS[key] / n:7.1f} calls/step  "
                      f"{1e6 * TOTALS[key] / COUNTS[key]:6.1f} us/call")


if __name__ == "__main__":
    main()
