"""Are two arm studies' results.json the same run? Every trial's outcome, cost and counts, exactly.

    python benchmarks/same_arm_study.py BEFORE/results.json AFTER/results.json

Compares, per method and trial, every field but the solve times (measurements of the machine) and
the scenario's own description (a renamed or reformatted file describes itself differently); the
initial states must be equal bit for bit.  Prints the differing fields (at most 20) and a summary;
exit status 0 when equal.
"""

from __future__ import annotations

import json
import sys

TIMING_KEYS = {"solve_times", "solve_ms", "solve_ms_median", "solve_ms_p95", "solve_median_ms", "solve_p95_ms"}


def _strip(data):
    if isinstance(data, dict):
        return {k: _strip(v) for k, v in data.items() if k not in TIMING_KEYS and not k.startswith("solve")}
    if isinstance(data, list):
        return [_strip(v) for v in data]
    return data


def main() -> int:
    before, after = (json.load(open(path)) for path in sys.argv[1:3])
    problems = []
    if before["initial_states"] != after["initial_states"]:
        problems.append("initial_states differ")
    for key in ("summaries", "trials", "paired_cost_vs_braking", "braking_torque_margin_min_Nm",
                "braking_box_margin_min_rad_s2"):
        a, b = _strip(before.get(key)), _strip(after.get(key))
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict):
                for name in sorted(set(a) | set(b)):
                    if a.get(name) != b.get(name):
                        problems.append(f"{key}/{name} differs")
            else:
                problems.append(f"{key} differs")
    trials = sum(len(v) for v in after["trials"].values())
    for line in problems[:20]:
        print(line)
    print(f"{'same' if not problems else 'DIFFERENT'}: {trials} trials over {len(after['trials'])} methods "
          f"(solve times aside)")
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
