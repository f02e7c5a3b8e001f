"""The referee over every shipped planar scenario: 1,000 SV-MPC rollouts each, from the certified set.

    python benchmarks/referee_campaign.py --out runs/referee            # run, then print the table
    python benchmarks/referee_campaign.py --out runs/referee --summary  # only print the table of a finished run

For every scenario (default: each ``examples/*.toml`` with a ``[system]`` table and no ``[mover]``; an agent's
file has no corners, its own runs are in docs/results.md) it runs ``svmpc verify`` (the certified level delta,
cached with the value) and then ``svmpc study --no-baseline --horizons 20`` three times: 600 starts uniform in
{V >= delta}, 200 in the boundary band {delta <= V < delta + 0.1} and 200 within delta + 0.25 of an obstacle's
corner, seed 0.  The referee judges l along the plant's continuous path (RK4 dense output).  The table has,
per scenario and kind of start, the successes (by the samples), the referee's collisions and smallest
clearance, and the closed-loop bound of the uniform starts (0 of N: eps = epsilon_bound(N, 0, 1e-6)).
Each run writes OUT/NAME.STARTS/ (results.json, table.md, rollouts.png) and OUT/NAME.*.log; a finished
one is skipped when the command is run again.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STARTS = (("uniform", 600), ("band", 200), ("corner", 200))


def shipped_scenarios() -> list[Path]:
    """The planar files of examples/ without a moving agent."""
    chosen = []
    for path in sorted((ROOT / "examples").glob("*.toml")):
        data = tomllib.loads(path.read_text())
        if "system" in data and "mover" not in data:
            chosen.append(path)
    return chosen


def _svmpc(args: list[str], log: Path) -> int:
    command = [sys.executable, "-c", "import sys; sys.argv[0] = 'svmpc'; from svmpc.cli import main; main()", *args]
    with log.open("w") as out:
        return subprocess.run(command, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT).returncode


def run(scenarios: list[Path], out: Path, cache: Path, workers: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for path in scenarios:
        name = path.stem
        if not all((out / f"{name}.{kind}" / "results.json").exists() for kind, _ in STARTS):
            print(f"{name}: verify", flush=True)
            if _svmpc(["verify", "--scenario", str(path), "--cache", str(cache)], out / f"{name}.verify.log"):
                print(f"{name}: verify failed (see {out / f'{name}.verify.log'})", flush=True)
                continue
        for kind, trials in STARTS:
            target = out / f"{name}.{kind}"
            if (target / "results.json").exists():
                continue
            print(f"{name}: {trials} {kind} starts", flush=True)
            status = _svmpc(["study", "--scenario", str(path), "--trials", str(trials), "--starts", kind,
                             "--horizons", "20", "--workers", str(workers), "--no-baseline", "--cache", str(cache),
                             "--out", str(target)], out / f"{name}.{kind}.log")
            if status:
                print(f"{name}: study failed (see {out / f'{name}.{kind}.log'})", flush=True)


def summary(scenarios: list[Path], out: Path) -> str:
    lines = ["| scenario | certified set | starts | SV-MPC success | referee: collisions / min clearance (m) | "
             "closed-loop eps (1 - 1e-6) |", "|---|---|---|---|---|---|"]
    total = collisions = 0
    for path in scenarios:
        for kind, _ in STARTS:
            results = out / f"{path.stem}.{kind}" / "results.json"
            if not results.exists():
                lines.append(f"| `{path.stem}` | - | {kind} | not run | - | - |")
                continue
            data = json.loads(results.read_text())
            row = next(r for r in data["table"] if r["uses_value_function"])
            level = data["initial_states_from"].split("}")[0].split("{")[-1]
            eps = row.get("closed_loop_eps_bound")
            total += row["trials"]
            collisions += row["referee_collisions"] or 0
            lines.append(f"| `{path.stem}` | {{{level}}} | {kind} | {row['successes']}/{row['trials']} | "
                         f"{row['referee_collisions']} / {row['referee_min_margin']:+.4f} | "
                         f"{'-' if eps is None or kind != 'uniform' else f'{eps:.3f}'} |")
    lines.append(f"\n{total} SV-MPC rollouts, {collisions} referee collisions.")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/referee"))
    parser.add_argument("--cache", type=Path, default=Path("cache"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scenario", action="append", type=Path, help="a scenario file (repeatable; default: all)")
    parser.add_argument("--summary", action="store_true", help="only print the table of the runs in --out")
    args = parser.parse_args()
    scenarios = [p.resolve() for p in args.scenario] if args.scenario else shipped_scenarios()
    if not args.summary:
        run(scenarios, args.out.resolve(), args.cache.resolve(), args.workers)
    print(summary(scenarios, args.out))


if __name__ == "__main__":
    main()
