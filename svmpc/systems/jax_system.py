"""A control-affine system written by its user in a few lines of jax.numpy.

The user gives, for ONE state vector x (shape (n,)):

* ``drift(x) -> f(x)``, shape (n,);
* ``control_matrix(x) -> G(x)``, shape (n, m);

plus names and bounds of the state axes (periodic axes such as headings wrap
over [-pi, pi)), the control box and, optionally, *saturated axes* (a state
that integrates one control directly and stops at its limits, e.g. a speed).
Nothing else: every derivative svmpc needs (the MPC's Jacobians) comes from
JAX, and the same two functions feed the HJ solver, the plant, the safe policy
and the MPC model, so they always agree.

Example (a unicycle at constant speed 1 m/s)::

    import jax.numpy as jnp
    from svmpc.systems import JaxControlAffineSystem, StateAxis

    unicycle = JaxControlAffineSystem(
        name="my-unicycle",
        state_axes=(StateAxis("px", -5, 5), StateAxis("py", -5, 5),
                    StateAxis("theta", -jnp.pi, jnp.pi, periodic=True)),
        control_names=("turn_rate",), control_lower=(-1.5,), control_upper=(1.5,),
        drift=lambda x: jnp.array([jnp.cos(x[2]), jnp.sin(x[2]), 0.0]),
        control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]),
    )

Checks at construction (each a one-line :class:`~svmpc.errors.ConfigError`):
shapes of f and G, finiteness on probe states, bounds ordered, periodic axes
spanning exactly one turn, controls and saturated axes consistent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from svmpc.errors import ConfigError
from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis

_PROBES = 8  # random probe states (besides the box centre) checked at construction


@dataclass(frozen=True)
class StateAxis:
    """One state coordinate: name, bounds and whether it wraps (an angle on [-pi, pi))."""

    name: str
    lower: float
    upper: float
    periodic: bool = False

    def __post_init__(self) -> None:
        lower, upper = float(self.lower), float(self.upper)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        if not (math.isfinite(lower) and math.isfinite(upper)):
            raise ConfigError(f"state axis '{self.name}': bounds must be finite, got [{lower}, {upper}]")
        if not upper > lower:
            raise ConfigError(f"state axis '{self.name}': upper bound {upper} must exceed lower bound {lower}")
        if self.periodic and abs((upper - lower) - 2.0 * math.pi) > 1e-6:
            raise ConfigError(
                f"state axis '{self.name}' is periodic but its bounds [{lower:g}, {upper:g}] do not span one "
                f"turn (2 pi); give e.g. [-pi, pi]"
            )


class JaxControlAffineSystem(ControlAffineSystem):
    """x' = f(x) + G(x) u with f, G user functions of one state in jax.numpy."""

    def __init__(
        self,
        name: str,
        state_axes: Sequence[StateAxis],
        control_names: Sequence[str],
        control_lower: Sequence[float],
        control_upper: Sequence[float],
        drift: Callable[[Any], Any],
        control_matrix: Callable[[Any], Any],
        saturated_axes: Sequence[SaturatedAxis] = (),
        position_axes: tuple[int, int] | None = (0, 1),
        heading_axis: int | None = None,
        parameters: Mapping[str, float] | None = None,
        velocity_axes: Sequence[int] = (),
    ):
        """``position_axes``: the state coordinates of the robot's position in the plane (failure
        geometry and goal costs use them); ``heading_axis``: the angle a heading cost may use;
        ``parameters``: the numbers the system was built from (recorded in artifacts);
        ``velocity_axes``: the state coordinates whose squares sum to the robot's squared speed
        (a task's stop-at-goal cost and its arrival check use them; () for a robot that cannot
        stop).  They change no dynamics, so they are not part of :meth:`describe`."""
        if not isinstance(name, str) or not name:
            raise ConfigError("a system needs a non-empty name")
        self.name = name
        self.state_axes = tuple(state_axes)
        if not self.state_axes:
            raise ConfigError(f"system '{name}': needs at least one state axis")
        self.state_dim = len(self.state_axes)
        self.periodic_axes = tuple(i for i, a in enumerate(self.state_axes) if a.periodic)
        self.control_names = tuple(control_names)
        self.control_dim = len(self.control_names)
        self._lower = _float_vector(control_lower, f"system '{name}': control_lower")
        self._upper = _float_vector(control_upper, f"system '{name}': control_upper")
        if self.control_dim < 1 or self._lower.shape != (self.control_dim,) or self._upper.shape != (self.control_dim,):
            raise ConfigError(
                f"system '{name}': need one lower and one upper bound per control ({self.control_dim} controls)"
            )
        if np.any(self._upper <= self._lower):
            raise ConfigError(f"system '{name}': every control needs lower < upper, got "
                              f"{self._lower.tolist()} and {self._upper.tolist()}")
        self.saturated_axes = tuple(saturated_axes)
        for axis in self.saturated_axes:
            if not (0 <= axis.state_index < self.state_dim and 0 <= axis.control_index < self.control_dim):
                raise ConfigError(f"system '{name}': saturated axis {axis} indexes outside the state or control")
            if not axis.upper > axis.lower:
                raise ConfigError(f"system '{name}': saturated axis {axis} needs lower < upper")
        self.position_axes = position_axes
        if position_axes is not None and (
            len(position_axes) != 2 or len(set(position_axes)) != 2
            or not all(0 <= a < self.state_dim for a in position_axes)
        ):
            raise ConfigError(f"system '{name}': position_axes must name two distinct state axes, got {position_axes}")
        if heading_axis is not None and heading_axis not in self.periodic_axes:
            raise ConfigError(f"system '{name}': heading_axis must be a periodic state axis, got {heading_axis}")
        self.heading_axis = heading_axis
        self.velocity_axes = tuple(int(a) for a in velocity_axes)
        if len(set(self.velocity_axes)) != len(self.velocity_axes) or not all(
                0 <= a < self.state_dim and a not in (position_axes or ()) for a in self.velocity_axes):
            raise ConfigError(f"system '{name}': velocity_axes must name distinct non-position state axes, "
                              f"got {tuple(velocity_axes)}")
        self.parameters = dict(parameters or {})
        import jax.numpy as jnp

        # jnp.asarray: a function may return a list or tuple of scalars; it becomes one array
        self._user_drift = lambda x: jnp.asarray(drift(x))
        self._user_matrix = lambda x: jnp.asarray(control_matrix(x))
        self._compiled: dict[str, Any] = {}
        self._check_functions()

    # ------------------------------------------------------------------ description
    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.state_axes)

    def speed(self, state: Sequence[float]) -> float:
        """The robot's speed at ``state`` (the norm of its velocity axes; 0 when it has none)."""
        return math.sqrt(sum(float(state[a]) ** 2 for a in self.velocity_axes))

    @property
    def state_lower(self) -> np.ndarray:
        return np.array([a.lower for a in self.state_axes])

    @property
    def state_upper(self) -> np.ndarray:
        return np.array([a.upper for a in self.state_axes])

    @property
    def control_lower(self) -> np.ndarray:
        return self._lower

    @property
    def control_upper(self) -> np.ndarray:
        return self._upper

    def describe(self) -> dict[str, Any]:
        """JSON-compatible description: axes, controls, parameters and a fingerprint of the dynamics.

        The fingerprint is a hash of the traced dynamics (JAX's jaxpr), so an
        artifact can tell when the same name now means other equations.
        """
        return {
            "name": self.name,
            "parameters": self.parameters,
            "state_axes": [[a.name, a.lower, a.upper, a.periodic] for a in self.state_axes],
            "controls": [[n, float(lo), float(hi)] for n, lo, hi in zip(self.control_names, self._lower, self._upper)],
            "saturated_axes": [[s.state_index, s.control_index, s.lower, s.upper] for s in self.saturated_axes],
            "position_axes": None if self.position_axes is None else list(self.position_axes),
            "heading_axis": self.heading_axis,
            "dynamics_fingerprint": self.dynamics_fingerprint(),
        }

    def dynamics_fingerprint(self) -> str:
        """Fingerprint of f and G (:func:`function_fingerprint` at seeded states of the box)."""
        if "fingerprint" not in self._compiled:
            probes = np.random.default_rng(1).uniform(self.state_lower, self.state_upper, size=(4, self.state_dim))
            self._compiled["fingerprint"] = function_fingerprint((self._user_drift, self._user_matrix), probes)
        return self._compiled["fingerprint"]

    # ------------------------------------------------------------------ dynamics
    def drift(self, state: Any, xp: Any = np) -> Any:
        if xp is np:
            return self._numpy("drift", state)
        return self._vectorised(self._user_drift, state)

    def control_matrix(self, state: Any, xp: Any = np) -> Any:
        if xp is np:
            return self._numpy("matrix", state)
        return self._vectorised(self._user_matrix, state)

    def dynamics(self, state: Any, control: Any, xp: Any = np) -> Any:
        if xp is np:
            return self._numpy("dynamics", state, control)
        return super().dynamics(state, control, xp)

    def rk4_step(self, state: np.ndarray, control: np.ndarray, dt: float, substeps: int = 1,
                 disturbance: np.ndarray | None = None) -> np.ndarray:
        """RK4 with saturation and clamping, as :meth:`ControlAffineSystem.rk4_step`, in one jitted call."""
        x = np.asarray(state, dtype=float)
        u = np.asarray(control, dtype=float)
        key = ("rk4", float(dt), int(substeps), disturbance is not None)
        if key not in self._compiled:
            self._compiled[key] = self._compile_rk4(float(dt), int(substeps), disturbance is not None)
        import jax

        with jax.enable_x64(True):
            if disturbance is None:
                return np.array(self._compiled[key](x, u), dtype=float)
            d = np.broadcast_to(np.asarray(disturbance, dtype=float), x.shape)
            return np.array(self._compiled[key](x, u, d), dtype=float)

    def euler_functions(self) -> tuple[Callable, Callable]:
        """(single, batched) jax functions of (x, u, dt) -> (x + dt (f + G u), A, B): the MPC's model.

        No saturation is applied (the MPC keeps saturated axes within their limits with rows).
        """
        import jax
        import jax.numpy as jnp

        def step(x, u, dt):
            return x + dt * (self._user_drift(x) + jnp.matmul(self._user_matrix(x), u))

        def with_jacobians(x, u, dt):
            return step(x, u, dt), jax.jacfwd(step, 0)(x, u, dt), jax.jacfwd(step, 1)(x, u, dt)

        return with_jacobians, jax.vmap(with_jacobians, in_axes=(0, 0, None))

    # ------------------------------------------------------------------ internals
    def _vectorised(self, function: Callable, state: Any) -> Any:
        import jax

        if getattr(state, "ndim", 1) == 1:
            return function(state)
        batch = state.shape[:-1]
        flat = state.reshape((-1, state.shape[-1]))
        out = jax.vmap(function)(flat)
        return out.reshape(batch + out.shape[1:])

    def _numpy(self, which: str, state: Any, control: Any = None) -> np.ndarray:
        import jax
        import jax.numpy as jnp

        if which not in self._compiled:
            if which == "drift":
                self._compiled[which] = jax.jit(jax.vmap(self._user_drift))
            elif which == "matrix":
                self._compiled[which] = jax.jit(jax.vmap(self._user_matrix))
            else:
                self._compiled[which] = jax.jit(jax.vmap(
                    lambda x, u: super(JaxControlAffineSystem, self).dynamics(x, u, jnp)))
        x = np.asarray(state, dtype=float)
        flat = x.reshape((-1, self.state_dim))
        with jax.enable_x64(True):
            if control is None:
                out = np.array(self._compiled[which](flat), dtype=float)
            else:
                u = np.broadcast_to(np.asarray(control, dtype=float), x.shape[:-1] + (self.control_dim,))
                out = np.array(self._compiled[which](flat, u.reshape((-1, self.control_dim))), dtype=float)
        return out.reshape(x.shape[:-1] + out.shape[1:])

    def _compile_rk4(self, dt: float, substeps: int, disturbed: bool = False) -> Callable:
        import jax
        import jax.numpy as jnp

        # numpy float64 constants: traced under enable_x64 (see rk4_step) they stay exact
        lower = np.array([s.lower for s in self.saturated_axes], dtype=np.float64)
        upper = np.array([s.upper for s in self.saturated_axes], dtype=np.float64)
        index = np.array([s.state_index for s in self.saturated_axes], dtype=np.int64)
        h = dt / substeps

        def one(x, u, d=None):
            def rate(y):
                r = super(JaxControlAffineSystem, self).dynamics(y, u, jnp)
                return r if d is None else r + d

            for _ in range(substeps):
                k1 = rate(x)
                k2 = rate(x + 0.5 * h * k1)
                k3 = rate(x + 0.5 * h * k2)
                k4 = rate(x + h * k3)
                x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                if self.saturated_axes:
                    x = x.at[index].set(jnp.clip(x[index], lower, upper))
            return x

        single, batched = jax.jit(one), jax.jit(jax.vmap(one))
        if disturbed:
            return lambda x, u, d: single(x, u, d) if x.ndim == 1 else batched(x, u, d)
        return lambda x, u: single(x, u) if x.ndim == 1 else batched(x, u)

    def _check_functions(self) -> None:
        """Shapes and finiteness of f and G on the box centre and seeded random states."""
        import jax

        lower, upper = self.state_lower, self.state_upper
        rng = np.random.default_rng(0)
        probes = np.vstack([(lower + upper) / 2.0, rng.uniform(lower, upper, size=(_PROBES, self.state_dim))])
        n, m = self.state_dim, self.control_dim
        for label, function, shape in (("drift f(x)", self._user_drift, (n,)),
                                       ("control_matrix G(x)", self._user_matrix, (n, m))):
            try:
                out = jax.eval_shape(function, jax.ShapeDtypeStruct((n,), np.float32))
            except Exception as exc:  # noqa: BLE001 - any failure of user code is a config error
                raise ConfigError(f"system '{self.name}': {label} fails on a state of shape ({n},): "
                                  f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
            if tuple(out.shape) != shape:
                raise ConfigError(f"system '{self.name}': {label} must return shape {shape}, got {tuple(out.shape)}")
            values = np.asarray(jax.jit(jax.vmap(function))(probes.astype(np.float32)))
            broken = ~np.isfinite(values.reshape(len(probes), -1)).all(axis=1)
            if np.any(broken):
                bad = probes[int(np.argmax(broken))]
                raise ConfigError(f"system '{self.name}': {label} is not finite at state {np.round(bad, 4).tolist()}")


def function_fingerprint(functions: Sequence[Callable[[Any], Any]], probes: np.ndarray) -> str:
    """SHA-256 (first 16 hex digits) of jax.numpy functions of one state: their jaxprs, the values
    of the constants the jaxprs capture, and their outputs at ``probes`` (float64).

    The jaxpr alone names a captured constant array but not its values, so two systems differing
    only in a constant matrix would share it.
    """
    import hashlib

    import jax

    digest = hashlib.sha256()
    probes = np.atleast_2d(np.asarray(probes, dtype=np.float64))
    with jax.enable_x64(True):
        for function in functions:
            closed = jax.make_jaxpr(function)(np.zeros(probes.shape[1]))
            digest.update(str(closed.jaxpr).encode())
            for const in closed.consts:
                digest.update(np.asarray(const, dtype=np.float64).tobytes())
            for probe in probes:
                digest.update(np.round(np.asarray(function(probe), dtype=np.float64), 12).tobytes())
    return digest.hexdigest()[:16]


def _float_vector(values: Sequence[float], where: str) -> np.ndarray:
    try:
        vector = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected numbers, got {values!r}") from None
    if not np.all(np.isfinite(vector)):
        raise ConfigError(f"{where}: expected finite numbers, got {vector.tolist()}")
    return vector
