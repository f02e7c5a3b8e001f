"""Evidence for the HJ accuracy setting: error against the closed form, and 4D convergence.

1. 1D double integrator braking before a wall (closed-form V_s): max and mean
   |V - V_exact|, the largest optimistic error (V > V_exact: unsafe direction)
   and misclassified nodes, per accuracy scheme and grid size.
2. The shipped Dubins scenario (svmpc/config/scenarios/dubins.toml) on a coarse
   31x31x31x15 grid: does each scheme converge (residual below tolerance before
   the time cap)?

Run:  .venv/bin/python benchmarks/hj_accuracy.py [--skip-dubins]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from svmpc.errors import ConvergenceError
from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid
from svmpc.safety.grid_spec import GridSpec
from svmpc.safety.scenario_value import compute_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.systems import DoubleIntegrator


def double_integrator_table() -> None:
    system = DoubleIntegrator(max_acceleration=1.0, max_speed=2.0, wall=1.0)
    print("double integrator, domain [-2, 2]^2, wall at p = 1, a_max = 1")
    print(f"{'accuracy':<10} {'nodes':>6} {'cell':>6} {'max err':>8} {'mean err':>9} {'optimistic':>11} "
          f"{'misclassified':>13} {'sim. time':>9}")
    for accuracy in ("low", "medium", "high"):
        for n in (41, 81):
            spec = GridSpec((-2.0, -2.0), (2.0, 2.0), (n, n), (False, False), ("p", "v"))
            nodes = spec.node_states()
            values, report = solve_converged_avoid(
                system, spec, system.failure_margin(nodes), ConvergenceSettings(accuracy, 1e-3, 10.0, 0.1),
                progress=False)
            exact = system.analytic_safety_value(nodes)
            interior = nodes[..., 0] < 1.5
            error = (values - exact)[interior]
            mis = int(((values >= 0) != (exact >= 0)).sum())
            print(f"{accuracy:<10} {n:>6} {spec.spacings[0]:6.3f} {np.abs(error).max():8.4f} "
                  f"{np.abs(error).mean():9.5f} {max(error.max(), 0.0):11.2e} {mis:13d} "
                  f"{report.simulated_time:8.2f}s")


def dubins_convergence() -> None:
    scenario = load_shipped("dubins")
    print("\nDubins shipped scenario, coarse grid 31x31x31x15, tolerance 1e-3, cap 12 s simulated")
    for accuracy in ("low", "medium"):
        grid = dataclasses.replace(scenario.value_grid, shape=(31, 31, 31, 15), accuracy=accuracy)
        coarse = dataclasses.replace(scenario, value_grid=grid)
        try:
            compute_value(coarse, progress=False, report_to=lambda r: print(f"  {r.summary()}"))
        except ConvergenceError:
            pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--skip-dubins", action="store_true")
    args = parser.parse_args()
    double_integrator_table()
    if not args.skip_dubins:
        dubins_convergence()


if __name__ == "__main__":
    main()
