"""The arm's avoid HJ problem in JAX: failure function, braking labels and the PDE residual.

Joints are double integrators, q' = v, v' = a, a in the box [a_lo, a_hi] that the
MPC enforces (times the scenario's braking fraction, the box the braking set brakes with).  With time-to-go tau, the avoid value V(x, tau) = max_a min_{s<=tau}
l(x(s)) solves the variational inequality

    min{ l(x) - V,  H(x, grad_x V) - dV/dtau } = 0,   V(x, 0) = l(x),

(the brief's ``dV/dt + max_a grad V . f`` with backward time t = -tau), and the
Hamiltonian separates over the joints:

    H(x, p) = p_q . v + sum_i max(p_vi a_hi_i, p_vi a_lo_i).

:class:`ArmValueProblem` is the arm as a
:class:`~svmpc.safety.learned.problem.LearnedValueProblem` (its bound is
:func:`structured_bound`, its hinge labels the braking value V_b).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.errors import ConfigError
from svmpc.geometry.jax_shapes import obstacle_distances
from svmpc.geometry.solid_shapes import SolidShape
from svmpc.systems.jax_kinematics import ArmKinematics, sphere_centers

if TYPE_CHECKING:
    from svmpc.scenarios.arm_scenario import ArmScenario
    from svmpc.systems.fixed_base_arm import FixedBaseArm


@dataclass(frozen=True)
class ArmSafetySpec:
    """Everything l(x), the Hamiltonian and the braking labels of an arm depend on.

    The arm's collision spheres (centres from ``kinematics``, radii ``radii``) among
    ``obstacles``; the joint ranges and speed limits; the acceleration box the
    braking set brakes with (the scenario's box times its braking fraction) and
    ``reach_radii`` (m spheres x n joints: the speed bound of each centre, as the
    numpy braking value's).
    """

    kinematics: ArmKinematics
    radii: tuple[float, ...]
    obstacles: tuple[SolidShape, ...]
    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    v_max: tuple[float, ...]
    a_lower: tuple[float, ...]
    a_upper: tuple[float, ...]
    reach_radii: tuple[tuple[float, ...], ...]
    safety_hash: str = ""

    @classmethod
    def from_scenario(cls, scenario: "ArmScenario", robot: "FixedBaseArm | None" = None) -> "ArmSafetySpec":
        """The spec of an arm scenario (its robot built unless given): spheres x obstacles, limits, box."""
        from svmpc.scenarios.arm_setup import arm_collision, build_arm

        if scenario.self_collision:  # the batched (JAX) values here know the sphere-obstacle pairs only
            raise ConfigError(f"{scenario.name}: learned and extended arm values do not support [collision] "
                              "self = true yet; use the braking value (--value braking)")
        robot = robot or build_arm(scenario)
        collision = arm_collision(scenario, robot)
        spheres = collision.spheres
        as_tuple = lambda a: tuple(float(x) for x in np.asarray(a).reshape(-1))  # noqa: E731
        beta = scenario.braking_fraction
        return cls(
            kinematics=ArmKinematics.from_robot(robot, spheres),
            radii=as_tuple(spheres.radii()),
            obstacles=tuple(scenario.obstacles),
            q_lower=as_tuple(robot.q_lower),
            q_upper=as_tuple(robot.q_upper),
            v_max=as_tuple(robot.v_max),
            a_lower=as_tuple(beta * np.array(scenario.acceleration_lower)),
            a_upper=as_tuple(beta * np.array(scenario.acceleration_upper)),
            reach_radii=tuple(as_tuple(row) for row in spheres.reach_radii()),
            safety_hash=scenario.safety_hash(),
        )

    @property
    def nq(self) -> int:
        """Number of controlled joints n (states have 2n entries)."""
        return len(self.q_lower)

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The state box the arm uses: joint ranges x speed limits."""
        lo = np.concatenate([self.q_lower, -np.asarray(self.v_max)])
        hi = np.concatenate([self.q_upper, self.v_max])
        return lo, hi

    def max_stop_time(self) -> float:
        """Longest time any joint needs to brake from its speed limit."""
        b = np.minimum(-np.asarray(self.a_lower), np.asarray(self.a_upper))
        return float(np.max(np.asarray(self.v_max) / b))


def sphere_clearances(spec: ArmSafetySpec, q: jnp.ndarray) -> jnp.ndarray:
    """D_s(q) per sphere (m,): the nearest obstacle's signed distance at its centre minus its radius."""
    centers = sphere_centers(spec.kinematics, q)
    return obstacle_distances(spec.obstacles, centers) - jnp.asarray(spec.radii, q.dtype)


def clearance(spec: ArmSafetySpec, q: jnp.ndarray) -> jnp.ndarray:
    """min over spheres and obstacles of the pair distance at configuration q (< 0: in collision)."""
    return jnp.min(sphere_clearances(spec, q))


def failure_value(spec: ArmSafetySpec, x: jnp.ndarray) -> jnp.ndarray:
    """l(x) = min(clearance of q, joint-range margins, speed margins), one state."""
    n = spec.nq
    q, v = x[:n], x[n:]
    d = clearance(spec, q)
    margins = jnp.concatenate([
        q - jnp.asarray(spec.q_lower, x.dtype),
        jnp.asarray(spec.q_upper, x.dtype) - q,
        jnp.asarray(spec.v_max, x.dtype) - jnp.abs(v),
    ])
    return jnp.minimum(d, jnp.min(margins))


def joint_range_values(spec: ArmSafetySpec, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
    """The exact avoid values of each joint's range alone (2n: lower and upper side), time-to-go tau.

    A joint moving towards a limit brakes at full deceleration b: with u its speed
    towards the limit and t* = min(tau, u / b), the value is margin - u t* + b t*^2 / 2
    (the margin at the end of braking or of the horizon).  Each is an upper bound of
    the arm's value (more failure can only lower it) and equals the margin at tau = 0.
    """
    n = spec.nq
    q, v = x[:n], x[n:]
    b_down = -jnp.asarray(spec.a_lower, x.dtype)  # decelerates a joint moving up
    b_up = jnp.asarray(spec.a_upper, x.dtype)
    u_up, u_lo = jnp.maximum(v, 0.0), jnp.maximum(-v, 0.0)
    t_up, t_lo = jnp.minimum(tau, u_up / b_down), jnp.minimum(tau, u_lo / b_up)
    upper = jnp.asarray(spec.q_upper, x.dtype) - q - u_up * t_up + 0.5 * b_down * t_up**2
    lower = q - jnp.asarray(spec.q_lower, x.dtype) - u_lo * t_lo + 0.5 * b_up * t_lo**2
    return jnp.concatenate([lower, upper])


def structured_bound(spec: ArmSafetySpec, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
    """min(clearance now, exact per-joint range values, speed margins) >= V(x, tau); = l at tau 0."""
    n = spec.nq
    d = clearance(spec, x[:n])
    speed = jnp.asarray(spec.v_max, x.dtype) - jnp.abs(x[n:])
    return jnp.minimum(d, jnp.minimum(jnp.min(joint_range_values(spec, x, tau)), jnp.min(speed)))


def _braking_path(spec: ArmSafetySpec, x: jnp.ndarray, sample_dt: float) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The braking path's per-sphere clearances (samples, m) at its sample times (inf past the stop), and
    the stop point."""
    n = spec.nq
    q, v = x[:n], x[n:]
    a_lo, a_hi = jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype)
    b = jnp.where(v > 0.0, -a_lo, a_hi)
    s = jnp.sign(v)
    t_i = jnp.abs(v) / b
    count = int(np.ceil(spec.max_stop_time() / sample_dt)) + 1
    horizon = jnp.max(t_i)
    times = jnp.concatenate([jnp.arange(count, dtype=x.dtype) * sample_dt, horizon[None]])

    def distance_at(t: jnp.ndarray) -> jnp.ndarray:
        tau = jnp.minimum(t, t_i)
        d = sphere_clearances(spec, q + v * tau - 0.5 * s * b * tau**2)
        return jnp.where(t <= horizon + 1e-9, d, jnp.inf)

    return jax.vmap(distance_at)(times), q + v * t_i - 0.5 * s * b * t_i**2


def braking_terms(spec: ArmSafetySpec, x: jnp.ndarray,
                  sample_dt: float = 0.01) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """V_b's parts, one state: (clearance term, min of the stop-point range and speed margins, clearance now).

    The clearance term is, per sphere, the sampled minimum clearance along the braking
    path minus that sphere's inter-sample bound, minimised over the spheres
    (:func:`braking_value` is the min of the first two parts); the clearance now is the
    path's first sample (t = 0).
    """
    distances, q_stop = _braking_path(spec, x, sample_dt)
    v = x[spec.nq:]
    speeds = jnp.abs(v)
    slack = 0.5 * sample_dt * jax.vmap(lambda row: jnp.dot(row, speeds))(jnp.asarray(spec.reach_radii, x.dtype))
    margins = jnp.concatenate([
        q_stop - jnp.asarray(spec.q_lower, x.dtype),
        jnp.asarray(spec.q_upper, x.dtype) - q_stop,
        jnp.asarray(spec.v_max, x.dtype) - speeds,
    ])
    return jnp.min(jnp.min(distances, axis=0) - slack), jnp.min(margins), jnp.min(distances[0])


def braking_value(spec: ArmSafetySpec, x: jnp.ndarray, sample_dt: float = 0.01) -> jnp.ndarray:
    """V_b(x) of :class:`~svmpc.safety.braking_value.BrakingValueFunction`, in JAX (one state).

    Sampled every ``sample_dt`` on a fixed grid long enough for the slowest joint
    at its speed limit (the grid's tail repeats the stopping point), plus the
    stopping time itself, minus the same inter-sample bound.
    """
    obstacles, others, _ = braking_terms(spec, x, sample_dt)
    return jnp.minimum(obstacles, others)


def clearance_relaxation_needed(spec: ArmSafetySpec, x: jnp.ndarray) -> jnp.ndarray:
    """The smallest c >= 0 with min(clearance term + c, clearance now, other terms) >= 0 (inf if none).

    0 inside the braking set; finite only where every sphere is outside every obstacle
    now and every joint can stop in range within its speed limit, so only the braking
    path's clearance of the obstacles is short.
    """
    obstacles, others, now = braking_terms(spec, x)
    return jnp.where((others >= 0.0) & (now >= 0.0), jnp.maximum(-obstacles, 0.0), jnp.inf)


def double_integrator_hamiltonian(
    grad: jnp.ndarray, v: jnp.ndarray, a_lower: jnp.ndarray, a_upper: jnp.ndarray
) -> jnp.ndarray:
    """max_a grad . f for q' = v, v' = a in a box: p_q . v + sum_i max(p_vi a_hi_i, p_vi a_lo_i)."""
    n = v.shape[0]
    p_q, p_v = grad[:n], grad[n:]
    return jnp.dot(p_q, v) + jnp.sum(jnp.maximum(p_v * a_upper, p_v * a_lower))


@dataclass(frozen=True)
class ArmValueProblem:
    """The arm's avoid problem for DeepReach training (a LearnedValueProblem)."""

    spec: ArmSafetySpec
    periodic_axes: tuple[int, ...] = ()

    @property
    def state_dim(self) -> int:
        return 2 * self.spec.nq

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.spec.state_box()

    def failure(self, x: jnp.ndarray) -> jnp.ndarray:
        return failure_value(self.spec, x)

    def bound(self, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        return structured_bound(self.spec, x, tau)

    def hamiltonian(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        a_lo, a_hi = jnp.asarray(self.spec.a_lower, x.dtype), jnp.asarray(self.spec.a_upper, x.dtype)
        return double_integrator_hamiltonian(p, x[self.spec.nq:], a_lo, a_hi)

    def optimal_control(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        """Bang-bang joint accelerations on dV/dv."""
        return jnp.where(p[self.spec.nq:] > 0.0, jnp.asarray(self.spec.a_upper, x.dtype), jnp.asarray(self.spec.a_lower, x.dtype))

    def lower_bound(self, x: jnp.ndarray) -> jnp.ndarray:
        """V_b: braking is one admissible policy, so V_b <= V(x, tau) for every tau."""
        return braking_value(self.spec, x)
