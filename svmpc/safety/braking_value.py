"""A certified (conservative) safety value function for any arm: brake every joint at once.

From x = (q, v) the *braking policy* decelerates every joint i at the bound of
the acceleration box that opposes its motion (a_lo_i while v_i > 0, a_hi_i while
v_i < 0) until it is at rest, then holds still.  Joint i stops after
t_i = |v_i| / b_i (b_i the deceleration) at q_i + v_i |v_i| / (2 b_i), moving
monotonically.  Then

    V_b(x) = min( min_s [ min_k D_s(q(t_k)) - (dt_s / 2) sum_i rho_si |v_i| ],
                  stop margins q_stop - q_lo, q_hi - q_stop,
                  speed margins v_max - |v|,
                  min_ij [ min_k D_ij(q(t_k)) - (dt_s / 2) sum_l (rho_il + rho_jl) |v_l| ] )

with samples t_k every dt_s up to T = max_i t_i, D_s the signed distance of
collision sphere s to the nearest obstacle (distance of its centre minus its
radius; the paper's end effector is one sphere of radius 0) and rho_si a bound
on the distance of sphere s's centre from joint axis i.  While braking the speeds
only shrink, so between samples centre s moves at most (dt_s / 2) sum_i rho_si
|v_i| from the nearest sample, and D_s is 1-Lipschitz in the centre: the sampled
minimum minus that term is a lower bound of the continuous minimum.  V_b(x) >= 0
implies the braking trajectory keeps every sphere out of every obstacle, the
joints in range and the speeds within limits, and then the arm rests safely
forever.  With self-collision on (``collision.self_collision``) the last term
adds the arm's own sphere pairs (D_ij = |c_i - c_j| - r_i - r_j,
svmpc.geometry.self_collision): both centres move, so the inter-sample bound
is the sum of the two spheres' rho, and D_ij is 1-Lipschitz in each centre.

**Soundness condition.**  The braking policy is admissible only if the torque
limits can realise it: |RNEA(q(t), v(t), a_brake(t))_i| <= tau_max_i along the
braking trajectory (and |g(q_stop)| <= tau_max at rest).  With the iiwa's torque
limits and accelerations of a few rad/s^2 this holds with a wide margin;
:meth:`BrakingValueFunction.torque_margin` measures it (checked on samples in
the tests, reported by the study for every scenario).  Under that condition {V_b >= 0} is a
subset of the true safe set: sound, and conservative (braking is one policy, not
the best one).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from svmpc.config.limits import BRAKING_SAMPLE_STEP, MAX_BRAKING_SAMPLES
from svmpc.errors import ConfigError, StateError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.systems.fixed_base_arm import FixedBaseArm

if TYPE_CHECKING:
    from svmpc.scenarios.arm_scenario import ArmScenario

# Braking-path samples: 1,000 s of braking at the default 0.01 s (as native/braking_value.hpp).  An arm
# scenario's box is checked against it when parsed (svmpc.scenarios.arm_scenario.check_braking_time); here
# it refuses a diverged solver iterate's endless path.
MAX_SAMPLES = MAX_BRAKING_SAMPLES
_SELF_CHUNK = 2048  # braking-path samples per vectorised evaluation of the self pairs


def braking_acceleration(v: np.ndarray, a_lo: np.ndarray, a_hi: np.ndarray, control_dt: float) -> np.ndarray:
    """The braking policy's accelerations for speeds v (any leading shape): each joint decelerates at the
    bound opposing its motion, without reversing within one control step."""
    return -np.sign(v) * np.minimum(np.where(v > 0.0, -a_lo, a_hi), np.abs(v) / control_dt)


class BrakingValueFunction:
    """V_b of an arm with collision spheres among obstacles; implements SafetyValueFunction."""

    def __init__(
        self,
        robot: FixedBaseArm,
        collision: ArmCollision,
        acceleration_lower: np.ndarray,
        acceleration_upper: np.ndarray,
        torque_limits: np.ndarray | None = None,
        sample_dt: float = BRAKING_SAMPLE_STEP,
        control_dt: float = 0.01,
        plant_substeps: int = 10,
        cylinder_relaxation: float = 0.0,
        decel_error: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.collision = collision
        self.n = robot.nq
        self.state_dim = 2 * self.n
        self.a_lo = np.asarray(acceleration_lower, dtype=float)
        self.a_hi = np.asarray(acceleration_upper, dtype=float)
        if self.a_lo.shape != (self.n,) or self.a_hi.shape != (self.n,):
            raise ConfigError(f"braking value: acceleration bounds must have {self.n} entries each")
        if not (np.all(self.a_lo < 0.0) and np.all(self.a_hi > 0.0)):
            raise ConfigError("braking value: need acceleration_lower < 0 < acceleration_upper")
        if not (sample_dt > 0.0 and control_dt > 0.0):
            raise ConfigError("braking value: sample_dt and control_dt must be > 0")
        self.tau_max = robot.torque_limits if torque_limits is None else np.asarray(torque_limits, float)
        self.sample_dt = float(sample_dt)
        self.control_dt = float(control_dt)
        self.plant_substeps = int(plant_substeps)
        self.cylinder_relaxation = float(cylinder_relaxation)
        if not (math.isfinite(self.cylinder_relaxation) and self.cylinder_relaxation >= 0.0):
            raise ConfigError("braking value: cylinder_relaxation must be finite and >= 0")
        self._radii = collision.spheres.reach_radii()  # (m, n)
        # model error: each joint's braking deceleration may be off by up to decel_error (rad/s^2), so the
        # braking path lies within w_i = tube_i v_i^2 of the model's (tube_i = d_i / (2 b_i (b_i - d_i)))
        self.decel_error = None if decel_error is None else np.asarray(decel_error, dtype=float)
        if self.decel_error is not None:
            if self.decel_error.shape != (self.n,) or not np.all(np.isfinite(self.decel_error)) \
                    or np.any(self.decel_error < 0.0):
                raise ConfigError(f"braking value: decel_error must be {self.n} finite numbers >= 0")
            slowest = np.minimum(-self.a_lo, self.a_hi)
            if np.any(self.decel_error >= slowest):
                j = int(np.argmax(self.decel_error - slowest))
                raise ConfigError(f"braking value: joint {j + 1}'s deceleration may be off by "
                                  f"{self.decel_error[j]:.3g} rad/s^2, not less than its braking deceleration "
                                  f"{slowest[j]:.3g}: braking cannot be certified")
            if not np.any(self.decel_error > 0.0):
                self.decel_error = None
        self.self_collision = collision.self_collision  # the arm's sphere pairs (None: obstacles only)
        self._pair_radii = None if self.self_collision is None else self.self_collision.reach_radii()  # (p, n)
        self.obstacle_floors = collision.obstacle_floors()  # (m,) below every sphere-obstacle distance, any q
        # the smallest a self pair's distance can be: -(r_i + r_j) (centres apart by >= 0)
        self._self_floor = (0.0 if self.self_collision is None
                            else -float(np.max(self.self_collision.spheres.radii()[self.self_collision.pairs].sum(axis=1))))

    @classmethod
    def from_scenario(cls, scenario: "ArmScenario",
                      robot: FixedBaseArm | None = None) -> "BrakingValueFunction":
        """V_b of an arm scenario (its spheres, obstacles, acceleration box, torque limits and control step)."""
        from svmpc.scenarios.arm_setup import arm_collision, build_arm

        from svmpc.safety.model_error import certified_decel_error

        robot = robot or build_arm(scenario)
        beta = scenario.braking_fraction  # brake at this share of the box (the plant's ZOH drift needs the rest)
        return cls(
            robot,
            arm_collision(scenario, robot),
            beta * np.array(scenario.acceleration_lower),
            beta * np.array(scenario.acceleration_upper),
            robot.torque_limits,
            control_dt=scenario.task.time_step,
            plant_substeps=scenario.task.plant_substeps,
            decel_error=certified_decel_error(scenario, robot),
        )

    def relaxed(self, cylinder_relaxation: float) -> "BrakingValueFunction":
        """The same braking value with its cylinder term relaxed by ``cylinder_relaxation`` (m).

        A constant c >= 0 (the verified extension of :mod:`svmpc.safety.braking_extension`).
        """
        return BrakingValueFunction(self.robot, self.collision, self.a_lo, self.a_hi, self.tau_max, self.sample_dt,
                                    self.control_dt, self.plant_substeps, cylinder_relaxation, self.decel_error)

    def tube_gains(self, v: np.ndarray) -> np.ndarray:
        """tube_i with w_i = tube_i v_i^2 the farthest joint i's braking path can lie from the model's (0: exact)."""
        if self.decel_error is None:
            return np.zeros(self.n)
        b = self.deceleration(v)
        return self.decel_error / (2.0 * b * (b - self.decel_error))

    # -- braking trajectory -------------------------------------------------
    def deceleration(self, v: np.ndarray) -> np.ndarray:
        """b_i > 0, the deceleration magnitude each joint brakes with."""
        return np.where(v > 0.0, -self.a_lo, self.a_hi)

    def stop_times(self, v: np.ndarray) -> np.ndarray:
        """t_i = |v_i| / b_i."""
        return np.abs(v) / self.deceleration(v)

    def braking_state(self, x: np.ndarray, t: float) -> np.ndarray:
        """The state reached after braking for t seconds from x."""
        q, v = x[: self.n], x[self.n :]
        b, ti = self.deceleration(v), self.stop_times(v)
        tau = np.minimum(t, ti)
        s = np.sign(v)
        return np.concatenate([q + v * tau - 0.5 * s * b * tau**2, v - s * b * tau])

    def sample_times(self, v: np.ndarray) -> np.ndarray:
        """0, dt_s, 2 dt_s, ... and T = max_i t_i (the last sample); at most MAX_SAMPLES of them (speeds far
        beyond any limit, e.g. a diverged solver iterate, are a StateError rather than hours of sampling)."""
        horizon = float(np.max(self.stop_times(v)))
        samples = math.ceil(horizon / self.sample_dt - 1e-12)
        if not samples <= MAX_SAMPLES:
            raise StateError(f"braking value: the braking path from this state needs more than {MAX_SAMPLES} samples")
        count = int(samples)
        return np.append(np.arange(count) * self.sample_dt, horizon)

    # -- the protocol ---------------------------------------------------------
    def value(self, state: np.ndarray) -> float:
        """V_b(x)."""
        return self._evaluate(self.robot.check_state(state), gradient=False)[0]

    def value_and_gradient(
        self, state: np.ndarray, extrapolate: bool = False
    ) -> tuple[float, np.ndarray]:
        """V_b(x) and the gradient of its active term (V_b is defined on all of R^2n)."""
        value, grad = self._evaluate(self.robot.check_state(state), gradient=True)
        return value, grad

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """Zero-order-hold torque (:meth:`FixedBaseArm.zoh_torque`) realising the braking acceleration as the mean
        over one control step (no overshoot past rest), clipped."""
        x = self.robot.check_state(state)
        q, v = x[: self.n], x[self.n :]
        a = braking_acceleration(v, self.a_lo, self.a_hi, self.control_dt)
        tau = self.robot.zoh_torque(q, v, a, self.control_dt, self.plant_substeps)
        return np.clip(tau, -self.tau_max, self.tau_max)

    # -- soundness ------------------------------------------------------------
    def box_margin(self, state: np.ndarray, box_lower: np.ndarray, box_upper: np.ndarray,
                   max_steps: int = 1000) -> float:
        """min over the braking policy's rollout on the model (held torques, every plant substep) of the
        acceleration's distance to the box [box_lower, box_upper] (rad/s^2; < 0: the box is left).

        The braking set brakes at a share of the box; the rest must absorb how the held torque's
        acceleration drifts within each step.  >= 0 means the coffee stays in the box while braking.
        """
        x = self.robot.check_state(state)
        lo, hi = np.asarray(box_lower, dtype=float), np.asarray(box_upper, dtype=float)
        robot, n, h = self.robot, self.n, self.control_dt / self.plant_substeps
        margin = math.inf
        for _ in range(max_steps):
            tau = self.safe_control(x)
            q, v = x[:n].copy(), x[n:].copy()
            for _ in range(self.plant_substeps):
                a = robot.forward_dynamics(q, v, tau)
                margin = min(margin, float(np.min(np.minimum(a - lo, hi - a))))
                v = v + h * a
                q = q + h * v
            x = np.concatenate([q, v])
            if float(np.max(np.abs(v))) < 1e-6:
                break
        return margin

    def torque_margin(self, state: np.ndarray) -> float:
        """min over the sampled braking trajectory of min_i (tau_max_i - |tau_i|) (N·m).

        >= 0 means the torque limits realise the braking policy from this state
        (the soundness condition of V_b), including holding still at rest.
        """
        x = self.robot.check_state(state)
        v0 = x[self.n :]
        ti = self.stop_times(v0)
        b = self.deceleration(v0)
        s = np.sign(v0)
        margin = math.inf
        for t in np.append(self.sample_times(v0), np.max(ti) + 1.0):
            xt = self.braking_state(x, float(t))
            a = np.where(t < ti, -s * b, 0.0)
            tau = self.robot.inverse_dynamics(xt[: self.n], xt[self.n :], a)
            margin = min(margin, float(np.min(self.tau_max - np.abs(tau))))
        return margin

    # -- implementation -------------------------------------------------------
    def _evaluate(self, x: np.ndarray, gradient: bool) -> tuple[float, np.ndarray | None]:
        robot, n = self.robot, self.n
        q, v = x[:n], x[n:]
        b, ti = self.deceleration(v), self.stop_times(v)
        s = np.sign(v)
        slack = 0.5 * self.sample_dt * (self._radii @ np.abs(v))  # (m,) per-sphere inter-sample bound
        tube = self.tube_gains(v)
        if self.decel_error is not None:  # plus how far the model error can move the sphere off the path
            slack = slack + self._radii @ (tube * v**2)
        times = self.sample_times(v)  # the first sample is t = 0: the distance now
        tau = np.minimum(times[:, None], ti[None, :])
        qt = q + v * tau - 0.5 * s * b * tau**2  # (T, n)
        q_stop = q + v * ti - 0.5 * s * b * ti**2
        stop_margins = np.concatenate([q_stop - robot.q_lower, robot.q_upper - q_stop])
        if self.decel_error is not None:
            stop_margins = stop_margins - np.concatenate([tube * v**2, tube * v**2])
        speed_margins = robot.v_max - np.abs(v)
        i_stop, i_speed = int(np.argmin(stop_margins)), int(np.argmin(speed_margins))
        stop, speed = float(stop_margins[i_stop]), float(speed_margins[i_speed])
        cyl_value, best_t, best_sphere, now_active = math.inf, 0.0, 0, False
        # every sphere-obstacle distance is >= the sphere's floor: when even that, less the slack, is above the
        # stop or speed term (a diverged iterate's speeds), the obstacle term cannot be the minimum and its
        # samples are skipped (the same value and gradient, without sampling)
        if float(np.min(self.obstacle_floors - slack)) <= min(stop, speed):
            per_sphere = self.collision.pair_distances_along(qt).min(axis=2)  # (T, m)
            now = float(per_sphere[0].min())
            bounded = per_sphere - slack[None, :]
            sample, best_sphere = np.unravel_index(int(np.argmin(bounded)), bounded.shape)
            best, best_t = float(bounded[sample, best_sphere]), float(times[sample])
            relaxation = self.cylinder_relaxation
            cyl_value = best + relaxation
            if relaxation > 0.0 and now < cyl_value:  # relaxed: still outside the obstacles now
                cyl_value, best_t, now_active = now, 0.0, True
        terms: tuple[float, ...] = (cyl_value, stop, speed)
        self_sample = self_pair = 0
        if self.self_collision is not None:  # the arm's own sphere pairs along the same path (never relaxed)
            pair_slack = 0.5 * self.sample_dt * (self._pair_radii @ np.abs(v))  # (p,)
            if self.decel_error is not None:  # both centres may leave the model's path by the model error's tube
                pair_slack = pair_slack + self._pair_radii @ (tube * v**2)
            # a pair distance is >= -(r_i + r_j): when even that, less the largest slack, is not below the stop
            # and speed terms (a diverged iterate's speeds), the self term cannot be the minimum (argmin's ties go
            # to the earlier terms) and its samples are skipped: the same value, without sampling
            if self._self_floor - float(pair_slack.max()) < min(terms[1], terms[2]):
                best_self = math.inf
                for start in range(0, len(qt), _SELF_CHUNK):  # (T, p) in chunks: bounded memory on long paths
                    chunk = self.self_collision.pair_distances_along(qt[start:start + _SELF_CHUNK]) - pair_slack
                    k, pair = np.unravel_index(int(np.argmin(chunk)), chunk.shape)
                    if chunk[k, pair] < best_self:
                        best_self, self_sample, self_pair = float(chunk[k, pair]), start + int(k), int(pair)
                terms += (best_self,)
        active = int(np.argmin(terms))
        value = terms[active]
        if not gradient:
            return value, None
        grad = np.zeros(2 * n)
        if active == 3:
            tau = np.minimum(float(times[self_sample]), ti)
            _, jacobians = self.self_collision.pair_distances_and_jacobians(q + v * tau - 0.5 * s * b * tau**2)
            g_q = jacobians[self_pair]
            grad[:n] = g_q
            grad[n:] = (g_q * tau - 0.5 * self.sample_dt * self._pair_radii[self_pair] * s
                        - 2.0 * self._pair_radii[self_pair] * tube * v)
        elif active == 0:
            tau = np.minimum(best_t, ti)
            qt = q + v * tau - 0.5 * s * b * tau**2
            distances, jacobians = self.collision.pair_distances_and_jacobians(qt)
            k = len(self.collision.obstacles)
            if now_active:
                row = int(np.argmin(distances))
            else:
                row = best_sphere * k + int(np.argmin(distances[best_sphere * k:(best_sphere + 1) * k]))
            g_q = jacobians[row]
            grad[:n] = g_q
            sphere = row // k
            # d q_i(t) / d v_i = min(t, t_i) for the fixed sample time t
            grad[n:] = 0.0 if now_active else (g_q * tau - 0.5 * self.sample_dt * self._radii[sphere] * s
                                               - 2.0 * self._radii[sphere] * tube * v)
        elif active == 1:
            j = i_stop % n
            sign = 1.0 if i_stop < n else -1.0
            grad[j] = sign
            grad[n + j] = sign * ti[j] - 2.0 * tube[j] * v[j]  # d q_stop / d v = |v| / b = t_i; d w / d v
        else:
            grad[n + i_speed] = -s[i_speed]
        return value, grad
