"""The learned, verified safety value function of the arm (implements SafetyValueFunction).

``value(x) = V(x, T) - delta``: the network's value at the trained time-to-go T
shifted by the verified level delta, so SV-MPC's terminal row
``value(x_h) >= margin`` means ``V(x_h, T) >= delta + margin`` and the safe set
{value >= 0} is exactly the verified {V >= delta}.  Single-state queries run a
float64 numpy forward pass (pinocchio FK for l); batches run in JAX (float32).
The safe policy is bang-bang on the speed gradient, a_i = a_hi_i if dV/dv_i > 0
else a_lo_i (optionally a joint whose own range value is within ``range_guard`` of
V brakes instead), turned into the zero-order-hold torque that realises it over the control step
(:meth:`KukaIiwa.zoh_torque`) and clipped to the torque limits.
The verification record fixes delta and range_guard together: they are verified
as a pair.
"""

from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from svmpc.config.kuka_scenario import KukaScenario
from svmpc.errors import ArtifactError
from svmpc.safety.braking_value import braking_acceleration
from svmpc.safety.learned.arm_hj_residual import ArmSafetySpec
from svmpc.safety.learned.checkpoint import Checkpoint, default_checkpoint_path, load_checkpoint
from svmpc.safety.learned.network import apply_numpy
from svmpc.safety.learned.value_model import ValueModel
from svmpc.systems.cylinder_failure_set import CylinderFailureSet
from svmpc.systems.kuka_iiwa import NQ, NX, KukaIiwa


class LearnedValueFunction:
    """V(x, T) - delta from a checkpoint; implements SafetyValueFunction."""

    state_dim = NX

    def __init__(self, checkpoint: Checkpoint, scenario: KukaScenario, robot: KukaIiwa | None = None,
                 delta: float | None = None, range_guard: float | None = None) -> None:
        self.checkpoint = checkpoint
        self.robot = robot or KukaIiwa(scenario.arm.tool_offset)
        self.spec = ArmSafetySpec.from_scenario(scenario, self.robot)
        self.failure = CylinderFailureSet(scenario.cylinder)
        self.model = ValueModel(self.spec, checkpoint.network, checkpoint.horizon, checkpoint.output_scale)
        if delta is None:
            if checkpoint.verification is None:
                raise ArtifactError(f"{checkpoint.path}: not verified for these weights; run 'svmpc verify kuka' first")
            if checkpoint.verification.get("mode") is not None:
                raise ArtifactError(f"{checkpoint.path}: verified as '{checkpoint.verification['mode']}', not alone; "
                                    "load it with BrakingUnionValueFunction or pass delta")
            delta = float(checkpoint.verification["delta"])
        self.delta = float(delta)
        if range_guard is None:
            range_guard = float((checkpoint.verification or {}).get("range_guard", 0.0))
        self.range_guard = float(range_guard)
        self.control_dt = float(scenario.task.time_step)
        self.plant_substeps = int(scenario.task.plant_substeps)
        self.speed_fraction = 0.98  # the MPC's speed back-off
        self.a_lo = np.asarray(self.spec.a_lower)
        self.a_hi = np.asarray(self.spec.a_upper)
        lo, hi = self.spec.state_box()
        self._centre, self._half = (lo + hi) / 2, (hi - lo) / 2
        self._params64 = [(w.astype(np.float64), b.astype(np.float64)) for w, b in checkpoint.params]
        self._jax_params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in checkpoint.params]
        self._batched = self.model.batched_value_and_grad()

    @classmethod
    def load(cls, scenario: KukaScenario, robot: KukaIiwa | None = None, path: str | Path | None = None,
             delta: float | None = None, range_guard: float | None = None) -> "LearnedValueFunction":
        """Load a checkpoint (the shipped one by default) with its verified delta and policy setting."""
        folder = Path(path) if path is not None else default_checkpoint_path()
        return cls(load_checkpoint(folder, scenario), scenario, robot, delta, range_guard)

    # -- the protocol -----------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """V(x, T) - delta."""
        return self.raw_value_and_gradient(self.robot.check_state(state))[0] - self.delta

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """V(x, T) - delta and its gradient (defined on all of R^12: l < 0 outside the box)."""
        value, grad = self.raw_value_and_gradient(self.robot.check_state(state))
        return value - self.delta, grad

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Zero-order-hold torque (:meth:`KukaIiwa.zoh_torque`) of the bang-bang acceleration maximising
        grad_v V . a, clipped."""
        x = self.robot.check_state(state)
        a = self.batch_policy_acceleration(x[None])[0]
        tau = self.robot.zoh_torque(x[:NQ], x[NQ:], a, self.control_dt, self.plant_substeps)
        return np.clip(tau, -self.robot.torque_limits, self.robot.torque_limits)

    # -- beyond the protocol ------------------------------------------------------
    def policy_acceleration(self, grad_v: np.ndarray) -> np.ndarray:
        """argmax_a grad_v . a over the acceleration box (a_lo where the gradient is <= 0)."""
        return np.where(grad_v > 0.0, self.a_hi, self.a_lo)

    def batch_policy_acceleration(self, states: np.ndarray) -> np.ndarray:
        """The safe policy's accelerations for many states (n, 6).

        Bang-bang on dV/dv, never pushing a speed past 98% of its limit within one
        control step; with ``range_guard`` > 0, a joint whose own range value
        (towards the limit it moves to) is within ``range_guard`` of V brakes instead
        (no overshoot past rest within one control step).
        """
        states = np.asarray(states, float).reshape(-1, NX)
        values, grads = self.batch_value_and_gradient(states)
        accel = np.where(grads[:, NQ:] > 0.0, self.a_hi, self.a_lo)
        q, v = states[:, :NQ], states[:, NQ:]
        # never accelerate past the speed limit within one control step (a state-dependent bound)
        cap = self.speed_fraction * self.robot.v_max
        accel = np.clip(accel, np.minimum((-cap - v) / self.control_dt, 0.0), np.maximum((cap - v) / self.control_dt, 0.0))
        if self.range_guard <= 0.0:
            return accel
        b = np.where(v > 0.0, -self.a_lo, self.a_hi)
        stop = q + v * np.abs(v) / (2.0 * b)
        towards = np.where(v > 0.0, self.robot.q_upper - stop, stop - self.robot.q_lower)
        brake = braking_acceleration(v, self.a_lo, self.a_hi, self.control_dt)
        near = towards <= values[:, None] + self.range_guard
        return np.where(near, brake, accel)

    def raw_value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """V(x, T) (without delta) and dV/dx, float64 numpy."""
        tau = self.model.horizon
        l, g_l = self._bound_and_gradient(x, tau)
        z = np.concatenate([(x - self._centre) / self._half, [1.0]])
        out, g_z = apply_numpy(self._params64, z, self.model.network.omega0)
        soft = math.log1p(math.exp(-abs(out))) + max(out, 0.0)
        sigmoid = 1.0 / (1.0 + math.exp(-out))
        scale = tau * self.model.output_scale
        grad = g_l - scale * sigmoid * g_z[:NX] / self._half
        return l - scale * soft, grad

    def batch_value_and_gradient(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """V(x, T) (without delta) and dV/dx for many states (JAX, float32)."""
        states = np.asarray(states, np.float32).reshape(-1, NX)
        values, grads = self._batched(self._jax_params, jnp.asarray(states), jnp.float32(self.model.horizon))
        return np.asarray(values, np.float64), np.asarray(grads, np.float64)

    def _bound_and_gradient(self, x: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
        """B(x, tau) of the value model (cylinder now, exact per-joint range values, speeds) and dB/dx."""
        robot = self.robot
        q, v = x[:NQ], x[NQ:]
        p, jac = robot.ee_position_jacobian(q)
        d, g_p = self.failure.signed_distance_and_gradient(p)
        b_down, b_up = -self.a_lo, self.a_hi
        u_up, u_lo = np.maximum(v, 0.0), np.maximum(-v, 0.0)
        t_up, t_lo = np.minimum(tau, u_up / b_down), np.minimum(tau, u_lo / b_up)
        upper = robot.q_upper - q - u_up * t_up + 0.5 * b_down * t_up**2
        lower = q - robot.q_lower - u_lo * t_lo + 0.5 * b_up * t_lo**2
        terms = np.concatenate([[d], lower, upper, robot.v_max - np.abs(v)])
        k = int(np.argmin(terms))
        grad = np.zeros(NX)
        if k == 0:
            grad[:NQ] = g_p @ jac
        elif k <= NQ:  # lower side of joint j: d/dq = 1, d/dv = t* where v < 0
            j = k - 1
            grad[j], grad[NQ + j] = 1.0, t_lo[j] if v[j] < 0.0 else 0.0
        elif k <= 2 * NQ:  # upper side: d/dq = -1, d/dv = -t* where v > 0
            j = k - 1 - NQ
            grad[j], grad[NQ + j] = -1.0, -t_up[j] if v[j] > 0.0 else 0.0
        else:
            j = k - 1 - 2 * NQ
            grad[NQ + j] = -np.sign(v[j])
        return float(terms[k]), grad


def learned_value_factory(scenario: KukaScenario, robot: KukaIiwa):
    """The study's factory for ``--value learned-union``: the shipped, verified checkpoint.

    A checkpoint verified in the union mode gives the union with the braking set
    (:class:`~svmpc.safety.learned.union_value_function.BrakingUnionValueFunction`),
    one verified alone gives :class:`LearnedValueFunction`.
    """
    from svmpc.safety.learned.union_value_function import UNION_MODE, BrakingUnionValueFunction

    checkpoint = load_checkpoint(default_checkpoint_path(), scenario)
    if (checkpoint.verification or {}).get("mode") == UNION_MODE:
        return BrakingUnionValueFunction.from_checkpoint(checkpoint, scenario, robot)
    return LearnedValueFunction(checkpoint, scenario, robot)
