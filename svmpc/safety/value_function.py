"""The interface every safety value function offers to the controller.

``{x : V(x) >= 0}`` is (an inner approximation of) the set of states from which
the failure set can be avoided forever; ``safe_control`` is a control that keeps
V from decreasing (the HJ safe policy).  Grid, braking and learned value
functions all implement this protocol, so the MPC does not care which it gets.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class SafetyValueFunction(Protocol):
    """What the MPC and the fallback need from V_s."""

    state_dim: int

    def value(self, state: np.ndarray) -> float:
        """V(x) at one state; raises StateError outside the domain."""
        ...

    def value_and_gradient(
        self, state: np.ndarray, extrapolate: bool = False
    ) -> tuple[float, np.ndarray]:
        """V(x) and dV/dx at one state.

        With ``extrapolate=True`` a state outside the domain is projected onto it
        instead of raising (the solver may probe such states mid-iteration).
        """
        ...

    def safe_control(self, state: np.ndarray) -> np.ndarray:
        """The control maximising grad V . f(x, u) (keeps the state safe)."""
        ...
