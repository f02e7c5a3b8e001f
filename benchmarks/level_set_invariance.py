"""Is a level set {V >= delta} of a grid value invariant under the safe policy? A sampled look.

The deterministic certificate (``svmpc verify --deterministic``) looks for an invariant union of
grid cells.  The other shape a deterministic certificate could take is a level set of V itself:
{V >= delta} is invariant over one control period if V never falls below delta from it.  This
script samples states just inside the boundary, in the band {delta <= V < delta + width}, applies the
HJ safe policy for one control period on the plant (RK4) and counts the states whose V fell, and by
how much: a level set that loses V at sampled states cannot be certified invariant by any sound
bound.  It also reports the Hamiltonian grad V . f(x, u*) at those states (>= 0 is what a level set's
invariance needs in continuous time).

Run:  .venv/bin/python benchmarks/level_set_invariance.py [--scenario FILE] [--levels 0,0.1,0.2]
      [--samples 4000] [--width 0.01] [--seed 1]
(needs the cached value function: ``svmpc value dubins`` or ``svmpc value --scenario FILE`` first)
"""

from __future__ import annotations

import argparse

import numpy as np

from svmpc.safety.scenario_value import cached_value_path, load_value
from svmpc.safety.superlevel_sampling import sample_superlevel_set
from dubins_bench import load_planar  # benchmarks/dubins_bench.py (run as python benchmarks/NAME.py)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=None, help="planar scenario TOML (default: the shipped dubins)")
    parser.add_argument("--levels", default="0,0.1,0.2")
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--width", type=float, default=0.01, help="band width above each level")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    scenario = load_planar(args.scenario)
    vf = load_value(cached_value_path(scenario), scenario)
    lower, upper = scenario.sampling_box()
    dt = scenario.task.time_step
    print(f"{scenario.name}: grid {tuple(vf.spec.shape)}, one control period of {dt:g} s (RK4, 4 substeps), "
          f"{args.samples} states of each band, seed {args.seed}")
    print("| level | band | V fell in one period | left {V >= level} | largest fall | grad V . f < 0 | "
          "median grad V . f |")
    print("|---|---|---|---|---|---|---|")
    for level in (float(v) for v in args.levels.split(",")):
        rng = np.random.default_rng([args.seed, int(round(level * 1000))])
        x = sample_superlevel_set(vf, args.samples, level, rng, lower, upper, below=level + args.width)
        value, gradient = vf.values_and_gradients(x, extrapolate=True)
        control = vf.safe_controls(x)
        hamiltonian = np.sum(gradient * vf.system.dynamics(x, control), axis=1)
        after = vf.values_at(vf.system.rk4_step(x, control, dt, 4), extrapolate=True)
        fall = value - after
        print(f"| {level:g} | [{level:g}, {level + args.width:g}) | {100 * np.mean(fall > 0):.1f}% | "
              f"{100 * np.mean(after < level):.1f}% | {max(0.0, fall.max()):.4f} | "
              f"{100 * np.mean(hamiltonian < 0):.1f}% | {np.median(hamiltonian):.4f} |")


if __name__ == "__main__":
    main()
