"""Per-step solve time of the arm MPC (baseline and SV-MPC with V_b) on any arm scenario.

Usage: python benchmarks/arm_solve_time.py [--scenario F] [--trials N] [--backends B,..] [--threads T,..]
                                           [--profile] [--without-self]

The default scenario is the paper's iiwa file (kuka-paper, the end-effector point).  Every combination
of node backend (``python``: the rows written in Python; ``native``: the compiled rows, svmpc.control.native_arm_rows) and Crocoddyl
thread count runs the same seeded rollouts.  The compiled combinations run first: Crocoddyl turns
its multithreading off for the whole process once a model written in Python exists, so a thread
count above 1 only acts before the first ``python`` run.  It prints the solve time per step (CSQP's solve, the value row
included) and the whole step's (the plan check, warm start and records too), the QP iterations,
the rejected plans and the rollouts' mean cost, and for the iiwa and the Panda whether SV-MPC's solve fits a
1 kHz torque loop (p99 at most 1 and 2 ms on one thread).  Earlier targets (issue 17): the iiwa at h = 15 median
<= 2.5 ms, p99 <= 8 ms, max <= 12 ms; the Panda with >= 20 spheres and 3 obstacles median <= 3 ms,
p99 <= 10 ms.  ``--profile`` prints where an SV-MPC step's time goes on the first combination
(cProfile, top functions by own time: Python only; C++ shows as its caller's own time).
``--interior-point`` also runs every combination with svmpc's interior-point QP inside CSQP's SQP
(``MpcSettings.qp_solver``), ``--rti`` as a real-time iteration (one SQP iteration a step, the plan
check behind it).  ``--without-self`` (a scenario with ``[collision] self = true``) also runs every combination with the
self-collision check off, from the same initial states (drawn with it on), and times one running node's and
the terminal node's calc + calcDiff with and without the self pairs at seeded states (the rows' own cost:
the closed loops differ, since without the check the arms go elsewhere).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
from dataclasses import dataclass, field, replace

import numpy as np

from svmpc.control.arm_controllers import arm_settings, braking_value_function
from svmpc.control.node_backend import check_backend
from svmpc.control.self_collision_rows import DEFAULT_SELF_ROWS
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.shipped import load_shipped
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.studies.arm_arrival import RETRY_QP_ITERATIONS
from svmpc.studies.arm_trial import initial_states, run_trial


@dataclass
class Tally:
    solve: list[float] = field(default_factory=list)
    step: list[float] = field(default_factory=list)
    qp: list[int] = field(default_factory=list)
    retry: list[bool] = field(default_factory=list)  # the step after a rejected plan (the study's QP retry)
    rejected: int = 0
    costs: list[float] = field(default_factory=list)


ONE_KHZ_P99_MS = {"iiwa": 1.0, "panda": 2.0}  # issue 34: SV-MPC's solve p99 at h = 15, one thread, per robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=None, help="arm scenario TOML (default: the paper's iiwa, kuka-paper)")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--backends", default="native", help="comma list of python, native (default native)")
    parser.add_argument("--threads", default="1", help="comma list of Crocoddyl thread counts (default 1)")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--without-self", action="store_true",
                        help="also run with [collision] self off, from the same initial states")
    parser.add_argument("--interior-point", action="store_true",
                        help="also run every combination with the interior-point QP (MpcSettings.qp_solver)")
    parser.add_argument("--rti", action="store_true",
                        help="also run every combination as a real-time iteration (one SQP iteration a step)")
    args = parser.parse_args()
    backends = [check_backend(b) for b in args.backends.split(",")]
    threads = [int(t) for t in args.threads.split(",")]
    scenario = load_arm_scenario(args.scenario) if args.scenario else load_shipped("kuka-paper")
    robot = build_arm(scenario)
    collision = arm_collision(scenario, robot)
    braking = braking_value_function(scenario, robot)
    base = arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking, args.trials)
    print(f"{scenario.name}: {robot.nq} joints, {collision.spheres.size} spheres, {len(scenario.obstacles)} "
          f"obstacles; h = {base.horizon}, dt = {base.time_step}, SQP <= {base.max_sqp_iterations}, "
          f"QP <= {base.max_qp_iterations}, {args.trials} rollouts of {scenario.task.steps} steps")
    variants = {"": (scenario, braking, {})}
    if args.interior_point:
        variants[" (IPM QP)"] = (scenario, braking, {"qp_solver": "interior-point"})
    if args.rti:
        variants[" (RTI)"] = (scenario, braking, {"max_sqp_iterations": 1})
    if args.without_self:
        if not scenario.self_collision:
            parser.error("--without-self needs a scenario with [collision] self = true")
        plain = replace(scenario, self_collision=False, srdf_disabled=None)
        variants[" (no self)"] = (plain, braking_value_function(plain, robot), {})
        pairs = collision.self_collision
        print(f"self-collision: {pairs.pair_count} sphere pairs of {pairs.spheres.size} spheres, "
              f"the {min(pairs.pair_count, DEFAULT_SELF_ROWS)} nearest as rows per node")
    combos = [(backend, count) for backend in sorted(backends, key=lambda b: b == "python") for count in threads]
    tallies = {(m + suffix, b, t): Tally() for suffix in variants for m in ("baseline", "sv-mpc-braking")
               for b, t in combos}
    profile = cProfile.Profile() if args.profile else None
    for backend, count in combos:
        for i, x0 in enumerate(x0s):
            os.environ["SVMPC_NODE_BACKEND"] = backend  # the study's builders are on auto
            settings = arm_settings(scenario, threads=count)
            for suffix, (variant, value, changes) in variants.items():
                for method, vf in (("baseline", None), ("sv-mpc-braking", value)):
                    _rollout(tallies[(method + suffix, backend, count)], method, i, x0, variant, robot, vf,
                             replace(settings, **changes),
                             profile if profile is not None and vf is not None and (backend, count) == combos[0]
                             and not suffix else None)
    print(f"{'method':26s} {'backend':8s} {'thr':>3s}  solve median / p99 / max ms   step median / p99 ms  "
          f"over 10 ms  QP iters  rejected  mean cost")
    for (method, backend, count), tally in tallies.items():
        solve, step = np.array(tally.solve), np.array(tally.step)
        print(f"{method:26s} {backend:8s} {count:3d}  {np.median(solve):6.2f} / {np.percentile(solve, 99):6.2f} / "
              f"{solve.max():6.2f}      {np.median(step):6.2f} / {np.percentile(step, 99):6.2f}     "
              f"{np.mean(step > 10.0):6.1%}   {np.median(tally.qp):6.0f}   {tally.rejected:5d} / {solve.size}"
              f"   {np.mean(tally.costs):.4f}")
    target = ONE_KHZ_P99_MS.get(scenario.robot_name)
    for (method, backend, count), tally in tallies.items():
        if target is None or not method.startswith("sv-mpc-braking") or count != 1:
            continue
        p99 = float(np.percentile(tally.solve, 99))
        verdict = "met" if p99 <= target else f"MISSED by {p99 - target:.2f} ms"
        print(f"1 kHz loop, {scenario.robot_name}{method[len('sv-mpc-braking'):]} (SV-MPC solve p99 <= {target:g} ms, "
              f"one thread): {backend} {p99:.2f} ms, {verdict}; median {np.median(tally.qp):.0f} QP iterations a "
              f"step (the QP is most of a solve: docs/performance.md, Arms)")
        solve, retry = np.array(tally.solve), np.array(tally.retry)
        if retry.any() and (~retry).any():
            print(f"  of which {retry.sum()} steps after a rejected plan (the study retries with "
                  f"{RETRY_QP_ITERATIONS} QP iterations): median {np.median(solve[retry]):.2f} ms; the other steps "
                  f"median / p99 {np.median(solve[~retry]):.2f} / {np.percentile(solve[~retry], 99):.2f} ms")
    if args.without_self:
        print("node calc + calcDiff (median / max us over 500 seeded states, |v| <= v_max):")
        for backend, _ in combos:
            for suffix, (variant, value, changes) in variants.items():
                if changes:  # a controller setting: the same nodes as the variant without it
                    continue
                running, terminal = _node_times(variant, robot, value, backend)
                print(f"  {backend:8s} {suffix or ' (self)':10s} running node {running[0]:7.1f} / {running[1]:7.1f}"
                      f"   terminal node (V_b row) {terminal[0]:7.1f} / {terminal[1]:7.1f}")
    if profile is not None:
        pstats.Stats(profile).sort_stats("tottime").print_stats(12)


def _node_times(scenario, robot, value, backend: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(median, max) us of calc + calcDiff of running node 1 and of the SV-MPC terminal node."""
    import time

    from svmpc.control.arm_problem import ArmGoalTask, ArmProblemBuilder
    from svmpc.control.problem_builder import TerminalValueRow

    settings = arm_settings(scenario)
    builder = ArmProblemBuilder.from_scenario(scenario, robot, backend=backend)
    models = builder.build(ArmGoalTask(goal=scenario.task.goal), settings.horizon, settings.time_step,
                           TerminalValueRow(value, settings.value_margin, settings.value_scale))
    rng = np.random.default_rng(0)
    states = [np.concatenate([rng.uniform(robot.q_lower, robot.q_upper), rng.uniform(-robot.v_max, robot.v_max)])
              for _ in range(500)]
    out = []
    for model, control in ((models.running[1], np.zeros(robot.nq)), (models.terminal, None)):
        data, times = model.createData(), []
        for x in states:
            start = time.perf_counter()
            if control is None:
                model.calc(data, x)
                model.calcDiff(data, x)
            else:
                model.calc(data, x, control)
                model.calcDiff(data, x, control)
            times.append((time.perf_counter() - start) * 1e6)
        out.append((float(np.median(times)), float(np.max(times))))
    return out[0], out[1]


def _rollout(tally: Tally, method: str, trial: int, x0: np.ndarray, scenario, robot, vf, settings,
             profile: cProfile.Profile | None) -> None:
    """One rollout of ``method``, its steps' times added to ``tally`` (profiled when ``profile`` is given)."""
    if profile is not None:
        profile.enable()
    records = []
    result = run_trial(method, trial, x0, scenario, robot, vf, settings, observe=lambda c: records.append(c.records[-1]))
    if profile is not None:
        profile.disable()
    tally.solve += [r.solve_time * 1e3 for r in records]
    tally.step += [r.step_time * 1e3 for r in records]
    tally.qp += [r.qp_iterations for r in records]
    tally.retry += [False] + [r.used_fallback for r in records[:-1]]
    tally.rejected += sum(r.used_fallback for r in records)
    tally.costs.append(result.cost)


if __name__ == "__main__":
    main()
