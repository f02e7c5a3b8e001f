"""The arm's avoid HJ problem in JAX: failure function, braking labels and the PDE residual.

Joints are double integrators, q' = v, v' = a, a in the box [a_lo, a_hi] that the
MPC enforces.  With time-to-go tau, the avoid value V(x, tau) = max_a min_{s<=tau}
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

import jax
import jax.numpy as jnp
import numpy as np

from svmpc.config.kuka_scenario import KukaScenario
from svmpc.systems.jax_kinematics import SerialChain, ee_position
from svmpc.systems.kuka_iiwa import NQ, KukaIiwa

@dataclass(frozen=True)
class ArmSafetySpec:
    """Everything l(x), the Hamiltonian and the braking labels of the arm depend on."""

    chain: SerialChain
    cylinder_center: tuple[float, float]
    cylinder_radius: float
    cylinder_z: tuple[float, float]
    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    v_max: tuple[float, ...]
    a_lower: tuple[float, ...]
    a_upper: tuple[float, ...]
    reach_radii: tuple[float, ...]

    @classmethod
    def from_scenario(cls, scenario: KukaScenario, robot: KukaIiwa | None = None) -> "ArmSafetySpec":
        """The spec of a scenario (robot built from its tool offset unless given)."""
        robot = robot or KukaIiwa(scenario.arm.tool_offset)
        cyl = scenario.cylinder
        as_tuple = lambda a: tuple(float(x) for x in np.asarray(a).reshape(-1))  # noqa: E731
        return cls(
            chain=SerialChain.from_robot(robot),
            cylinder_center=(float(cyl.center[0]), float(cyl.center[1])),
            cylinder_radius=float(cyl.radius),
            cylinder_z=(float(cyl.z_min), float(cyl.z_max)),
            q_lower=as_tuple(robot.q_lower),
            q_upper=as_tuple(robot.q_upper),
            v_max=as_tuple(robot.v_max),
            a_lower=as_tuple(scenario.arm.acceleration_lower),
            a_upper=as_tuple(scenario.arm.acceleration_upper),
            reach_radii=as_tuple(robot.reach_radii),
        )

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The state box the arm uses: joint ranges x speed limits."""
        lo = np.concatenate([self.q_lower, -np.asarray(self.v_max)])
        hi = np.concatenate([self.q_upper, self.v_max])
        return lo, hi

    def max_stop_time(self) -> float:
        """Longest time any joint needs to brake from its speed limit."""
        b = np.minimum(-np.asarray(self.a_lower), np.asarray(self.a_upper))
        return float(np.max(np.asarray(self.v_max) / b))


def cylinder_distance(spec: ArmSafetySpec, p: jnp.ndarray) -> jnp.ndarray:
    """Signed distance of a point to the vertical cylinder (< 0 inside), as in CylinderFailureSet."""
    dx = p[0] - spec.cylinder_center[0]
    dy = p[1] - spec.cylinder_center[1]
    rho = jnp.sqrt(dx * dx + dy * dy + 1e-12)
    d_r = rho - spec.cylinder_radius
    d_z = jnp.maximum(spec.cylinder_z[0] - p[2], p[2] - spec.cylinder_z[1])
    outside = jnp.sqrt(jnp.maximum(d_r, 0.0) ** 2 + jnp.maximum(d_z, 0.0) ** 2 + 1e-12)
    return jnp.where((d_r > 0.0) & (d_z > 0.0), outside, jnp.maximum(d_r, d_z))


def failure_value(spec: ArmSafetySpec, x: jnp.ndarray) -> jnp.ndarray:
    """l(x) = min(cylinder distance of FK(q), joint-range margins, speed margins), one state."""
    q, v = x[:NQ], x[NQ:]
    d = cylinder_distance(spec, ee_position(spec.chain, q))
    margins = jnp.concatenate([
        q - jnp.asarray(spec.q_lower, x.dtype),
        jnp.asarray(spec.q_upper, x.dtype) - q,
        jnp.asarray(spec.v_max, x.dtype) - jnp.abs(v),
    ])
    return jnp.minimum(d, jnp.min(margins))


def joint_range_values(spec: ArmSafetySpec, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
    """The exact avoid values of each joint's range alone (12 = lower and upper side), time-to-go tau.

    A joint moving towards a limit brakes at full deceleration b: with u its speed
    towards the limit and t* = min(tau, u / b), the value is margin - u t* + b t*^2 / 2
    (the margin at the end of braking or of the horizon).  Each is an upper bound of
    the arm's value (more failure can only lower it) and equals the margin at tau = 0.
    """
    q, v = x[:NQ], x[NQ:]
    b_down = -jnp.asarray(spec.a_lower, x.dtype)  # decelerates a joint moving up
    b_up = jnp.asarray(spec.a_upper, x.dtype)
    u_up, u_lo = jnp.maximum(v, 0.0), jnp.maximum(-v, 0.0)
    t_up, t_lo = jnp.minimum(tau, u_up / b_down), jnp.minimum(tau, u_lo / b_up)
    upper = jnp.asarray(spec.q_upper, x.dtype) - q - u_up * t_up + 0.5 * b_down * t_up**2
    lower = q - jnp.asarray(spec.q_lower, x.dtype) - u_lo * t_lo + 0.5 * b_up * t_lo**2
    return jnp.concatenate([lower, upper])


def structured_bound(spec: ArmSafetySpec, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
    """min(cylinder distance now, exact per-joint range values, speed margins) >= V(x, tau); = l at tau 0."""
    d = cylinder_distance(spec, ee_position(spec.chain, x[:NQ]))
    speed = jnp.asarray(spec.v_max, x.dtype) - jnp.abs(x[NQ:])
    return jnp.minimum(d, jnp.minimum(jnp.min(joint_range_values(spec, x, tau)), jnp.min(speed)))


def _braking_path(spec: ArmSafetySpec, x: jnp.ndarray, sample_dt: float) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The braking path's cylinder distances at its sample times (inf past the stop) and the stop point."""
    q, v = x[:NQ], x[NQ:]
    a_lo, a_hi = jnp.asarray(spec.a_lower, x.dtype), jnp.asarray(spec.a_upper, x.dtype)
    b = jnp.where(v > 0.0, -a_lo, a_hi)
    s = jnp.sign(v)
    t_i = jnp.abs(v) / b
    count = int(np.ceil(spec.max_stop_time() / sample_dt)) + 1
    horizon = jnp.max(t_i)
    times = jnp.concatenate([jnp.arange(count, dtype=x.dtype) * sample_dt, horizon[None]])

    def distance_at(t: jnp.ndarray) -> jnp.ndarray:
        tau = jnp.minimum(t, t_i)
        p = ee_position(spec.chain, q + v * tau - 0.5 * s * b * tau**2)
        return jnp.where(t <= horizon + 1e-9, cylinder_distance(spec, p), jnp.inf)

    return jax.vmap(distance_at)(times), q + v * t_i - 0.5 * s * b * t_i**2


def braking_terms(spec: ArmSafetySpec, x: jnp.ndarray,
                  sample_dt: float = 0.01) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """V_b's parts, one state: (cylinder term, min of the stop-point range and speed margins, distance now).

    The cylinder term is the sampled minimum distance along the braking path minus
    the inter-sample bound (:func:`braking_value` is the min of the first two parts);
    the distance now is the path's first sample (t = 0).
    """
    distances, q_stop = _braking_path(spec, x, sample_dt)
    v = x[NQ:]
    slack = 0.5 * sample_dt * jnp.dot(jnp.asarray(spec.reach_radii, x.dtype), jnp.abs(v))
    margins = jnp.concatenate([
        q_stop - jnp.asarray(spec.q_lower, x.dtype),
        jnp.asarray(spec.q_upper, x.dtype) - q_stop,
        jnp.asarray(spec.v_max, x.dtype) - jnp.abs(v),
    ])
    return jnp.min(distances) - slack, jnp.min(margins), distances[0]


def braking_value(spec: ArmSafetySpec, x: jnp.ndarray, sample_dt: float = 0.01) -> jnp.ndarray:
    """V_b(x) of :class:`~svmpc.safety.braking_value.BrakingValueFunction`, in JAX (one state).

    Sampled every ``sample_dt`` on a fixed grid long enough for the slowest joint
    at its speed limit (the grid's tail repeats the stopping point), plus the
    stopping time itself, minus the same inter-sample bound.
    """
    cylinder, others, _ = braking_terms(spec, x, sample_dt)
    return jnp.minimum(cylinder, others)


def cylinder_relaxation_needed(spec: ArmSafetySpec, x: jnp.ndarray) -> jnp.ndarray:
    """The smallest c >= 0 with min(cylinder term + c, cylinder distance now, other terms) >= 0 (inf if none).

    0 inside the braking set; finite only where the end effector is outside the
    cylinder now and every joint can stop in range within its speed limit, so only
    the braking path's clearance of the cylinder is short.
    """
    cylinder, others, now = braking_terms(spec, x)
    return jnp.where((others >= 0.0) & (now >= 0.0), jnp.maximum(-cylinder, 0.0), jnp.inf)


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
    state_dim: int = 2 * NQ
    periodic_axes: tuple[int, ...] = ()

    def state_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.spec.state_box()

    def failure(self, x: jnp.ndarray) -> jnp.ndarray:
        return failure_value(self.spec, x)

    def bound(self, x: jnp.ndarray, tau: jnp.ndarray) -> jnp.ndarray:
        return structured_bound(self.spec, x, tau)

    def hamiltonian(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        a_lo, a_hi = jnp.asarray(self.spec.a_lower, x.dtype), jnp.asarray(self.spec.a_upper, x.dtype)
        return double_integrator_hamiltonian(p, x[NQ:], a_lo, a_hi)

    def optimal_control(self, x: jnp.ndarray, p: jnp.ndarray) -> jnp.ndarray:
        """Bang-bang joint accelerations on dV/dv."""
        return jnp.where(p[NQ:] > 0.0, jnp.asarray(self.spec.a_upper, x.dtype), jnp.asarray(self.spec.a_lower, x.dtype))

    def lower_bound(self, x: jnp.ndarray) -> jnp.ndarray:
        """V_b: braking is one admissible policy, so V_b <= V(x, tau) for every tau."""
        return braking_value(self.spec, x)
