"""The braking certificate against moving obstacles of bounded speed (passive safety).

A plan's node at time t0 (s after the movers were observed) is certified against a mover when the
braking trajectory from that node stays clear of everything the mover can reach by then:

    W(x; t0) = min over samples t_j of the braking path, spheres s, movers o of
               D_so(q(t_j)) - r_s - v_o (t0 + t_j + dt_s / 2) - (dt_s / 2) sum_i rho_si |v_i|

(D_so the distance of sphere s's centre to mover o's shape at its observed position; dt_s the samples'
spacing, the braking value's, or coarser on a path of more than MAX_SAMPLES).  Every time t in [0, T] of
the braking path is within dt_s / 2 of a sample, so the growth v_o (t0 + t) is at most
the sample's plus v_o dt_s / 2, and the centre has moved at most the slack of
:class:`~svmpc.safety.braking_value.BrakingValueFunction` from it: W >= 0 implies that no sphere
meets the mover from t0 until the arm is at rest.  After that the arm stands still, and a person
who walks into a standing arm is not stopped by any braking policy: the certificate is *passive
safety* (the robot is at rest at any contact), the notion ISO/TS 15066's speed and separation
monitoring also guarantees.

:class:`MovingBrakingValueFunction` is min(V_b, W(x; 0)): the braking value of the static world and
the movers at once (a :class:`~svmpc.safety.value_function.SafetyValueFunction`; the safe policy is
braking).  In the MPC the static part stays the braking value's (compiled) row and W(x_h; h dt) is a
row of its own (:mod:`svmpc.control.moving_obstacle_rows`).
"""

from __future__ import annotations

import numpy as np

from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.safety.braking_value import BrakingValueFunction

# Samples of the braking path at most: from speeds within the limits the stop takes well under MAX_SAMPLES
# braking-value steps (the Panda's: under 0.5 s, 50 steps); beyond, the spacing (and the slack) grows.
MAX_SAMPLES = 64


class MoverBrakingTerm:
    """W(x; t0) of the module docstring, with the gradient of its active (sample, sphere, mover) term."""

    def __init__(self, braking: BrakingValueFunction, clearance: ArmMoverClearance) -> None:
        self.braking = braking
        self.clearance = clearance
        self.n = braking.n
        self._radii = braking.collision.spheres.reach_radii()  # (m, n)

    def sample_times(self, v: np.ndarray) -> np.ndarray:
        """0, dt, 2 dt, ... and the stop T, dt the braking value's sample step or T / MAX_SAMPLES if larger
        (a solver's iterate far beyond the speed limits brakes for long: coarser samples, larger slack)."""
        horizon = float(np.max(self.braking.stop_times(v)))
        step = max(self.braking.sample_dt, horizon / MAX_SAMPLES)
        count = int(np.ceil(horizon / step - 1e-12))
        return np.append(np.arange(count) * step, horizon)

    def value(self, state: np.ndarray, start_time: float = 0.0) -> float:
        """W(x; start_time)."""
        return self._evaluate(self.braking.robot.check_state(state), start_time, gradient=False)[0]

    def value_and_gradient(self, state: np.ndarray, start_time: float = 0.0) -> tuple[float, np.ndarray]:
        """W(x; start_time) and its gradient (2n,)."""
        value, grad = self._evaluate(self.braking.robot.check_state(state), start_time, gradient=True)
        assert grad is not None
        return value, grad

    def _evaluate(self, x: np.ndarray, start_time: float, gradient: bool) -> tuple[float, np.ndarray | None]:
        braking, n = self.braking, self.n
        q, v = x[:n], x[n:]
        b, ti = braking.deceleration(v), braking.stop_times(v)
        s = np.sign(v)
        times = self.sample_times(v)
        half = 0.5 * (float(np.max(np.diff(times))) if len(times) > 1 else braking.sample_dt)
        slack = half * (self._radii @ np.abs(v))  # (m,)
        tau = np.minimum(times[:, None], ti[None, :])
        qt = q + v * tau - 0.5 * s * b * tau**2  # (T, n)
        clear = self.clearance.pair_distances_along(qt, start_time + times + half)  # (T, m, k)
        bounded = clear - slack[None, :, None]
        sample, sphere, mover = np.unravel_index(int(np.argmin(bounded)), bounded.shape)
        value = float(bounded[sample, sphere, mover])
        if not gradient:
            return value, None
        t = float(times[sample])
        tau_best = np.minimum(t, ti)
        q_best = q + v * tau_best - 0.5 * s * b * tau_best**2
        _, jacobians = self.clearance.pair_distances_and_jacobians(q_best, start_time + t + half)
        g_q = jacobians[sphere * self.clearance.observations.count + mover]
        grad = np.zeros(2 * n)
        grad[:n] = g_q
        grad[n:] = g_q * tau_best - half * self._radii[sphere] * s
        if sample == len(times) - 1 and len(times) > 1:  # the stop T = max_i t_i: the mover grows while braking lasts
            slowest = int(np.argmax(ti))
            grad[n + slowest] -= self.clearance.observations.speeds()[mover] * s[slowest] / b[slowest]
        return value, grad


class MovingBrakingValueFunction:
    """min(V_b(x), W(x; 0)): the braking value among static obstacles and movers; its safe policy brakes."""

    def __init__(self, braking: BrakingValueFunction, term: MoverBrakingTerm) -> None:
        self.braking = braking
        self.term = term
        self.state_dim = braking.state_dim

    def value(self, state: np.ndarray) -> float:
        """min(V_b, W(x; 0))."""
        return min(self.braking.value(state), self.term.value(state))

    def value_and_gradient(self, state: np.ndarray, extrapolate: bool = False) -> tuple[float, np.ndarray]:
        """The smaller term and its gradient."""
        static = self.braking.value_and_gradient(state, extrapolate)
        moving = self.term.value_and_gradient(state)
        return static if static[0] <= moving[0] else moving

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """The braking policy's torque."""
        return self.braking.safe_control(state)
