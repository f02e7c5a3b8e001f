"""How much does a learned value add to the arm's braking set, and how safe is that addition?

Samples fresh states (seed 7 by default, never the fine-tuning's label-pool stream) uniformly
from the state box, measures the extension {V(., T) >= level, V_b < 0} of the braking set for a
few levels, rolls ``--rollouts`` extension states out with the braking-lookahead policy on the
true arm (the verification's rollout: fails, or never reaches the braking set in the task
horizon), and prints the failure rate per level, the lookahead labels of the rolled-out states
and the cylinder clearance of the rollouts that succeed.

    python benchmarks/kuka_extension_probe.py [--checkpoint PATH] [--rollouts 800] [--seed 7]
    python benchmarks/kuka_extension_probe.py --compare-policies --checkpoint PATH [--seed 5]

``--study-delta D [--trials 100]`` runs SV-MPC with the union at an *unverified* level D on the
study's initial states and compares it with SV-MPC on the braking set (what trusting an unverified
extension would do).

``--rollout-value [--box-samples 50000]`` measures what the lookahead policy's own rollout value y
(the fine-tuning's label, computed online instead of learned) would add: the share of the box with
y >= level and V_b < 0, and the plant failure rate of ``--rollouts`` such states.

``--plan-policy`` rolls the same extension states out with the plan-then-brake policy instead, labels
them with its plan value, and prints how well the learned V and V_b each track that label.

``--plan-timing [--trials 15]`` times the braking extension's run-time fallback: the first
plan-then-brake call (JAX compilation) and single-state replans, then counts, over that many study
trials of SV-MPC with the extension, the plans prepared in the background while the last MPC plan's
tail is applied, those solved on the spot, and their solve times against the tail's duration.

``--terminal-states [--extension braking-extended|learned] [--trials 100] [--rollouts 800]`` runs SV-MPC with an extension on the
study's states, collects the terminal states of its accepted plans that lie in the extension, and
rolls up to ``--rollouts`` of them out with plan-then-brake on the plant: the failure rate on the
distribution SV-MPC actually produces, against the verified bound for uniform states of E_c.

``--braking-set N`` rolls N fresh braking-set states out with the braking policy on the plant, once
with the zero-order-hold torque the safe policies use and once with plain RNEA torques, and prints
the failures of each (the soundness of the certified part on the plant).

``--compare-policies`` instead rolls the extension states out with four policies (braking, the
value's bang-bang with range guard 0.05, bang-bang switched to braking inside the braking set, the
lookahead policy) and prints each failure rate (failed on the plant; reaching the braking set is not
required here).

Figures in docs/learned_value.md come from this script (2-core CPU, about 2 minutes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from svmpc.config.kuka_scenario import load_kuka_scenario
from svmpc.safety.learned.lookahead_policy import policy_value_labels
from svmpc.safety.learned.union_value_function import BrakingUnionValueFunction
from svmpc.safety.learned.verification import rollout_union_policy

LEVELS = (0.0, 0.01, 0.02, 0.03, 0.05, 0.08)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", default=None, help="checkpoint folder (default: the shipped one)")
    parser.add_argument("--rollouts", type=int, default=800)
    parser.add_argument("--box-samples", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--compare-policies", action="store_true")
    parser.add_argument("--study-delta", type=float, default=None)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--rollout-value", action="store_true")
    parser.add_argument("--braking-set", type=int, default=None)
    parser.add_argument("--plan-policy", action="store_true")
    parser.add_argument("--plan-timing", action="store_true")
    parser.add_argument("--terminal-states", action="store_true")
    parser.add_argument("--extension", choices=("braking-extended", "learned"), default="braking-extended",
                        help="--terminal-states: the constant relaxation or the learned field")
    args = parser.parse_args()
    if args.terminal_states:
        terminal_states_in_the_extension(args)
        return
    if args.plan_timing:
        plan_timing(args)
        return
    if args.braking_set is not None:
        braking_set_on_the_plant(args)
        return
    if args.rollout_value:
        rollout_value_extension(args)
        return
    if args.study_delta is not None:
        study_with_unverified_level(args)
        return
    if args.compare_policies:
        compare_policies(args)
        return

    scenario = load_kuka_scenario()
    union = BrakingUnionValueFunction.load(scenario, path=args.checkpoint, delta=0.0)
    lo, hi = union.learned.spec.state_box()
    x = np.random.default_rng(args.seed).uniform(lo, hi, size=(args.box_samples, lo.size))
    vb, vl = union.batch_branches(x)
    print(f"checkpoint {union.learned.checkpoint.path.name} ({union.learned.checkpoint.params_sha256[:12]}), "
          f"{args.box_samples} fresh box states (seed {args.seed})")
    print(f"braking set {{V_b >= 0}}: {100 * (vb >= 0).mean():.2f}% of the box")
    for level in LEVELS:
        print(f"extension {{V >= {level:g}, V_b < 0}}: {100 * ((vl >= level) & (vb < 0)).mean():.3f}% of the box")
    mask = (vl >= 0.0) & (vb < 0.0)
    ext, values = x[mask][: args.rollouts], vl[mask][: args.rollouts]
    if args.plan_policy:
        plan_policy_on_extension(union, ext, values, vb[mask][: args.rollouts], scenario)
        return
    start = time.perf_counter()
    outcome, failed = rollout_union_policy(union, ext, scenario)
    print(f"\n{ext.shape[0]} extension states rolled out with the lookahead policy in {time.perf_counter() - start:.0f} s")
    print("| level | states | failed (or never reached the braking set) |")
    print("|---|---|---|")
    for level in LEVELS:
        sel = values >= level
        rate = f"{100 * failed[sel].mean():.1f}%" if sel.any() else "-"
        print(f"| V >= {level:g} | {int(sel.sum())} | {rate} |")
    labels = policy_value_labels(union.learned.spec, ext, scenario.task.time_step, 40)
    ok = ~failed
    q = (10, 50, 90)
    print(f"\nlookahead labels y (model): failing states p10/p50/p90 {np.percentile(labels[failed], q).round(4)}, "
          f"succeeding {np.percentile(labels[ok], q).round(4)}; sign agrees with the plant on "
          f"{100 * ((labels >= 0) == ok).mean():.1f}%")
    print(f"learned V on the same states: failing p10/p50/p90 {np.percentile(values[failed], q).round(4)}, "
          f"succeeding {np.percentile(values[ok], q).round(4)}; corr(V, y) = {np.corrcoef(values, labels)[0, 1]:.3f}")
    print(f"cylinder clearance of the succeeding rollouts p10/p50/p90 (m): "
          f"{np.percentile(outcome.min_distance[ok], q).round(4)}")


def plan_policy_on_extension(union: BrakingUnionValueFunction, ext: np.ndarray, values: np.ndarray,
                             vb: np.ndarray, scenario) -> None:
    """Failure rates of the plan-then-brake policy per level of V, and what tracks its plan value."""
    from svmpc.safety.learned.braking_extension import BatchBrakingValue, rollout_plan_then_brake
    from svmpc.safety.learned.plan_policy import PlanValues

    spec = union.learned.spec
    plans = PlanValues(spec, scenario.task.time_step)
    start = time.perf_counter()
    y, _ = plans(ext)
    failed = rollout_plan_then_brake(union.robot, spec, ext, scenario, plans, BatchBrakingValue(spec))
    print(f"\n{ext.shape[0]} extension states, plan-then-brake policy ({time.perf_counter() - start:.0f} s): "
          f"plan value y >= 0 on {100 * (y >= 0).mean():.1f}%")
    print("| level | states | failed (or never reached the braking set) |")
    print("|---|---|---|")
    for level in LEVELS:
        sel = values >= level
        print(f"| V >= {level:g} | {int(sel.sum())} | {100 * failed[sel].mean():.1f}% |")
    for c in (0.005, 0.01, 0.015):
        sel = vb >= -c
        print(f"of these with V_b >= -{c:g}: {int(sel.sum())} states, {int(failed[sel].sum())} failed")
    print(f"corr(V, y) = {np.corrcoef(values, y)[0, 1]:.3f}, corr(V_b, y) = {np.corrcoef(vb, y)[0, 1]:.3f}")


def rollout_value_extension(args: argparse.Namespace) -> None:
    """Extension {y >= level, V_b < 0} of the lookahead policy's rollout value y, and its plant failures."""
    scenario = load_kuka_scenario()
    union = BrakingUnionValueFunction.load(scenario, path=args.checkpoint, delta=0.0)
    spec = union.learned.spec
    lo, hi = spec.state_box()
    x = np.random.default_rng(args.seed).uniform(lo, hi, size=(args.box_samples, lo.size))
    vb = union.policy.braking_values(x)
    outside = np.flatnonzero(vb < 0.0)
    start = time.perf_counter()
    y = policy_value_labels(spec, x[outside], scenario.task.time_step, 40)
    seconds = time.perf_counter() - start
    print(f"{args.box_samples} box states (seed {args.seed}); braking set {100 * (vb >= 0).mean():.2f}%; "
          f"{outside.size} rollout values outside it in {seconds:.0f} s ({1e3 * seconds / outside.size:.1f} ms each)")
    levels = (0.0, 0.001, 0.002, 0.005)
    for level in levels:
        print(f"extension {{y >= {level:g}, V_b < 0}}: {100 * (y >= level).sum() / args.box_samples:.3f}% of the box")
    pick = outside[y >= 0.0][: args.rollouts]
    values = y[y >= 0.0][: args.rollouts]
    outcome, failed = rollout_union_policy(union, x[pick], scenario)
    steps = outcome.certified_step[~failed]
    print(f"control steps to reach the braking set from the saved states: p50 {np.percentile(steps, 50):.0f}, "
          f"p90 {np.percentile(steps, 90):.0f}, max {steps.max()} (the MPC plans {scenario.task.planning_horizon})")
    print("| level | states | failed on the plant (or never reached the braking set) |")
    print("|---|---|---|")
    for level in levels:
        sel = values >= level
        print(f"| y >= {level:g} | {int(sel.sum())} | {int(failed[sel].sum())} ({100 * failed[sel].mean():.1f}%) |")


def plan_timing(args: argparse.Namespace) -> None:
    """The braking extension's run-time fallback: single-state plan times, then its plans in ``--trials`` study trials."""
    from svmpc.control.arm_controllers import arm_settings, braking_value_function
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
    from svmpc.safety.learned.braking_extension import BatchBrakingValue, BrakingExtensionValueFunction, sample_extension
    from svmpc.studies.arm_study import initial_states, run_trial

    scenario = load_kuka_scenario()
    vf = BrakingExtensionValueFunction.load(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, vf.braking.robot)
    states, _ = sample_extension(BatchBrakingValue(spec), spec, vf.level, 21, np.random.default_rng(args.seed))
    start = time.perf_counter()
    vf.safe_control(states[0])
    first = time.perf_counter() - start
    times = []
    for x in states[1:]:
        vf.follower.reset()
        start = time.perf_counter()
        vf.safe_control(x)
        times.append(time.perf_counter() - start)
    print(f"plan-then-brake safe_control outside the braking set: first call {first:.1f} s (compilation), "
          f"then {len(times)} replans: median {1e3 * np.median(times):.0f} ms, max {1e3 * np.max(times):.0f} ms")

    vf = BrakingExtensionValueFunction.load(scenario)  # fresh timing counters
    vf.safe_control(states[0])  # compile outside the trials
    vf.follower.reset()
    vf.follower.timing = type(vf.follower.timing)()
    robot, settings = vf.braking.robot, arm_settings(scenario)
    x0s = initial_states(scenario, robot, braking_value_function(scenario, robot), args.trials)
    start = time.perf_counter()
    fallbacks = sum(run_trial("sv-mpc-braking-extended", i, x0, scenario, robot, vf, settings).fallbacks
                    for i, x0 in enumerate(x0s))
    vf.follower.drain()
    t = vf.follower.timing
    budget = (scenario.task.planning_horizon - 1) * scenario.task.time_step
    solve = np.asarray(t.solve_seconds)
    print(f"\nSV-MPC with the braking extension, {len(x0s)} study trials ({time.perf_counter() - start:.0f} s, "
          f"{fallbacks} fallback steps):")
    print(f"plans started from the MPC plan's predicted end while its tail is applied: {t.prepared}; "
          f"followed when the tail ran out: {t.used_prepared}; solved on the spot: {t.on_the_spot}")
    if solve.size:
        print(f"plan solve time: median {1e3 * np.median(solve):.0f} ms, p95 {1e3 * np.percentile(solve, 95):.0f} ms, "
              f"max {1e3 * solve.max():.0f} ms; within the tail's {1e3 * budget:.0f} ms: "
              f"{int((solve <= budget).sum())} of {solve.size}")
    if t.waits:
        print(f"simulation blocked on a prepared plan: median {1e3 * np.median(t.waits):.0f} ms, "
              f"max {1e3 * np.max(t.waits):.0f} ms (the simulation runs slower than real time)")


def terminal_states_in_the_extension(args: argparse.Namespace) -> None:
    """Is the extension's guarantee (uniform states of E) representative of where SV-MPC's plans end?"""
    from svmpc.control.arm_controllers import arm_settings, braking_value_function
    from svmpc.control.step_record import ControlSource
    from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
    from svmpc.safety.learned.braking_extension import BatchBrakingValue, BrakingExtensionValueFunction, \
        ExtensionFamily, rollout_plan_then_brake
    from svmpc.safety.learned.plan_policy import PlanValues
    from svmpc.studies.arm_study import initial_states, run_trial

    scenario = load_kuka_scenario()
    learned = args.extension == "learned"
    vf = BrakingExtensionValueFunction.load(scenario, learned=learned)
    robot, settings = vf.braking.robot, arm_settings(scenario)
    spec = ArmSafetySpec.from_scenario(scenario, robot)
    x0s = initial_states(scenario, robot, braking_value_function(scenario, robot), args.trials)
    ends: list[np.ndarray] = []

    def observe(controller) -> None:
        if controller.records[-1].source == ControlSource.SOLVER:
            ends.append(controller.planned_states[-1])

    for i, x0 in enumerate(x0s):
        run_trial(f"sv-mpc-{args.extension}", i, x0, scenario, robot, vf, settings, observe)
    ends_x = np.asarray(ends)
    braking = BatchBrakingValue(spec)
    family = ExtensionFamily(braking, vf.field.field.c_max if learned else vf.level, vf.field)
    needed, margin = family.needed_and_margin(ends_x)
    in_ext = family.member(needed, margin, vf.level)
    print(f"SV-MPC with the {args.extension} extension, {len(x0s)} study trials: {ends_x.shape[0]} accepted plans; "
          f"their terminal state is in the braking set for {int((needed <= 0.0).sum())}, in the extension for "
          f"{int(in_ext.sum())}, elsewhere for {int(((needed > 0.0) & ~in_ext).sum())} "
          f"(the terminal constraint is met to the solver's tolerance)")
    relaxation = np.clip(needed - margin + vf.level, 0.0, family.c_max)  # c(x) + level, clipped: what V relaxes by
    print(f"relaxation of the cylinder term at the terminal states: median {1e3 * np.median(relaxation):.1f} mm, "
          f"p10 {1e3 * np.percentile(relaxation, 10):.1f} mm, p90 {1e3 * np.percentile(relaxation, 90):.1f} mm; "
          f"above the MPC's 10 mm terminal margin at {100 * (relaxation > 0.01).mean():.1f}% of them")
    pick = np.flatnonzero(in_ext)
    pick = pick[np.random.default_rng(args.seed).permutation(pick.size)[: args.rollouts]]
    if not pick.size:
        return
    start = time.perf_counter()
    failed = rollout_plan_then_brake(robot, spec, ends_x[pick], scenario, PlanValues(spec, scenario.task.time_step,
                                                                                  vf.plan_config), braking)
    r, m = needed[pick], margin[pick]
    print(f"{pick.size} of the extension terminal states rolled out with plan-then-brake on the plant "
          f"({time.perf_counter() - start:.0f} s): {int(failed.sum())} failed or never reached the braking set "
          f"({100 * failed.mean():.2f}%; the verified bound for uniform states of the extension is eps = "
          f"{vf.record.get('eps_achieved', float('nan')):.4f})")
    print(f"relaxation they needed: median {1e3 * np.median(r):.1f} mm, p90 {1e3 * np.percentile(r, 90):.1f} mm; "
          f"margin to the extension's edge (level - m): median {1e3 * np.median(vf.level - m):.1f} mm, "
          f"p10 {1e3 * np.percentile(vf.level - m, 10):.1f} mm")


def braking_set_on_the_plant(args: argparse.Namespace) -> None:
    """Braking from fresh braking-set states on the plant: zero-order-hold torque against plain RNEA."""
    from svmpc.safety.braking_value import braking_acceleration
    from svmpc.safety.learned.verification import _sample_braking_set, rollout_policy
    from svmpc.systems.kuka_iiwa import NQ, ZOH_CORRECTIONS

    scenario = load_kuka_scenario()
    union = BrakingUnionValueFunction.load(scenario, path=args.checkpoint, delta=0.0)
    states = _sample_braking_set(union, args.braking_set, np.random.default_rng(args.seed))
    a_lo, a_hi, dt = union.learned.a_lo, union.learned.a_hi, scenario.task.time_step

    def brake(s: np.ndarray) -> np.ndarray:
        return braking_acceleration(s[:, NQ:], a_lo, a_hi, dt)

    print(f"{states.shape[0]} braking-set states (seed {args.seed}), braking on the plant for the task horizon")
    print("| torque | failed | seconds |")
    print("|---|---|---|")
    for name, corrections in ((f"zero-order hold ({ZOH_CORRECTIONS} corrections)", ZOH_CORRECTIONS), ("RNEA", 0)):
        start = time.perf_counter()
        outcome = rollout_policy(union.robot, union.learned.spec, brake, states, scenario, zoh_corrections=corrections)
        print(f"| {name} | {int(outcome.failed.sum())} | {time.perf_counter() - start:.0f} |")
    braking = union.braking
    robot, sub = union.robot, scenario.task.plant_substeps
    errors = {ZOH_CORRECTIONS: 0.0, 0: 0.0}
    overshoot = {ZOH_CORRECTIONS: -np.inf, 0: -np.inf}
    sample = states[:200]
    for x in sample:  # stop point on the plant against the certificate's stop point
        t_stop = float(np.max(braking.stop_times(x[NQ:])))
        q_stop = braking.braking_state(x, t_stop)[:NQ]
        for corrections in errors:
            q, v = x[:NQ].copy(), x[NQ:].copy()
            for _ in range(int(np.ceil(t_stop / dt)) + 3):
                a = braking_acceleration(v, a_lo, a_hi, dt)
                tau = np.clip(robot.zoh_torque(q, v, a, dt, sub, corrections), -robot.torque_limits, robot.torque_limits)
                qs, vs = robot.flow(q, v, tau, dt, sub)
                q, v = qs[-1], vs[-1]
            errors[corrections] = max(errors[corrections], float(np.max(np.abs(q - q_stop))))
            moving = np.abs(x[NQ:]) > 1e-6  # past the certificate's stop point, in the direction of motion
            past = np.sign(x[NQ:]) * (q - q_stop)
            overshoot[corrections] = max(overshoot[corrections], float(np.max(past[moving], initial=-np.inf)))
    for corrections, name in ((ZOH_CORRECTIONS, "zero-order hold"), (0, "RNEA")):
        print(f"{name}, over {sample.shape[0]} of them: largest |plant stop point - certificate's| "
              f"{1e3 * errors[corrections]:.2f} mrad, largest travel past it {1e3 * overshoot[corrections]:+.2f} mrad")


def study_with_unverified_level(args: argparse.Namespace) -> None:
    """SV-MPC with max(V_b, V - D) at an unverified D against SV-MPC with V_b, same initial states."""
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.safety.braking_value import BrakingValueFunction
    from svmpc.studies.arm_study import initial_states, run_trial
    from svmpc.systems.kuka_iiwa import KukaIiwa

    scenario = load_kuka_scenario()
    robot = KukaIiwa(scenario.arm.tool_offset)
    braking = BrakingValueFunction.from_scenario(scenario, robot)
    union = BrakingUnionValueFunction.load(scenario, robot, path=args.checkpoint, delta=args.study_delta)
    x0s = initial_states(scenario, robot, braking, args.trials)
    settings = arm_settings(scenario)
    rows = {}
    for name, vf in (("sv-mpc-braking", braking), (f"sv-mpc-union, unverified delta {args.study_delta:g}", union)):
        rows[name] = [run_trial(name, i, x0, scenario, robot, vf, settings) for i, x0 in enumerate(x0s)]
    print(f"{args.trials} study states; checkpoint {union.learned.checkpoint.path.name}")
    print("| method | success (first 15) | success | entered cylinder | mean cost | fallback steps |")
    print("|---|---|---|---|---|---|")
    for name, trials in rows.items():
        print(f"| {name} | {sum(t.success for t in trials[:15])}/{min(15, len(trials))} | "
              f"{sum(t.success for t in trials)}/{len(trials)} | {sum(t.collided for t in trials)} | "
              f"{np.mean([t.cost for t in trials]):.3f} | {sum(t.fallbacks for t in trials)} |")
    (_, ref), (_, new) = rows.items()
    both = [(a.cost, b.cost) for a, b in zip(new, ref) if a.success and b.success]
    if both:
        diff = np.array([a - b for a, b in both])
        print(f"paired over {len(both)} trials both succeed in: lower cost in {100 * np.mean(diff < -1e-6):.0f}%, "
              f"mean difference {diff.mean():+.4f}")


def compare_policies(args: argparse.Namespace) -> None:
    """Failure rates of four safe policies on the extension {V >= 0, V_b < 0}."""
    from svmpc.safety.braking_value import braking_acceleration
    from svmpc.safety.learned.learned_value_function import LearnedValueFunction
    from svmpc.safety.learned.verification import rollout_policy
    from svmpc.systems.kuka_iiwa import NQ

    scenario = load_kuka_scenario()
    union = BrakingUnionValueFunction.load(scenario, path=args.checkpoint, delta=0.0)
    learned = LearnedValueFunction.load(scenario, union.robot, path=args.checkpoint, delta=0.0, range_guard=0.05)
    lookahead = union.policy
    lo, hi = learned.spec.state_box()
    count = min(args.box_samples, 50_000)
    x = np.random.default_rng(args.seed).uniform(lo, hi, size=(count, lo.size))
    vb, vl = union.batch_branches(x)
    ext = x[(vl >= 0.0) & (vb < 0.0)][: min(args.rollouts, 600)]
    dt = scenario.task.time_step
    a_lo, a_hi = learned.a_lo, learned.a_hi

    def brake(s: np.ndarray) -> np.ndarray:
        return braking_acceleration(s[:, NQ:], a_lo, a_hi, dt)

    def switched(s: np.ndarray) -> np.ndarray:
        return np.where((lookahead.braking_values(s) >= 0)[:, None], brake(s), learned.batch_policy_acceleration(s))

    print(f"checkpoint {learned.checkpoint.path.name}: {ext.shape[0]} states of {{V >= 0, V_b < 0}} "
          f"({count} box states, seed {args.seed})")
    print("| policy | failed on the plant |")
    print("|---|---|")
    for name, policy, alive_only in (("braking", brake, True), ("bang-bang on dV/dv (range guard 0.05)",
                                      learned.batch_policy_acceleration, False),
                                     ("bang-bang, braking inside {V_b >= 0}", switched, False),
                                     ("braking lookahead", lookahead, True)):
        outcome = rollout_policy(union.robot, learned.spec, policy, ext, scenario, alive_only=alive_only)
        print(f"| {name} | {100 * outcome.failed.mean():.1f}% |")


if __name__ == "__main__":
    main()
