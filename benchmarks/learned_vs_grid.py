"""A learned value of the Dubins car (DeepReach by the HJ residual) against its grid value.

    python benchmarks/learned_vs_grid.py [--minutes 3] [--seed 0] [--samples 200000] [--verify]

Trains a small SIREN value on this machine, then prints, on uniform states of the
sampling box (seeded), the agreement of {V_learned >= 0} with the grid's {V >= 0}:
sign agreement, IoU, false-safe share (learned safe, grid unsafe) and false-unsafe
share, against the baseline V = l(x).  ``--verify`` also runs the scenario-approach
verification of the learned value alone on the study's plant (RK4, its own policy).
The car is the shipped ``dubins`` scenario (svmpc/config/scenarios/dubins.toml).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from svmpc.safety.learned.training import TrainingConfig
from svmpc.safety.scenario_value import resolve_value
from svmpc.scenarios.shipped import load_shipped
from svmpc.studies.learned_grid_comparison import compare_with_grid, train_scenario_value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--samples", type=int, default=200_000)
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--horizon", type=float, default=1.5, help="time-to-go T of V(x, T), s")
    parser.add_argument("--max-iterations", type=int, default=None)
    parser.add_argument("--cache", type=Path, default=Path("cache"), help="grid value cache (computed if missing)")
    parser.add_argument("--verify", action="store_true")
    args = parser.parse_args()
    scenario = load_shipped("dubins")
    config = TrainingConfig(minutes=args.minutes, seed=args.seed, width=args.width, horizon=args.horizon,
                            max_iterations=args.max_iterations, final_learning_rate=1e-5)
    start = time.perf_counter()
    vf, result = train_scenario_value(scenario, config)
    print(f"trained {result.iterations} iterations in {result.seconds:.0f} s (seed {args.seed}, width {args.width}, "
          f"T = {args.horizon:g} s); final losses {result.final_losses}")
    print(f"change V(., T) - V(., T - 0.1): {result.time_level_change}")
    grid, _ = resolve_value(scenario, None, args.cache, log=print)
    rows = compare_with_grid(vf, scenario, grid, args.samples, args.seed)
    print(f"{args.samples} uniform states of the sampling box (seed {args.seed}); grid safe share "
          f"{100 * rows['learned'].grid_safe:.2f}%")
    print("| value | sign agreement | IoU of {V >= 0} | false safe | false unsafe |")
    print("|---|---|---|---|---|")
    for name, row in rows.items():
        print(row.line(name))
    if args.verify:
        from svmpc.safety.learned.verification import verify_alone

        record = verify_alone(vf, scenario.system, scenario.failure.margin_grid, scenario, scenario.task.steps,
                              scenario.task.time_step, "python benchmarks/learned_vs_grid.py --verify",
                              seed=args.seed)
        print(f"verification alone: calibration {record.calibration_violations} of {record.calibration_samples} "
              f"failed; {record.describe('{V >= delta}')}; level {record.level}; rounds {list(record.round_log)}")
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
