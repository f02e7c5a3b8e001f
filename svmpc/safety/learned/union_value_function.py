"""The arm's verified safe set as a union: the certified braking set and the verified learned extension.

    V_u(x) = max( V_b(x),  V(x, T) - delta ),

with V_b the certified braking value and V the DeepReach value.  {V_u >= 0} is the
braking set (certified analytically: braking keeps it safe forever) together with
the *extension* E = {V(., T) >= delta, V_b < 0}, which the scenario approach verifies
for the braking-lookahead policy: from a state drawn uniformly from E, with
confidence 1 - r beta, the policy reaches the braking set without failing on the true
arm within the task horizon with probability >= 1 - eps.  When no extension passes,
delta is inf and the union *is* the braking set.

The policy decides with the float32 JAX port of V_b (the code the verification rolled
out); ``value`` uses the float64 numpy V_b for the MPC's terminal row (~1e-4 apart).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec, ArmValueProblem
from svmpc.safety.arm_rollouts import rollout_policy, sample_where
from svmpc.safety.learned.checkpoint import VERIFICATION_FILE, Checkpoint, default_checkpoint_path, load_checkpoint
from svmpc.safety.learned.learned_value_function import LearnedValueFunction
from svmpc.safety.learned.lookahead_policy import LookaheadPolicy
from svmpc.safety.learned.verification import (
    VerificationRecord, make_record, required_samples, save_record, search_level, verification_rng, volume_fractions,
)
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.systems.fixed_base_arm import FixedBaseArm

UNION_MODE = "braking-union"
Progress = Callable[[str, int, int], None]


class BrakingUnionValueFunction:
    """max(V_b, V(., T) - delta) with the braking-lookahead policy; implements SafetyValueFunction."""

    def __init__(self, checkpoint: Checkpoint, scenario: ArmScenario, robot: FixedBaseArm | None = None,
                 delta: float | None = None) -> None:
        record = checkpoint.verification
        if delta is None:
            if record is None or record.mode != UNION_MODE:
                raise ArtifactError(f"{checkpoint.path}: no '{UNION_MODE}' verification for these weights; "
                                    f"run 'svmpc verify --scenario F --mode learned --value {checkpoint.path}' first")
            delta = math.inf if record.level is None else record.level
        self.record = record if record is not None and record.mode == UNION_MODE else None
        self.braking = BrakingValueFunction.from_scenario(scenario, robot)
        self.robot = self.braking.robot
        self.state_dim = self.braking.state_dim
        self.spec = ArmSafetySpec.from_scenario(scenario, self.robot)
        self.learned = LearnedValueFunction.from_checkpoint(checkpoint, ArmValueProblem(self.spec), delta)
        self.control_dt, self.plant_substeps = float(scenario.task.time_step), int(scenario.task.plant_substeps)
        self.policy = LookaheadPolicy(self.spec, self.control_dt)

    @classmethod
    def load(cls, scenario: ArmScenario, robot: FixedBaseArm | None = None, path: str | Path | None = None,
             delta: float | None = None) -> "BrakingUnionValueFunction":
        """The union from a checkpoint folder (the shipped one by default) and its verified delta."""
        folder = Path(path) if path is not None else default_checkpoint_path()
        if path is None and not _shipped_for(folder, scenario):
            raise ArtifactError(f"no learned value shipped for scenario '{scenario.name}' (the shipped one is "
                                "kuka-paper's); train one with 'svmpc value --scenario F --learned --out DIR', verify "
                                "it, and use --value learned:DIR")
        return cls(load_checkpoint(folder, scenario), scenario, robot, delta)

    @property
    def delta(self) -> float:
        """The verified level of the learned branch (inf: no extension verified)."""
        return self.learned.delta

    def describe(self) -> str:
        """One line: what is verified."""
        if self.record is None:
            return f"union with delta = {self.delta:.4g} (not from a verification record)"
        if self.record.level is None:
            return f"braking set only: no extension of the learned value verified; {self.record.note}"
        return "braking set + " + self.record.describe(f"extension {{V >= {self.record.level:.4f}}}")

    # -- the protocol -----------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """max(V_b(x), V(x, T) - delta)."""
        return self.value_and_gradient(state)[0]

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """The larger branch's value and gradient."""
        vb, gb = self.braking.value_and_gradient(state)
        vl, gl = self.learned.value_and_gradient(state)
        return (vb, gb) if vb >= vl else (vl, gl)

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Zero-order-hold torque (:meth:`FixedBaseArm.zoh_torque`) of the lookahead policy's acceleration, clipped."""
        x = self.robot.check_state(state)
        a = self.policy(x[None])[0]
        n = self.robot.nq
        tau = self.robot.zoh_torque(x[:n], x[n:], a, self.control_dt, self.plant_substeps)
        return np.clip(tau, -self.robot.torque_limits, self.robot.torque_limits)

    def batch_branches(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V_b float32 JAX port, V(., T) without delta) for many states."""
        return self.policy.braking_values(states), self.learned.batch_value_and_gradient(states)[0]


def _shipped_for(folder: Path, scenario: ArmScenario) -> bool:
    """Whether the shipped checkpoint's manifest names this scenario's safety hash (read without validation)."""
    import json

    try:
        return json.loads((folder / "manifest.json").read_text()).get("safety_hash") == scenario.safety_hash()
    except (OSError, ValueError):
        return False


def verify_union(union: BrakingUnionValueFunction, scenario: ArmScenario, command: str, eps: float = 0.01,
                 beta: float = 1e-6, seed: int = 0, volume_samples: int = 50_000,
                 braking_check_samples: int = 500, progress: Progress | None = None) -> VerificationRecord:
    """Level search for the extension: calibrate on {V >= 0, V_b < 0}, test fresh samples of {V >= delta, V_b < 0}.

    A state fails if it fails on the plant or never reaches the braking set.
    ``braking_check_samples`` braking-set states are rolled out too (a check of the certified part).
    """
    rng = verification_rng(seed)

    def sample(level: float) -> tuple[np.ndarray, np.ndarray]:
        def score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            vb, vl = union.batch_branches(x)
            return vl, (vl >= level) & (vb < 0.0)

        return sample_where(union.spec, score, required_samples(eps, beta), rng,
                            f"the extension {{V >= {level:.4g}, V_b < 0}}")

    def failures(states: np.ndarray) -> np.ndarray:
        out = rollout_policy(union.robot, union.spec, union.policy, states, scenario, progress=progress,
                             certified=lambda x: union.policy.braking_values(x) >= 0.0)
        return out.failed | (out.certified_step < 0)

    search = search_level(sample, failures, 0.0, eps, beta)
    delta = search.tests.level if search.passed else math.inf

    def braking_score(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vb = union.policy.braking_values(x)
        return vb, vb >= 0.0

    inside, _ = sample_where(union.spec, braking_score, braking_check_samples, rng, "the braking set",
                             4 * braking_check_samples + 64)
    check = int(failures(inside).sum())

    def extension(x: np.ndarray) -> np.ndarray:
        vb, vl = union.batch_branches(x)
        return (vl >= delta) & (vb < 0.0)

    volume = volume_fractions(extension, union.spec.state_box(), volume_samples, seed,
                              braking=lambda x: union.policy.braking_values(x) >= 0.0)
    volume["extension_fraction"] = volume["verified_fraction"]
    volume["ratio_union_to_braking"] = 1.0 + volume["extension_fraction"] / volume["braking_fraction"]
    return make_record(search, UNION_MODE, "braking-lookahead", scenario, scenario.task.steps, volume, seed,
                       command, beta, float, union.learned.checkpoint.params_sha256,
                       {"braking_check_samples": int(inside.shape[0]), "braking_check_violations": check})


def save_union_record(record: VerificationRecord, union: BrakingUnionValueFunction) -> Path:
    """Write ``verification.json`` beside the checkpoint's weights."""
    return save_record(record, union.learned.checkpoint.path / VERIFICATION_FILE)


def union_value_factory(scenario: ArmScenario, robot: FixedBaseArm,
                        folder: Path | None = None) -> BrakingUnionValueFunction:
    """The study's factory for ``--value learned[:DIR]``: the verified union of DIR's checkpoint (or the
    shipped one)."""
    return BrakingUnionValueFunction.load(scenario, robot, folder)
