"""Per-step solve-time distribution of SV-MPC and the baseline over closed-loop rollouts.

Both methods start from the same seeded initial states (safe: V(x0) >= margin
+ 0.1 and at least 0.2 m from the failure set) on the given scenario and run
``steps`` MPC steps each; every solve time is collected.  The CLI's
``svmpc bench mpc`` and ``benchmarks/mpc_solve_time.py`` call
:func:`run_mpc_benchmark`.
"""

from __future__ import annotations

import math
import os
import platform
from typing import Any

import numpy as np

from svmpc.config.dubins_scenario import DubinsScenario
from svmpc.control.closed_loop import run_dubins_rollout
from svmpc.control.dubins_problem import DubinsProblemBuilder
from svmpc.control.mpc_controller import MpcController
from svmpc.control.settings import MpcSettings
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.errors import ConfigError
from svmpc.safety.value_function import SafetyValueFunction


def sample_safe_starts(
    scenario: DubinsScenario, value_function: SafetyValueFunction, count: int, seed: int, margin: float
) -> np.ndarray:
    """``count`` seeded states with V >= margin + 0.1 and l >= 0.2 m (rejection sampling)."""
    builder = DubinsProblemBuilder.from_scenario(scenario)
    arena, vehicle = scenario.arena, scenario.vehicle
    rng = np.random.default_rng(seed)
    starts: list[np.ndarray] = []
    for _ in range(1000 * count):
        x = np.array([
            rng.uniform(arena.x_min, arena.x_max), rng.uniform(arena.y_min, arena.y_max),
            rng.uniform(-math.pi, math.pi), rng.uniform(vehicle.min_speed, vehicle.max_speed),
        ])
        if builder.failure_set.margin(x[0], x[1]) >= 0.2 and value_function.value(x) >= margin + 0.1:
            starts.append(x)
            if len(starts) == count:
                return np.array(starts)
    raise ConfigError(f"could not sample {count} safe initial states (is the safe set empty?)")


def _summary(times_ms: np.ndarray, rollouts: list[Any]) -> dict[str, float | int]:
    records = [r for rollout in rollouts for r in rollout.records]
    return {
        "median_ms": float(np.median(times_ms)),
        "p95_ms": float(np.percentile(times_ms, 95)),
        "p99_ms": float(np.percentile(times_ms, 99)),
        "max_ms": float(np.max(times_ms)),
        "steps": int(times_ms.size),
        "failures": sum(1 for r in rollouts if r.failed),
        "fallbacks": sum(1 for r in records if r.used_fallback),
        "median_qp_iterations": float(np.median([r.qp_iterations for r in records])),
        "median_sqp_iterations": float(np.median([r.sqp_iterations for r in records])),
    }


def run_mpc_benchmark(
    scenario: DubinsScenario,
    value_function: SafetyValueFunction,
    horizons: tuple[int, ...] = (10, 20, 40),
    rollouts: int = 8,
    steps: int = 200,
    seed: int = 0,
    value_margin: float = 0.05,
    max_sqp_iterations: int = 3,
) -> dict[str, Any]:
    """Solve-time statistics per horizon and method: ``result["horizons"]["20"]["sv_mpc"]["p95_ms"]``.

    Each method entry has median/p95/p99/max (ms), steps, failures (rollouts that
    entered the failure set), fallbacks, median QP and SQP iterations.  Rollouts
    stop at failure, so a failing method contributes fewer steps.
    """
    if rollouts < 1 or steps < 1:
        raise ConfigError("run_mpc_benchmark: rollouts and steps must be >= 1")
    builder = DubinsProblemBuilder.from_scenario(scenario)
    starts = sample_safe_starts(scenario, value_function, rollouts, seed, value_margin)
    task = GoalDistanceCost(scenario.task.goal)
    result: dict[str, Any] = {
        "scenario": scenario.name, "rollouts": rollouts, "steps": steps, "seed": seed,
        "time_step": scenario.task.time_step, "value_margin": value_margin,
        "max_sqp_iterations": max_sqp_iterations,
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "horizons": {},
    }
    for horizon in horizons:
        settings = MpcSettings(horizon=horizon, time_step=scenario.task.time_step,
                               max_sqp_iterations=max_sqp_iterations, value_margin=value_margin)
        entry = {}
        for name, vf in (("sv_mpc", value_function), ("baseline", None)):
            controller = MpcController(builder, task, settings, vf)
            done = [run_dubins_rollout(controller, builder.car, builder.failure_set, x0, steps) for x0 in starts]
            times = np.array([r.solve_time for rollout in done for r in rollout.records]) * 1e3
            entry[name] = _summary(times, done)
        result["horizons"][str(horizon)] = entry
    return result


def format_benchmark(result: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_mpc_benchmark`'s result."""
    lines = [
        f"MPC solve time per step, {result['rollouts']} rollouts x {result['steps']} steps, "
        f"seed {result['seed']}, {result['machine']}",
        f"{'h':>4} {'method':<9} {'median':>8} {'p95':>8} {'p99':>8} {'max':>8}  ms   fails fallbacks qp_med",
    ]
    for horizon, entry in result["horizons"].items():
        for name, s in entry.items():
            lines.append(
                f"{horizon:>4} {name:<9} {s['median_ms']:8.2f} {s['p95_ms']:8.2f} {s['p99_ms']:8.2f} "
                f"{s['max_ms']:8.2f}       {s['failures']:5d} {s['fallbacks']:9d} {s['median_qp_iterations']:6.0f}"
            )
    return "\n".join(lines)
