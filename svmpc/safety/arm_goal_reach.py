"""Whether an arm's goal is reachable, with a witness: a rest configuration at the goal in the braking set.

A goal is *reachable* when a configuration q* exists whose end effector lies within the task's
arrival radius of the goal, inside the joint ranges, with the arm at rest there in the braking set:
V_b(q*, 0) >= ``level`` (the SV-MPC terminal margin), which at rest is the smallest sphere-obstacle
distance and joint-range margin.  SV-MPC may only end a plan in {V_b >= level}, so a goal without
such a q* cannot be arrived at by it.

The test (:func:`goal_witness`) is sound in one direction.  *Reachable* comes with q*, checked by
the same V_b the controller uses.  *Unreachable* is either proven -- the goal is farther from the
first joint than the reach ball (:meth:`~svmpc.systems.fixed_base_arm.FixedBaseArm.reach_sphere`, an
outer bound) plus the radius -- or the finding that no q* came out of ``starts`` seeded damped
least-squares solves (from the start posture and uniform configurations); the latter is evidence,
not a proof, and is reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svmpc.safety.value_function import SafetyValueFunction
from svmpc.systems.fixed_base_arm import FixedBaseArm

DEFAULT_STARTS = 64  # seeded IK starts (plus the start posture)
IK_ITERATIONS = 60
IK_DAMPING = 1e-3
NEAR_START_SPREAD = 0.5  # rad: the spread of the starts drawn about the start posture
IK_TOLERANCE = 1e-3  # m: an IK solve that ends this close counts as at the goal (well within any radius)

REACHABLE, OUT_OF_REACH, NO_WITNESS = "reachable", "out of reach", "no safe rest configuration found"


@dataclass(frozen=True)
class GoalReach:
    """The verdict on one goal: ``status`` (REACHABLE, OUT_OF_REACH or NO_WITNESS), the witness q* (or None),
    its end-effector distance to the goal (m) and its braking value at rest."""

    status: str
    configuration: tuple[float, ...] | None
    distance: float | None
    level: float | None
    note: str

    @property
    def reachable(self) -> bool:
        return self.status == REACHABLE

    def to_dict(self) -> dict:
        return {"status": self.status, "configuration": None if self.configuration is None else list(self.configuration),
                "distance_m": self.distance, "braking_value_at_rest": self.level, "note": self.note}


def _solve_ik(robot: FixedBaseArm, goal: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Damped least squares on the end-effector position, clipped to the joint ranges."""
    lo, hi = robot.q_lower, robot.q_upper
    for _ in range(IK_ITERATIONS):
        p, jac = robot.ee_position_jacobian(q)
        error = goal - p
        if float(np.linalg.norm(error)) < 0.1 * IK_TOLERANCE:
            break
        j = jac[:3]
        step = j.T @ np.linalg.solve(j @ j.T + IK_DAMPING * np.eye(3), error)
        scale = min(1.0, 0.5 / max(float(np.max(np.abs(step))), 1e-12))  # at most 0.5 rad a joint per iteration
        q = np.clip(q + scale * step, lo, hi)
    return q


def goal_witness(robot: FixedBaseArm, braking: SafetyValueFunction, goal, radius: float, level: float,
                 start: np.ndarray | None = None, starts: int = DEFAULT_STARTS, seed: int = 0,
                 preferred_level: float | None = None) -> GoalReach:
    """The verdict on ``goal`` (3 numbers, m): a rest configuration within ``radius`` of it with
    V_b(q*, 0) >= ``level``, the one nearest ``start`` (a configuration) among those found, preferring
    those with V_b(q*, 0) >= ``preferred_level`` (room for a route's clearance) when there are any."""
    goal = np.asarray(goal, dtype=float)
    center, reach = robot.reach_sphere()
    gap = float(np.linalg.norm(goal - np.asarray(center))) - reach
    if gap > radius:
        return GoalReach(OUT_OF_REACH, None, None, None,
                         f"{gap:.3f} m beyond the arm's reach ball (radius {reach:.3f} m about its first joint)")
    n = robot.nq
    lo, hi = robot.q_lower, robot.q_upper
    rng = np.random.default_rng(seed)
    seeds = [np.clip(np.asarray(start, dtype=float), lo, hi)] if start is not None else []
    if start is not None:  # half the starts near the start posture (a witness the arm need not turn far for)
        near = starts // 2
        seeds += [np.clip(np.asarray(start, dtype=float) + rng.normal(0.0, NEAR_START_SPREAD, n), lo, hi)
                  for _ in range(near)]
        seeds += [rng.uniform(lo, hi) for _ in range(starts - near)]
    else:
        seeds += [rng.uniform(lo, hi) for _ in range(starts)]
    best: tuple[float, np.ndarray, float, float] | None = None
    closest = np.inf
    for q0 in seeds:
        q = _solve_ik(robot, goal, q0.copy())
        distance = float(np.linalg.norm(robot.ee_position(q) - goal))
        closest = min(closest, distance)
        if distance > min(radius, IK_TOLERANCE):
            continue
        value = float(braking.value(np.concatenate([q, np.zeros(n)])))
        if value < level:
            continue
        cost = 0.0 if start is None else float(np.linalg.norm(q - np.asarray(start, dtype=float)))
        if preferred_level is not None and value < preferred_level:
            cost += 1e6  # any witness with the room comes first
        if best is None or cost < best[0]:
            best = (cost, q, distance, value)
    if best is None:
        return GoalReach(NO_WITNESS, None, None, None,
                         f"none of {len(seeds)} IK solves gave a rest configuration at the goal with V_b >= {level:g} "
                         f"(closest end effector {closest:.3f} m); not a proof")
    _, q, distance, value = best
    return GoalReach(REACHABLE, tuple(float(c) for c in q), distance, value,
                     f"witness at rest {distance * 1000:.1f} mm from the goal, V_b = {value:.3f}")
