"""Control-affine systems x' = f(x) + G(x) u with box-bounded controls.

Both the grid HJ solver and the simulator use this one description, so the
two agree on the dynamics, the control bounds and the speed limits.

Speed limits are modelled as *saturated axes*: a state axis that integrates one
control directly (v' = u2) and stops at its limits, i.e. the effective rate is 0
when the state sits at a limit and the control pushes outward.  The HJ solver
applies that saturation inside its Hamiltonian; the simulator clamps the axis
after each integration step; the MPC keeps the axis inside its limits with
explicit constraints, so on a feasible plan saturation never acts.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import numpy as np

from svmpc.errors import StateError
from svmpc.systems.state_arrays import as_real_vector

# A switching function within this share of its bound |costate| |G_j| is a tie (docs/verification.md): the
# one-state and batched interpolants differ by round-off (~1e-16 relative), far below it, while a real
# preference of 1e-9 of the gradient's size moves V by less than the solver's own accuracy.
TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SaturatedAxis:
    """State axis ``state_index`` integrates control ``control_index`` within [lower, upper]."""

    state_index: int
    control_index: int
    lower: float
    upper: float


class ControlAffineSystem(abc.ABC):
    """Interface of a continuous-time control-affine system with box controls."""

    state_dim: int
    control_dim: int
    periodic_axes: tuple[int, ...] = ()
    saturated_axes: tuple[SaturatedAxis, ...] = ()

    @property
    @abc.abstractmethod
    def control_lower(self) -> np.ndarray:
        """Lower control bounds."""

    @property
    @abc.abstractmethod
    def control_upper(self) -> np.ndarray:
        """Upper control bounds."""

    @abc.abstractmethod
    def drift(self, state: Any, xp: Any = np) -> Any:
        """f(x), written with array module ``xp`` (numpy or jax.numpy)."""

    @abc.abstractmethod
    def control_matrix(self, state: Any, xp: Any = np) -> Any:
        """G(x), shape (state_dim, control_dim), with array module ``xp``."""

    def effective_control(self, state: Any, control: Any, xp: Any = np) -> Any:
        """The control with saturated axes' rates zeroed at their limits."""
        for axis in self.saturated_axes:
            value = state[..., axis.state_index]
            rate = control[..., axis.control_index]
            blocked = ((value <= axis.lower) & (rate < 0)) | ((value >= axis.upper) & (rate > 0))
            if xp is np:
                control = np.array(control, dtype=float, copy=True)
                control[..., axis.control_index] = np.where(blocked, 0.0, rate)
            else:
                control = control.at[..., axis.control_index].set(xp.where(blocked, 0.0, rate))
        return control

    def dynamics(self, state: Any, control: Any, xp: Any = np) -> Any:
        """x' = f(x) + G(x) u_eff with saturation applied."""
        control = self.effective_control(state, control, xp)
        matrix = self.control_matrix(state, xp)
        return self.drift(state, xp) + xp.matmul(matrix, control[..., None])[..., 0]

    def clamp_saturated(self, state: np.ndarray) -> np.ndarray:
        """Project saturated axes back into their limits (used after an integration step)."""
        for axis in self.saturated_axes:
            state[..., axis.state_index] = np.clip(state[..., axis.state_index], axis.lower, axis.upper)
        return state

    def hamiltonian_maximizer(self, state: np.ndarray, costate: np.ndarray) -> np.ndarray:
        """The control maximising costate . f(x, u) over the box (bang-bang; on ties the box's point nearest 0).

        A tie is a switching function ``(costate . G)_j`` within ``TIE_TOLERANCE`` of its bound
        ``|costate| |G_j|``: round-off, not a preference.  So a gradient computed two ways
        (the one-state and the batched interpolant) gives the same control.  Works on one state or a
        batch (leading axes broadcast).
        """
        costate = np.asarray(costate, dtype=float)
        matrix = self.control_matrix(np.asarray(state, dtype=float))
        direction = np.matmul(costate[..., None, :], matrix)[..., 0, :]
        size = np.linalg.norm(costate, axis=-1)[..., None] * np.linalg.norm(matrix, axis=-2)  # bounds |direction|
        tie = np.abs(direction) <= TIE_TOLERANCE * size
        neutral = np.clip(0.0, self.control_lower, self.control_upper)
        return np.where(tie, neutral, np.where(direction > 0.0, self.control_upper, self.control_lower))

    def rk4_step(self, state: np.ndarray, control: np.ndarray, dt: float, substeps: int = 1,
                 disturbance: np.ndarray | None = None) -> np.ndarray:
        """Integrate with classical Runge-Kutta 4 under zero-order-hold control, then clamp.

        ``state`` may be one state or a batch (N, state_dim) with controls (N, control_dim).
        ``disturbance`` (state-size, held over the step like the control) is added to every rate.
        """
        x = np.array(state, dtype=float)
        h = dt / substeps
        d = 0.0 if disturbance is None else np.asarray(disturbance, dtype=float)
        for _ in range(substeps):
            k1 = self.dynamics(x, control) + d
            k2 = self.dynamics(x + 0.5 * h * k1, control) + d
            k3 = self.dynamics(x + 0.5 * h * k2, control) + d
            k4 = self.dynamics(x + h * k3, control) + d
            x = self.clamp_saturated(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        return x

    def check_state(self, state: Any) -> np.ndarray:
        """Return ``state`` as a float vector, or raise StateError (wrong size, NaN, inf)."""
        fast = type(state) is np.ndarray and state.dtype == np.float64 and state.shape == (self.state_dim,)
        x = state if fast else as_real_vector(state)
        if x.shape != (self.state_dim,):
            raise StateError(f"expected a state of size {self.state_dim}, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise StateError(f"state is not finite: {x.tolist()}")
        return x
