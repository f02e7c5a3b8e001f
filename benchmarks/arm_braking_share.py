"""Share of the iiwa's state box in the braking set {V_b >= 0}, braking at the full box and at 0.8 of it.

Usage: python benchmarks/arm_braking_share.py [--samples N] [--seed S]
(default 20,000 uniform samples of ArmSafetySpec's state box, seed 0): what the braking share of the
acceleration box (docs/arms.md, "the coffee") costs in safe-set volume.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
from svmpc.scenarios.shipped import load_shipped
from svmpc.scenarios.arm_setup import build_arm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    kuka = load_shipped("kuka-paper")
    spec = ArmSafetySpec.from_scenario(kuka, build_arm(kuka))
    lo, hi = (np.asarray(b) for b in spec.state_box())
    states = np.random.default_rng(args.seed).uniform(lo, hi, (args.samples, lo.size))
    for beta in (1.0, 0.8):
        scenario = dataclasses.replace(kuka, braking_fraction=beta)
        value = BrakingValueFunction.from_scenario(scenario)
        inside = np.mean([value.value(x) >= 0.0 for x in states])
        print(f"braking at {beta:g} of the box: {100 * inside:.2f}% of the state box in {{V_b >= 0}}")


if __name__ == "__main__":
    main()
