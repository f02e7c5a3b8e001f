"""The arm's verified safe set as a union: the certified braking set and the verified learned extension.

    V_u(x) = max( V_b(x),  V(x, T) - delta ),

with V_b the certified braking value and V the learned value.  {V_u >= 0} is the
braking set {V_b >= 0} (certified analytically: braking keeps it safe forever)
together with the *extension* E = {V(., T) >= delta} minus the braking set,
which scenario-based verification certifies for the braking-lookahead policy
(:mod:`~svmpc.safety.learned.lookahead_policy`): from a state drawn uniformly
from E, with confidence 1 - beta, the policy reaches the braking set without
failing on the true arm dynamics within the task horizon with probability at
least 1 - eps -- and then braking keeps it safe forever.  By construction the
union is never smaller than the braking set, and SV-MPC with V_u can plan into
the extension where braking alone would refuse.

The safe policy is the lookahead policy: braking inside the braking set, the
best one-step manoeuvre into it outside.  It decides with the float32 JAX port
of V_b (the same code the verification rolled out); ``value`` uses the float64
numpy V_b for the MPC's terminal row (they agree to ~1e-4).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from svmpc.config.kuka_scenario import KukaScenario
from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.checkpoint import Checkpoint, default_checkpoint_path, load_checkpoint
from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.learned.lookahead_policy import LookaheadPolicy
from svmpc.safety.learned.verification import describe_extension_record
from svmpc.systems.kuka_iiwa import NQ, NX, KukaIiwa

UNION_MODE = "braking-union"


class BrakingUnionValueFunction:
    """max(V_b, V(., T) - delta) with the braking-lookahead policy; implements SafetyValueFunction."""

    state_dim = NX

    def __init__(self, learned: LearnedValueFunction, braking: BrakingValueFunction) -> None:
        self.learned = learned
        self.braking = braking
        self.robot = learned.robot
        self.policy = LookaheadPolicy(learned.spec, learned.control_dt)

    @classmethod
    def load(cls, scenario: KukaScenario, robot: KukaIiwa | None = None, path=None,
             delta: float | None = None) -> "BrakingUnionValueFunction":
        """The union from a checkpoint folder (the shipped one by default); see :meth:`from_checkpoint`."""
        folder = Path(path) if path is not None else default_checkpoint_path()
        return cls.from_checkpoint(load_checkpoint(folder, scenario), scenario, robot, delta)

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint, scenario: KukaScenario, robot: KukaIiwa | None = None,
                        delta: float | None = None) -> "BrakingUnionValueFunction":
        """The union from loaded weights whose verification record is of the union mode (or an explicit delta)."""
        if delta is None:
            record = checkpoint.verification
            if record is None or record.get("mode") != UNION_MODE:
                raise ArtifactError(f"{checkpoint.path}: no '{UNION_MODE}' verification for these weights; "
                                    "run 'svmpc verify kuka' first")
            # no verified extension: delta = inf, and the union is the braking set
            delta = math.inf if record["delta"] is None else float(record["delta"])
        learned = LearnedValueFunction(checkpoint, scenario, robot, delta=delta)
        return cls(learned, BrakingValueFunction.from_scenario(scenario, learned.robot))

    @property
    def delta(self) -> float:
        """The verified level of the learned branch."""
        return self.learned.delta

    def describe(self) -> str:
        """One line: what is verified (from the checkpoint's record)."""
        record = self.learned.checkpoint.verification or {}
        if record.get("mode") != UNION_MODE:
            return f"union with delta = {self.delta:.4g} (not from a verification record)"
        what = "" if record.get("delta") is None else f"extension {{V >= {record['delta']:.4f}}}"
        return describe_extension_record(record, "delta", what)

    # -- the protocol -----------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """max(V_b(x), V(x, T) - delta)."""
        return max(self.braking.value(state), self.learned.value(state))

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """The larger branch's value and gradient."""
        vb, gb = self.braking.value_and_gradient(state)
        vl, gl = self.learned.value_and_gradient(state)
        return (vb, gb) if vb >= vl else (vl, gl)

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Zero-order-hold torque (:meth:`KukaIiwa.zoh_torque`) of the lookahead policy's acceleration, clipped."""
        x = self.robot.check_state(state)
        a = self.policy(x[None])[0]
        tau = self.robot.zoh_torque(x[:NQ], x[NQ:], a, self.learned.control_dt, self.learned.plant_substeps)
        return np.clip(tau, -self.robot.torque_limits, self.robot.torque_limits)

    # -- batches (verification, volumes) ------------------------------------------
    def batch_branches(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V_b float32 JAX port, V(., T) without delta) for many states."""
        vb = self.policy.braking_values(states)
        vl, _ = self.learned.batch_value_and_gradient(states)
        return vb, vl
