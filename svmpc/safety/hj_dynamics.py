"""Adapter from :class:`~svmpc.systems.ControlAffineSystem` to hj_reachability dynamics.

The controller maximises the value (avoid problem); there is no disturbance
(hj_reachability needs one, so it gets a zero box).  Saturated axes (speed
limits) are applied inside the dynamics, so the Hamiltonian at a speed limit
only counts admissible rates: hj_reachability has no state-dependent control
bounds, and without this the value at v = v_min would assume the car can brake
further.
"""

from __future__ import annotations

import hj_reachability as hj
import jax.numpy as jnp

from svmpc.systems.control_affine import ControlAffineSystem


class HjAvoidDynamics(hj.ControlAndDisturbanceAffineDynamics):
    """hj_reachability view of a control-affine system, control maximising V."""

    def __init__(self, system: ControlAffineSystem):
        self.system = system
        control_space = hj.sets.Box(
            jnp.asarray(system.control_lower, dtype=jnp.float32),
            jnp.asarray(system.control_upper, dtype=jnp.float32),
        )
        no_disturbance = hj.sets.Box(jnp.zeros(1), jnp.zeros(1))
        super().__init__("max", "min", control_space, no_disturbance)

    def open_loop_dynamics(self, state, time):
        return self.system.drift(state, jnp)

    def control_jacobian(self, state, time):
        return self.system.control_matrix(state, jnp)

    def disturbance_jacobian(self, state, time):
        return jnp.zeros((self.system.state_dim, 1))

    def __call__(self, state, control, disturbance, time):
        control = self.system.effective_control(state, control, jnp)
        return self.open_loop_dynamics(state, time) + self.control_jacobian(state, time) @ control
