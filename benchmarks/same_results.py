"""Are two results.json files the same run? Equal in every field but the measured times.

    python benchmarks/same_results.py runs/dubins/results.json runs/dubins-cluster/results.json

Timing fields (wall_time_s, solve_ms*, mean_rollout_s, wall_s; the arm study's
solve_time_median_ms and solve_time_p95_ms) are measurements of
the machine, not results, and are left out; everything else (every trial's outcome,
cost, margin, fallback count, QP iterations, the initial states, the config) must be
equal exactly, floats included.  Prints the first differences; exit status 0 when equal.
"""

from __future__ import annotations

import json
import sys
from typing import Any, Iterator

TIMING_KEYS = ("wall_time_s", "solve_ms", "solve_ms_median", "solve_ms_max", "mean_rollout_s", "wall_s",
               "solve_time_median_ms", "solve_time_p95_ms")


def without_timings(data: Any) -> Any:
    """``data`` with every timing field removed, recursively."""
    if isinstance(data, dict):
        return {k: without_timings(v) for k, v in data.items() if k not in TIMING_KEYS}
    if isinstance(data, list):
        return [without_timings(v) for v in data]
    return data


def differences(a: Any, b: Any, where: str = "") -> Iterator[str]:
    """Paths at which ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                yield f"{where}/{key}: only in {'the second' if key not in a else 'the first'}"
            else:
                yield from differences(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from differences(x, y, f"{where}[{i}]")
    elif a != b:
        yield f"{where}: {a!r:.60} != {b!r:.60}"


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    first, second = (without_timings(json.loads(open(path).read())) for path in argv)
    found = list(differences(first, second))
    for line in found[:20]:
        print(line)
    print("same results (timings aside)" if not found else f"{len(found)} difference(s)")
    return 0 if not found else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
