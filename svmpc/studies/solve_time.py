"""Per-step solve-time distribution of SV-MPC and the baseline over closed-loop rollouts.

Both methods start from the same seeded initial states in the safe set
(V(x0) >= 0, drawn as in the study) and run ``steps`` MPC steps on the study's
plant; every solve time is collected.  ``svmpc bench mpc`` and
``benchmarks/mpc_solve_time.py`` call :func:`run_mpc_benchmark`.
"""

from __future__ import annotations

import dataclasses
import os
import platform
from typing import Any

import numpy as np

from svmpc.errors import ConfigError
from svmpc.safety.grid_value_function import GridValueFunction
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import RolloutResult, run_closed_loop
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller, draw_initial_states

# scenario: the scenario's own [mpc] node_backend; python / native: that node backend forced
MODELS = ("scenario", "python", "native")


def _summary(rollouts: list[RolloutResult]) -> dict[str, float | int]:
    records = [r for rollout in rollouts for r in rollout.records]
    times_ms = 1e3 * np.array([r.solve_time for r in records])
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
    scenario: Scenario,
    value_function: GridValueFunction,
    horizons: tuple[int, ...] = (10, 20, 40),
    rollouts: int = 8,
    steps: int | None = None,
    seed: int = 0,
    max_sqp_iterations: int | None = None,
    models: tuple[str, ...] = ("scenario",),
) -> dict[str, Any]:
    """Solve-time statistics per horizon and method: ``result["horizons"]["20"]["sv_mpc"]["p95_ms"]``.

    Each method entry has median/p95/p99/max (ms), steps, failures (rollouts that
    entered the failure set), fallbacks, median QP and SQP iterations.  Rollouts
    stop at failure, so a failing method contributes fewer steps.  Controller
    settings are the scenario's [mpc] table (``max_sqp_iterations`` overrides).
    With several ``models`` (:data:`MODELS`), each start state is run by
    every model in turn (paired, so machine load affects them alike); entries of
    models after the first are named ``sv_mpc/<model>`` and ``baseline/<model>``.
    """
    if rollouts < 1 or (steps is not None and steps < 1):
        raise ConfigError("bench mpc: rollouts and steps must be >= 1")
    check_models(models)
    steps = steps or scenario.task.steps
    mpc = scenario.mpc
    if max_sqp_iterations is not None:
        mpc = dataclasses.replace(mpc, max_sqp_iterations=max_sqp_iterations)
    starts = draw_initial_states(scenario, value_function, rollouts, seed, level=0.0)
    plant = scenario_plant(scenario)
    result: dict[str, Any] = {
        "scenario": scenario.name, "rollouts": rollouts, "steps": steps, "seed": seed,
        "time_step": scenario.task.time_step, "value_margin": mpc.value_margin,
        "max_sqp_iterations": mpc.max_sqp_iterations, "grid": list(value_function.spec.shape),
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "models": list(models), "horizons": {},
    }
    for horizon in horizons:
        entry = {}
        for name, uses_value in (("sv_mpc", True), ("baseline", False)):
            controllers = {model: build_controller(_with_mpc(scenario, mpc, model), Method(uses_value, horizon),
                                                   value_function) for model in models}
            done: dict[str, list] = {model: [] for model in models}
            for x0 in starts:
                for model, controller in controllers.items():
                    done[model].append(run_closed_loop(controller, plant, x0, steps))
            for k, model in enumerate(models):
                entry[name if k == 0 else f"{name}/{model}"] = _summary(done[model])
        result["horizons"][str(horizon)] = entry
    return result


def check_models(models: tuple[str, ...]) -> None:
    """Refuse an empty, repeated or unknown model name (ConfigError naming the choices)."""
    if not models or any(m not in MODELS for m in models) or len(set(models)) != len(models):
        raise ConfigError(f"--model: expected distinct names among {', '.join(MODELS)}, got {','.join(models)!r}")


def _with_mpc(scenario: Scenario, mpc: Any, model: str) -> Scenario:
    """``scenario`` with the [mpc] settings ``mpc``, its node backend forced unless ``model`` is "scenario"."""
    if model != "scenario":
        mpc = dataclasses.replace(mpc, node_backend=model)
    return dataclasses.replace(scenario, mpc=mpc)


def format_benchmark(result: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_mpc_benchmark`'s result."""
    lines = [
        f"MPC solve time per step, {result['rollouts']} rollouts x {result['steps']} steps, "
        f"seed {result['seed']}, grid {result['grid']}, value margin {result['value_margin']}, "
        f"{result['max_sqp_iterations']} SQP it./step, {result['machine']}",
        f"{'h':>4} {'method':<22} {'median':>8} {'p95':>8} {'p99':>8} {'max':>8}  ms   fails fallbacks qp_med",
    ]
    for horizon, entry in result["horizons"].items():
        for name, s in entry.items():
            lines.append(
                f"{horizon:>4} {name:<22} {s['median_ms']:8.2f} {s['p95_ms']:8.2f} {s['p99_ms']:8.2f} "
                f"{s['max_ms']:8.2f}       {s['failures']:5d} {s['fallbacks']:9d} {s['median_qp_iterations']:6.0f}"
            )
    return "\n".join(lines)
