"""Benchmark: per-step MPC solve time (median, p95, p99, max), SV-MPC vs baseline, h = 10, 20, 40.

    python benchmarks/mpc_solve_time.py [--coarse] [--rollouts N] [--steps N] [--seed S] [--json PATH]

Without ``--coarse`` the scenario's own value grid is loaded from (or computed
into) the cache; ``--coarse`` uses a 25x25x24x12 grid (a few seconds).  The
implementation lives in :mod:`svmpc.control.solve_time_benchmark`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from svmpc.config import load_dubins_scenario
from svmpc.control.solve_time_benchmark import format_benchmark, run_mpc_benchmark

__all__ = ["run_mpc_benchmark", "format_benchmark", "main"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coarse", action="store_true", help="use a 25x25x24x12 value grid")
    parser.add_argument("--rollouts", type=int, default=8)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    from svmpc.safety.dubins_value import compute_dubins_value, load_or_compute_dubins_value

    scenario = load_dubins_scenario()
    if args.coarse:
        grid = dataclasses.replace(scenario.value_grid, shape=(25, 25, 24, 12))
        value_function = compute_dubins_value(dataclasses.replace(scenario, value_grid=grid), progress=False)
    else:
        value_function = load_or_compute_dubins_value(scenario)
    result = run_mpc_benchmark(scenario, value_function, rollouts=args.rollouts, steps=args.steps, seed=args.seed)
    print(format_benchmark(result))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
