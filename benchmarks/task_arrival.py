"""Do landmark commands finish?  Arrival share, time to arrive and collisions, with and without the route.

For each shipped map (the default Dubins map, the shipped ``dubins`` scenario,
and the dead-end map), TRIALS
seeded commands "go to the A" or "go to the A, then the B" between random
landmarks (those outside the failure set), each from a random start state of
{V_s >= 0} (the study's sampler), go through the real landmark planner and run
with SV-MPC (horizon 20) until done (arrived: within the waypoint radius of the
goal at <= 0.1 m/s) or the task's timeout (30 s), once with the route planner
and once without (the same command and start).  ``--methods`` adds the
baseline.

Run:  python benchmarks/task_arrival.py [--trials 100] [--seed 0] [--workers 2] [--out runs/task-arrival]
(needs the value functions: svmpc value dubins; svmpc value --scenario svmpc/config/scenarios/dubins_dead_end.toml)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

MAPS = ("default", "dead_end")
_WORKER: dict[str, Any] = {}


def load_map(name: str, cache: Path):
    """The scenario and value function of a shipped map."""
    from svmpc.safety.scenario_value import resolve_value

    if name == "default":
        from svmpc.scenarios.shipped import load_shipped

        scenario = load_shipped("dubins")
    else:
        from svmpc.config.toml_fields import shipped_scenario_path
        from svmpc.scenarios import load_scenario

        scenario = load_scenario(shipped_scenario_path("dubins_dead_end.toml"))
    vf, _ = resolve_value(scenario, None, cache, progress=False, log=lambda _: None)
    return scenario, vf


def draw_commands(scenario, vf, trials: int, seed: int) -> list[dict[str, Any]]:
    """Seeded (command, start) pairs: one or two distinct landmarks outside the failure set."""
    from svmpc.studies.scenario_study import draw_initial_states

    rng = np.random.default_rng(seed)
    a0, a1 = scenario.system.position_axes
    names = []
    for name, (x, y) in sorted(scenario.landmark_positions().items()):
        state = np.zeros(scenario.system.state_dim)
        state[a0], state[a1] = x, y
        if scenario.failure.margin(state) >= 0.0:
            names.append(name)
    starts = draw_initial_states(scenario, vf, trials, seed)
    commands = []
    for trial in range(trials):
        count = int(rng.integers(1, 3))
        chosen = [str(n) for n in rng.choice(names, size=count, replace=False)]
        text = "go to the " + ", then the ".join(n.replace("_", " ") for n in chosen)
        commands.append({"trial": trial, "command": text, "start": starts[trial].tolist()})
    return commands


def _init(map_name: str, cache: str) -> None:
    _WORKER["map"] = load_map(map_name, Path(cache))


def _run(job: tuple[dict[str, Any], bool, bool, int]) -> dict[str, Any]:
    from svmpc.studies.scenario_study import Method
    from svmpc.studies.task_rollouts import plan_task, run_scenario_task
    from svmpc.tasks import LandmarkPlanner

    command, use_route, uses_value, horizon = job
    scenario, vf = _WORKER["map"]
    spec = LandmarkPlanner(scenario.landmark_positions()).plan(command["command"])
    start = np.array(command["start"])
    routed = plan_task(scenario, spec, start, use_route)
    run = run_scenario_task(scenario, vf, spec, start, Method(uses_value, horizon), routed)
    return {"trial": command["trial"], "command": command["command"], "route": use_route,
            "method": Method(uses_value, horizon).name, "initial_value": float(vf.values_at(start[None, :])[0]),
            "planned_waypoints": routed.planned_waypoints, "notes": list(routed.notes),
            "failed": run["failed"], "fallback_steps": run["fallback_steps"], "wall_s": run["wall_s"],
            **{k: run["outcome"][k] for k in ("status", "elapsed_s", "arrival_time_s", "remaining_distance",
                                               "final_speed")}}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    arrived = [r for r in rows if r["status"] == "arrived"]
    timed_out = [r for r in rows if r["status"] == "timed out"]
    return {"commands": len(rows), "arrived": len(arrived),
            "median_arrival_s": statistics.median(r["arrival_time_s"] for r in arrived) if arrived else None,
            "timed_out": len(timed_out),
            "median_remaining_m": statistics.median(r["remaining_distance"] for r in timed_out) if timed_out else None,
            "collisions": sum(r["failed"] for r in rows),
            "rollouts_with_fallback": sum(r["fallback_steps"] > 0 for r in rows)}


def markdown(results: dict[str, Any]) -> str:
    lines = ["| map | method | route planner | commands | arrived | median time to arrive (s) | timed out "
             "(median distance left, m) | collisions | rollouts with fallback |", "|---" * 9 + "|"]
    for row in results["table"]:
        median = "-" if row["median_arrival_s"] is None else f"{row['median_arrival_s']:.2f}"
        left = "" if row["median_remaining_m"] is None else f" ({row['median_remaining_m']:.2f})"
        share = 100.0 * row["arrived"] / row["commands"]
        lines.append(f"| {row['map']} | {row['method']} | {'yes' if row['route'] else 'no'} | {row['commands']} | "
                     f"{share:.0f}% ({row['arrived']}) | {median} | {row['timed_out']}{left} | "
                     f"{row['collisions']} | {row['rollouts_with_fallback']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--maps", default=",".join(MAPS))
    parser.add_argument("--methods", default="svmpc", help="svmpc, or svmpc,baseline")
    parser.add_argument("--cache", default="cache")
    parser.add_argument("--out", default="runs/task-arrival")
    args = parser.parse_args()
    maps = [m for m in args.maps.split(",") if m]
    if not set(maps) <= set(MAPS) or args.trials < 1 or args.workers < 1:
        raise SystemExit(f"--maps from {MAPS}, --trials and --workers >= 1")
    value_flags = [{"svmpc": True, "baseline": False}[m] for m in args.methods.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results: dict[str, Any] = {"trials": args.trials, "seed": args.seed, "horizon": args.horizon,
                               "workers": args.workers, "maps": {}, "table": []}
    for map_name in maps:
        scenario, vf = load_map(map_name, Path(args.cache))
        commands = draw_commands(scenario, vf, args.trials, args.seed)
        jobs = [(c, route, flag, args.horizon) for flag in value_flags for route in (True, False) for c in commands]
        map_start = time.perf_counter()
        rows = []
        with multiprocessing.get_context("spawn").Pool(args.workers, _init, (map_name, args.cache)) as pool:
            for done, row in enumerate(pool.imap_unordered(_run, jobs), start=1):
                rows.append(row)
                if done % 10 == 0 or done == len(jobs):
                    print(f"{map_name}: {done}/{len(jobs)} rollouts, {time.perf_counter() - map_start:.0f} s",
                          flush=True)
        rows.sort(key=lambda r: (r["method"], not r["route"], r["trial"]))
        results["maps"][map_name] = {"scenario": scenario.name, "wall_s": time.perf_counter() - map_start,
                                     "rollouts": rows}
        for method in dict.fromkeys(r["method"] for r in rows):
            for route in (True, False):
                chosen = [r for r in rows if r["method"] == method and r["route"] == route]
                results["table"].append({"map": scenario.name, "method": method, "route": route,
                                         **summarise(chosen)})
        (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    results["wall_s"] = time.perf_counter() - started
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    table = markdown(results)
    (out / "table.md").write_text(table)
    print(table)
    print(f"wall {results['wall_s']:.0f} s on {args.workers} workers; wrote {out / 'results.json'}, {out / 'table.md'}")


if __name__ == "__main__":
    main()
