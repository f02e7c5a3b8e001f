"""Adapter from :class:`~svmpc.systems.ControlAffineSystem` to hj_reachability dynamics.

The controller maximises the value (avoid problem); an optional bounded rate
disturbance (:class:`~svmpc.systems.rate_disturbance.RateDisturbance`)
minimises it, which makes the value robust; without one, hj_reachability gets
a zero box.  Saturated axes (speed limits) are applied inside the dynamics: a
saturated axis's total rate (control and disturbance) is zero at its limit when
it pushes outward, so the Hamiltonian there only counts admissible rates
(hj_reachability has no state-dependent control bounds, and without this the
value at v = v_min would assume the car can brake further).
"""

from __future__ import annotations

import hj_reachability as hj
import jax.numpy as jnp
import numpy as np

from svmpc.systems.control_affine import ControlAffineSystem
from svmpc.systems.rate_disturbance import RateDisturbance


class HjAvoidDynamics(hj.ControlAndDisturbanceAffineDynamics):
    """hj_reachability view of a control-affine system, control maximising V, disturbance minimising it."""

    def __init__(self, system: ControlAffineSystem, disturbance: RateDisturbance | None = None):
        self.system = system
        control_space = hj.sets.Box(
            jnp.asarray(system.control_lower, dtype=jnp.float32),
            jnp.asarray(system.control_upper, dtype=jnp.float32),
        )
        n = system.state_dim
        if disturbance is None or disturbance.is_zero:
            self._disturbance_matrix = np.zeros((n, 1), dtype=np.float32)
            disturbance_space = hj.sets.Box(jnp.zeros(1), jnp.zeros(1))
        else:
            self._disturbance_matrix = np.eye(n, dtype=np.float32)[:, list(disturbance.axes)]
            b = jnp.asarray(disturbance.bounds, dtype=jnp.float32)
            disturbance_space = hj.sets.Box(-b, b)
        super().__init__("max", "min", control_space, disturbance_space)

    def open_loop_dynamics(self, state, time):
        return self.system.drift(state, jnp)

    def control_jacobian(self, state, time):
        return self.system.control_matrix(state, jnp)

    def disturbance_jacobian(self, state, time):
        return jnp.asarray(self._disturbance_matrix)

    def __call__(self, state, control, disturbance, time):
        rate = (self.open_loop_dynamics(state, time) + self.control_jacobian(state, time) @ control
                + self.disturbance_jacobian(state, time) @ disturbance)
        for axis in self.system.saturated_axes:
            i = axis.state_index
            blocked = ((state[i] <= axis.lower) & (rate[i] < 0)) | ((state[i] >= axis.upper) & (rate[i] > 0))
            rate = rate.at[i].set(jnp.where(blocked, 0.0, rate[i]))
        return rate
