"""A certified (conservative) safety value function for the arm: brake every joint at once.

From x = (q, v) the *braking policy* decelerates every joint i at the bound of
the acceleration box that opposes its motion (a_lo_i while v_i > 0, a_hi_i while
v_i < 0) until it is at rest, then holds still.  Joint i stops after
t_i = |v_i| / b_i (b_i the deceleration) at q_i + v_i |v_i| / (2 b_i), moving
monotonically.  Then

    V_b(x) = min( min_k d(FK(q(t_k))) - (dt_s / 2) sum_i rho_i |v_i|,
                  stop margins q_stop - q_lo, q_hi - q_stop,
                  speed margins v_max - |v| )

with samples t_k every dt_s up to T = max_i t_i, d the cylinder's signed
distance and rho_i a bound on the distance of the end effector from axis i.
Between samples the end effector moves at most (dt_s / 2) sum_i rho_i |v_i| from
the nearest sample and d is 1-Lipschitz, so the sampled minimum minus that term
is a lower bound of the continuous minimum: V_b(x) >= 0 implies the braking
trajectory keeps the end effector out of the cylinder, the joints in range and
the speeds within limits, and then the arm rests safely forever.

**Soundness condition.**  The braking policy is admissible only if the torque
limits can realise it: |RNEA(q(t), v(t), a_brake(t))_i| <= tau_max_i along the
braking trajectory (and |g(q_stop)| <= tau_max at rest).  With the iiwa's torque
limits and accelerations of a few rad/s^2 this holds with a wide margin;
:meth:`BrakingValueFunction.torque_margin` measures it (checked on samples in
the tests and reported by the study).  Under that condition {V_b >= 0} is a
subset of the true safe set: sound, and conservative (braking is one policy, not
the best one).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable, Union

import numpy as np

from svmpc.errors import ConfigError
from svmpc.systems.cylinder_failure_set import CylinderFailureSet
from svmpc.systems.kuka_iiwa import NQ, NX, KukaIiwa

if TYPE_CHECKING:
    from svmpc.config.kuka_scenario import KukaScenario


RelaxationFn = Callable[[np.ndarray], tuple[float, np.ndarray]]  # x -> (c(x) >= 0, dc/dx)
Relaxation = Union[float, RelaxationFn]


def braking_acceleration(v: np.ndarray, a_lo: np.ndarray, a_hi: np.ndarray, control_dt: float) -> np.ndarray:
    """The braking policy's accelerations for speeds v (any leading shape): each joint decelerates at the
    bound opposing its motion, without reversing within one control step."""
    return -np.sign(v) * np.minimum(np.where(v > 0.0, -a_lo, a_hi), np.abs(v) / control_dt)


class BrakingValueFunction:
    """V_b for the iiwa with a cylinder obstacle; implements SafetyValueFunction."""

    state_dim = NX

    def __init__(
        self,
        robot: KukaIiwa,
        failure: CylinderFailureSet,
        acceleration_lower: np.ndarray,
        acceleration_upper: np.ndarray,
        torque_limits: np.ndarray | None = None,
        sample_dt: float = 0.01,
        control_dt: float = 0.01,
        plant_substeps: int = 10,
        cylinder_relaxation: Relaxation = 0.0,
    ) -> None:
        self.robot = robot
        self.failure = failure
        self.a_lo = np.asarray(acceleration_lower, dtype=float)
        self.a_hi = np.asarray(acceleration_upper, dtype=float)
        if self.a_lo.shape != (NQ,) or self.a_hi.shape != (NQ,):
            raise ConfigError("braking value: acceleration bounds must have 6 entries each")
        if not (np.all(self.a_lo < 0.0) and np.all(self.a_hi > 0.0)):
            raise ConfigError("braking value: need acceleration_lower < 0 < acceleration_upper")
        if not (sample_dt > 0.0 and control_dt > 0.0):
            raise ConfigError("braking value: sample_dt and control_dt must be > 0")
        self.tau_max = robot.torque_limits if torque_limits is None else np.asarray(torque_limits, float)
        self.sample_dt = float(sample_dt)
        self.control_dt = float(control_dt)
        self.plant_substeps = int(plant_substeps)
        if callable(cylinder_relaxation):
            self._relaxation: RelaxationFn = cylinder_relaxation
        else:
            c = float(cylinder_relaxation)
            if not (math.isfinite(c) and c >= 0.0):
                raise ConfigError("braking value: cylinder_relaxation must be finite and >= 0")
            zero = np.zeros(NX)
            self._relaxation = lambda _x: (c, zero)

    @classmethod
    def from_scenario(cls, scenario: "KukaScenario", robot: KukaIiwa | None = None) -> "BrakingValueFunction":
        """V_b of an arm scenario (its cylinder, acceleration box, torque limits and control step)."""
        robot = robot or KukaIiwa(scenario.arm.tool_offset)
        return cls(
            robot,
            CylinderFailureSet(scenario.cylinder),
            np.array(scenario.arm.acceleration_lower),
            np.array(scenario.arm.acceleration_upper),
            np.array(scenario.arm.torque_limits),
            control_dt=scenario.task.time_step,
            plant_substeps=scenario.task.plant_substeps,
        )

    def relaxed(self, cylinder_relaxation: Relaxation) -> "BrakingValueFunction":
        """The same braking value with its cylinder term relaxed by ``cylinder_relaxation`` (m).

        A constant c >= 0, or a function x -> (c(x), dc/dx) with c(x) >= 0 (a relaxation field).
        """
        return BrakingValueFunction(self.robot, self.failure, self.a_lo, self.a_hi, self.tau_max, self.sample_dt,
                                    self.control_dt, self.plant_substeps, cylinder_relaxation)

    # -- braking trajectory -------------------------------------------------
    def deceleration(self, v: np.ndarray) -> np.ndarray:
        """b_i > 0, the deceleration magnitude each joint brakes with."""
        return np.where(v > 0.0, -self.a_lo, self.a_hi)

    def stop_times(self, v: np.ndarray) -> np.ndarray:
        """t_i = |v_i| / b_i."""
        return np.abs(v) / self.deceleration(v)

    def braking_state(self, x: np.ndarray, t: float) -> np.ndarray:
        """The state reached after braking for t seconds from x."""
        q, v = x[:NQ], x[NQ:]
        b, ti = self.deceleration(v), self.stop_times(v)
        tau = np.minimum(t, ti)
        s = np.sign(v)
        return np.concatenate([q + v * tau - 0.5 * s * b * tau**2, v - s * b * tau])

    def sample_times(self, v: np.ndarray) -> np.ndarray:
        """0, dt_s, 2 dt_s, ... and T = max_i t_i (the last sample)."""
        horizon = float(np.max(self.stop_times(v)))
        count = int(math.ceil(horizon / self.sample_dt - 1e-12))
        return np.append(np.arange(count) * self.sample_dt, horizon)

    # -- the protocol ---------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """V_b(x)."""
        return self._evaluate(self.robot.check_state(state), gradient=False)[0]

    def value_and_gradient(
        self, state: np.ndarray, extrapolate: bool = False
    ) -> tuple[float, np.ndarray]:
        """V_b(x) and the gradient of its active term (V_b is defined on all of R^12)."""
        value, grad = self._evaluate(self.robot.check_state(state), gradient=True)
        return value, grad

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Zero-order-hold torque (:meth:`KukaIiwa.zoh_torque`) realising the braking acceleration as the mean
        over one control step (no overshoot past rest), clipped."""
        x = self.robot.check_state(state)
        q, v = x[:NQ], x[NQ:]
        a = braking_acceleration(v, self.a_lo, self.a_hi, self.control_dt)
        tau = self.robot.zoh_torque(q, v, a, self.control_dt, self.plant_substeps)
        return np.clip(tau, -self.tau_max, self.tau_max)

    # -- soundness ------------------------------------------------------------
    def torque_margin(self, state: np.ndarray) -> float:
        """min over the sampled braking trajectory of min_i (tau_max_i - |tau_i|) (N·m).

        >= 0 means the torque limits realise the braking policy from this state
        (the soundness condition of V_b), including holding still at rest.
        """
        x = self.robot.check_state(state)
        v0 = x[NQ:]
        ti = self.stop_times(v0)
        b = self.deceleration(v0)
        s = np.sign(v0)
        margin = math.inf
        for t in np.append(self.sample_times(v0), np.max(ti) + 1.0):
            xt = self.braking_state(x, float(t))
            a = np.where(t < ti, -s * b, 0.0)
            tau = self.robot.inverse_dynamics(xt[:NQ], xt[NQ:], a)
            margin = min(margin, float(np.min(self.tau_max - np.abs(tau))))
        return margin

    # -- implementation -------------------------------------------------------
    def _speed_bound(self, v: np.ndarray) -> float:
        return 0.5 * self.sample_dt * float(self.robot.reach_radii @ np.abs(v))

    def _evaluate(self, x: np.ndarray, gradient: bool) -> tuple[float, np.ndarray | None]:
        robot = self.robot
        q, v = x[:NQ], x[NQ:]
        b, ti = self.deceleration(v), self.stop_times(v)
        s = np.sign(v)
        slack = self._speed_bound(v)
        best, best_t, now = math.inf, 0.0, math.inf
        for t in self.sample_times(v):  # the first sample is t = 0: the distance now
            tau = np.minimum(t, ti)
            qt = q + v * tau - 0.5 * s * b * tau**2
            d = self.failure.signed_distance(robot.ee_position(qt))
            now = d if t == 0.0 else now
            if d < best:
                best, best_t = d, float(t)
        relaxation, relaxation_grad = self._relaxation(x)
        cyl_value = best - slack + relaxation
        now_active = False
        if relaxation > 0.0 and now < cyl_value:  # relaxed: still outside the cylinder now
            cyl_value, best_t, now_active = now, 0.0, True
        q_stop = q + v * ti - 0.5 * s * b * ti**2
        stop_margins = np.concatenate([q_stop - robot.q_lower, robot.q_upper - q_stop])
        speed_margins = robot.v_max - np.abs(v)
        i_stop, i_speed = int(np.argmin(stop_margins)), int(np.argmin(speed_margins))
        terms = (cyl_value, float(stop_margins[i_stop]), float(speed_margins[i_speed]))
        active = int(np.argmin(terms))
        value = terms[active]
        if not gradient:
            return value, None
        grad = np.zeros(NX)
        if active == 0:
            tau = np.minimum(best_t, ti)
            qt = q + v * tau - 0.5 * s * b * tau**2
            p, jac = robot.ee_position_jacobian(qt)
            _, g_p = self.failure.signed_distance_and_gradient(p)
            g_q = g_p @ jac
            grad[:NQ] = g_q
            # d q_i(t) / d v_i = min(t, t_i) for the fixed sample time t
            grad[NQ:] = 0.0 if now_active else g_q * tau - 0.5 * self.sample_dt * robot.reach_radii * s
            if not now_active:
                grad += relaxation_grad
        elif active == 1:
            j = i_stop % NQ
            sign = 1.0 if i_stop < NQ else -1.0
            grad[j] = sign
            grad[NQ + j] = sign * ti[j]  # d q_stop / d v = |v| / b = t_i
        else:
            grad[NQ + i_speed] = -s[i_speed]
        return value, grad
