"""Rollouts of a batch policy on the true arm (the verification's plant) and sampling of the arm's sets."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, clearance
from svmpc.safety.superlevel_sampling import sample_box_where
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import ZOH_CORRECTIONS, FixedBaseArm

Progress = Callable[[str, int, int], None]
BatchPolicy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class RolloutOutcome:
    """Per state: failed?, the step of the first failure (-1 if none), the minimum clearance
    and (when asked) the first step in a certified set (-1 if never)."""

    failed: np.ndarray
    failure_step: np.ndarray
    min_distance: np.ndarray
    certified_step: np.ndarray | None = None


def rollout_policy(robot: FixedBaseArm, spec: ArmSafetySpec, policy: BatchPolicy, states: np.ndarray,
                   scenario: ArmScenario, certified: Callable[[np.ndarray], np.ndarray] | None = None,
                   progress: Progress | None = None, alive_only: bool = True,
                   zoh_corrections: int = ZOH_CORRECTIONS) -> RolloutOutcome:
    """Roll every state out with a batch policy (states -> accelerations) on the true dynamics.

    Zero-order hold of the torque realising the policy's acceleration as the step's mean
    (:meth:`FixedBaseArm.zoh_torque`, clipped), integrated like the study's plant
    (``plant_substeps`` semi-implicit Euler ABA substeps, pinocchio) for the task
    horizon; every substep is checked (every sphere against every obstacle via the batched
    JAX FK, ~1e-7 m from pinocchio; joint ranges; speeds).  With ``certified`` (states -> bool),
    ``certified_step`` is the first control step in that set.  The policy sees only
    the states still alive unless ``alive_only`` is False (all rows: fixed shapes).
    ``zoh_corrections=0`` holds plain RNEA torques instead (for comparison only).
    """
    task = scenario.task
    sub = task.plant_substeps
    nq = robot.nq
    distance = jax.jit(jax.vmap(lambda q: clearance(spec, q)))
    x = np.array(states, dtype=float)
    n = x.shape[0]
    failed = np.zeros(n, bool)
    first, reached, min_d = np.full(n, -1), np.full(n, -1), np.full(n, np.inf)
    tau_max, v_limit = robot.torque_limits, robot.v_max * (1.0 + 1e-3)
    for step in range(task.steps):
        alive = np.flatnonzero(~failed)
        if alive.size == 0:
            break
        if certified is not None:
            reached[np.asarray(certified(x), bool) & (reached < 0) & ~failed] = step
        if alive_only:
            accels = np.zeros((n, nq))
            accels[alive] = policy(x[alive])
        else:
            accels = policy(x)
        qs = np.repeat(x[:, None, :nq], sub, axis=1)
        vs = np.zeros((n, sub, nq))
        for i in alive:
            q, v = x[i, :nq], x[i, nq:]
            tau = np.clip(robot.zoh_torque(q, v, accels[i], task.time_step, sub, zoh_corrections), -tau_max, tau_max)
            qs[i], vs[i] = robot.flow(q, v, tau, task.time_step, sub)
            x[i, :nq], x[i, nq:] = qs[i, -1], vs[i, -1]
        d = np.asarray(distance(jnp.asarray(qs.reshape(-1, nq), jnp.float32)), float).reshape(n, sub)[alive]
        qa, va = qs[alive], vs[alive]
        min_d[alive] = np.minimum(min_d[alive], d.min(axis=1))
        bad = (d < 0.0).any(axis=1)
        bad |= ((qa < robot.q_lower) | (qa > robot.q_upper)).any(axis=(1, 2))
        bad |= (np.abs(va) > v_limit).any(axis=(1, 2))
        failed[alive[bad]] = True
        first[alive[bad]] = step
        if progress is not None:
            progress("rollouts", step + 1, task.steps)
    if certified is not None:
        reached[np.asarray(certified(x), bool) & (reached < 0) & ~failed] = task.steps
    return RolloutOutcome(failed, first, min_d, reached)


def sample_where(spec: ArmSafetySpec, score: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], count: int,
                 rng: np.random.Generator, what: str, chunk: int = 16_384,
                 max_draws: int = 2_000_000) -> tuple[np.ndarray, np.ndarray]:
    """``count`` states uniform over {score's mask} in the arm's state box, and their scores."""
    lo, hi = spec.state_box()
    states, scores, _ = sample_box_where(score, lo, hi, count, rng, chunk, max_draws, what)
    return states, scores
