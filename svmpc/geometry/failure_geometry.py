"""Failure margins l(x) built from planar shapes or from a user jax function.

A failure margin is negative exactly on the failure set.  Every margin here
offers the same interface: ``margin`` (one state, scalar fast path),
``margin_grid`` (states (..., n), vectorised), ``margin_jax`` (jax.numpy,
traceable and differentiable: what a learned value trains on), and the per-row form used by
the MPC's terminal/path constraints, ``row_count`` / ``row_names`` /
``rows_and_gradients``, where l(x) = min over rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from svmpc.errors import ConfigError, StateError
from svmpc.geometry.planar_shapes import Arena, PlanarShape

_CHUNK = 65536


def _jax_min(values: Sequence[Any]) -> Any:
    """Elementwise minimum of jax arrays (one or more)."""
    import jax.numpy as jnp

    out = values[0]
    for value in values[1:]:
        out = jnp.minimum(out, value)
    return out


@dataclass(frozen=True)
class PlanarFailureGeometry:
    """l(x) = min(arena clearance, min_i obstacle clearance) at (x[a0], x[a1]).

    Outside the union of failure regions this is the exact Euclidean distance
    to it; inside it is exact when a point lies in one region only, and a lower
    bound of the depth (in magnitude) where regions overlap.  Rows are
    [arena clearance (if an arena)] + [one row per obstacle].
    """

    position_axes: tuple[int, int]
    arena: Arena | None = None
    obstacles: tuple[PlanarShape, ...] = ()
    _shapes: tuple[PlanarShape, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        axes = tuple(self.position_axes)
        valid = all(not isinstance(a, bool) and isinstance(a, (int, np.integer)) and a >= 0
                    for a in axes)
        if len(axes) != 2 or not valid or axes[0] == axes[1]:
            raise ConfigError(
                f"position_axes: expected two distinct indices >= 0, got {self.position_axes!r}")
        object.__setattr__(self, "position_axes", (int(axes[0]), int(axes[1])))
        if self.arena is not None and not isinstance(self.arena, Arena):
            raise ConfigError(f"arena: expected an Arena, got {type(self.arena).__name__}")
        obstacles = tuple(self.obstacles)
        for i, shape in enumerate(obstacles):
            if isinstance(shape, Arena) or not hasattr(shape, "clearance_and_gradient"):
                raise ConfigError(f"obstacles[{i}]: expected a disc, box, polygon or half-plane")
        if self.arena is None and not obstacles:
            raise ConfigError("planar failure geometry: needs an arena or at least one obstacle")
        object.__setattr__(self, "obstacles", obstacles)
        arena = (self.arena,) if self.arena is not None else ()
        object.__setattr__(self, "_shapes", arena + obstacles)

    @property
    def row_count(self) -> int:
        return len(self._shapes)

    def row_names(self) -> tuple[str, ...]:
        names = ("arena",) if self.arena is not None else ()
        return names + tuple(f"obstacle_{i}:{s.kind}" for i, s in enumerate(self.obstacles))

    def _position(self, state: Sequence[float]) -> tuple[float, float]:
        a0, a1 = self.position_axes
        try:
            px, py = float(state[a0]), float(state[a1])
        except (IndexError, TypeError, ValueError):
            raise StateError(f"state: needs finite entries at positions {a0} and {a1}") from None
        if not (math.isfinite(px) and math.isfinite(py)):
            raise StateError(f"state: position ({px}, {py}) is not finite")
        return px, py

    def margin(self, state: Sequence[float]) -> float:
        """l at one state (scalar code)."""
        px, py = self._position(state)
        return min(s.clearance_and_gradient(px, py)[0] for s in self._shapes)

    def margin_grid(self, states: np.ndarray) -> np.ndarray:
        """l on states of shape (..., n), returning shape (...)."""
        states = np.asarray(states, dtype=float)
        a0, a1 = self.position_axes
        if states.ndim == 0 or states.shape[-1] <= max(a0, a1):
            raise StateError(
                f"states: last axis must hold index {max(a0, a1)}, got shape {states.shape}")
        points = states[..., [a0, a1]]
        if not np.isfinite(points).all():
            raise StateError("states: positions contain NaN or infinity")
        return np.minimum.reduce([s.clearance(points) for s in self._shapes])

    def margin_jax(self, x: Any) -> Any:
        """l at one jax state x (n,) (or states (..., n) -> (...)): traceable, no validation."""
        import jax.numpy as jnp

        x = jnp.asarray(x)
        points = jnp.stack([x[..., self.position_axes[0]], x[..., self.position_axes[1]]], axis=-1)
        return _jax_min([s.clearance(points, jnp) for s in self._shapes])

    def rows_and_gradients(self, state: Sequence[float], out_values: np.ndarray,
                           out_gradients: np.ndarray) -> None:
        """Fill out_values[k] and out_gradients[k, :] (w.r.t. the full state) for every row."""
        px, py = self._position(state)
        a0, a1 = self.position_axes
        out_gradients.fill(0.0)
        for k, shape in enumerate(self._shapes):
            d, gx, gy = shape.clearance_and_gradient(px, py)
            out_values[k] = d
            out_gradients[k, a0] = gx
            out_gradients[k, a1] = gy

    def contains(self, state: Sequence[float]) -> bool:
        """True when the state is in the failure set (l < 0)."""
        return self.margin(state) < 0.0

    def describe(self) -> dict[str, Any]:
        """What a value computed against this geometry depends on (its stored form)."""
        return self.to_dict()

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {"kind": "planar", "position_axes": list(self.position_axes)}
        if self.arena is not None:
            data["arena"] = self.arena.to_dict()
        data["obstacles"] = [s.to_dict() for s in self.obstacles]
        return data


@dataclass(frozen=True)
class FunctionFailure:
    """A user failure margin l(x) written in jax.numpy: one row, gradient by autodiff.

    ``function`` maps a state of shape (state_dim,) to a scalar; it is jitted
    and probed at construction (zeros and three random states).  Evaluation
    uses jax's default float dtype (float32 unless x64 is enabled); results
    are returned as Python floats / float64 numpy arrays.
    """

    function: Callable[[Any], Any]
    state_dim: int
    name: str = "user"
    _jit: Any = field(init=False, repr=False, compare=False)
    _grid: Any = field(init=False, repr=False, compare=False)
    _value_and_grad: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        import jax

        if not callable(self.function):
            raise ConfigError("failure function: expected a callable")
        dim = self.state_dim
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise ConfigError(f"failure function: state_dim must be an integer >= 1, got {dim!r}")
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("failure function: name must be a non-empty string")
        jitted = jax.jit(self.function)
        object.__setattr__(self, "_jit", jitted)
        object.__setattr__(self, "_grid", jax.jit(jax.vmap(self.function)))
        object.__setattr__(self, "_value_and_grad", jax.jit(jax.value_and_grad(self.function)))
        rng = np.random.default_rng(0)
        probes = [np.zeros(dim)] + [rng.standard_normal(dim) for _ in range(3)]
        for probe in probes:
            try:
                value = np.asarray(jitted(self._cast(probe)))
            except Exception as exc:  # noqa: BLE001 - any user error becomes one line
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                raise ConfigError(f"failure function {self.name!r} failed on a probe state: "
                                  f"{type(exc).__name__}: {first}") from None
            if value.shape != ():
                raise ConfigError(f"failure function must return a scalar, got shape {value.shape}")
            if not np.isfinite(value):
                raise ConfigError(f"failure function {self.name!r} returned a non-finite value "
                                  f"{float(value)} at a probe state")

    @staticmethod
    def _cast(x: np.ndarray) -> Any:
        import jax.numpy as jnp

        return jnp.asarray(x, dtype=jnp.result_type(float))

    def _state(self, state: Sequence[float]) -> np.ndarray:
        x = np.asarray(state, dtype=float)
        if x.shape != (self.state_dim,):
            raise StateError(f"state: expected shape ({self.state_dim},), got {x.shape}")
        if not np.isfinite(x).all():
            raise StateError("state: contains NaN or infinity")
        return x

    @property
    def row_count(self) -> int:
        return 1

    def row_names(self) -> tuple[str, ...]:
        return (self.name,)

    def margin(self, state: Sequence[float]) -> float:
        """l at one state."""
        return float(self._jit(self._cast(self._state(state))))

    def margin_grid(self, states: np.ndarray) -> np.ndarray:
        """l on states (..., state_dim) -> (...), vmapped in chunks of 65536 states."""
        states = np.asarray(states, dtype=float)
        if states.ndim == 0 or states.shape[-1] != self.state_dim:
            raise StateError(
                f"states: last axis must have size {self.state_dim}, got shape {states.shape}")
        flat = states.reshape(-1, self.state_dim)
        if flat.shape[0] <= _CHUNK:
            out = np.asarray(self._grid(self._cast(flat)), dtype=np.float64)
        else:  # equal-sized (padded) chunks: one compilation
            out = np.empty(flat.shape[0])
            for start in range(0, flat.shape[0], _CHUNK):
                block = flat[start:start + _CHUNK]
                count = block.shape[0]
                if count < _CHUNK:
                    block = np.concatenate([block, np.repeat(block[-1:], _CHUNK - count, axis=0)])
                out[start:start + count] = np.asarray(self._grid(self._cast(block)))[:count]
        return out.reshape(states.shape[:-1])

    def margin_jax(self, x: Any) -> Any:
        """l at one jax state x (state_dim,): the user function itself (traceable)."""
        return self.function(x)

    def rows_and_gradients(self, state: Sequence[float], out_values: np.ndarray,
                           out_gradients: np.ndarray) -> None:
        """out_values[0] = l(x), out_gradients[0, :] = dl/dx (jitted autodiff)."""
        value, grad = self._value_and_grad(self._cast(self._state(state)))
        out_values[0] = float(value)
        out_gradients[0, :] = np.asarray(grad, dtype=np.float64)

    def contains(self, state: Sequence[float]) -> bool:
        return self.margin(state) < 0.0

    def describe(self) -> dict[str, Any]:
        """What a value computed against this margin depends on: its name and a fingerprint of the function."""
        from svmpc.systems.jax_system import function_fingerprint

        probes = np.random.default_rng(1).standard_normal((4, self.state_dim))
        return {"kind": "function", "name": self.name, "fingerprint": function_fingerprint((self.function,), probes)}


@dataclass(frozen=True)
class CombinedFailure:
    """l(x) = min over parts (PlanarFailureGeometry / FunctionFailure); rows concatenated."""

    parts: tuple[PlanarFailureGeometry | FunctionFailure, ...]

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        if not parts:
            raise ConfigError("combined failure: needs at least one part")
        for i, part in enumerate(parts):
            if not isinstance(part, (PlanarFailureGeometry, FunctionFailure)):
                raise ConfigError(f"combined failure: part {i} is a {type(part).__name__}, "
                                  "expected PlanarFailureGeometry or FunctionFailure")
        dims = {p.state_dim for p in parts if isinstance(p, FunctionFailure)}
        if len(dims) > 1:
            raise ConfigError(
                f"combined failure: user functions disagree on state_dim {sorted(dims)}")
        object.__setattr__(self, "parts", parts)

    @property
    def row_count(self) -> int:
        return sum(p.row_count for p in self.parts)

    def row_names(self) -> tuple[str, ...]:
        return tuple(name for p in self.parts for name in p.row_names())

    def margin(self, state: Sequence[float]) -> float:
        return min(p.margin(state) for p in self.parts)

    def margin_grid(self, states: np.ndarray) -> np.ndarray:
        return np.minimum.reduce([p.margin_grid(states) for p in self.parts])

    def margin_jax(self, x: Any) -> Any:
        """l at one jax state x: the min over the parts' ``margin_jax`` (traceable)."""
        return _jax_min([p.margin_jax(x) for p in self.parts])

    def rows_and_gradients(self, state: Sequence[float], out_values: np.ndarray,
                           out_gradients: np.ndarray) -> None:
        k = 0
        for part in self.parts:
            r = part.row_count
            part.rows_and_gradients(state, out_values[k:k + r], out_gradients[k:k + r])
            k += r

    def contains(self, state: Sequence[float]) -> bool:
        return self.margin(state) < 0.0

    def describe(self) -> dict[str, Any]:
        """What a value computed against this margin depends on (every part, user functions fingerprinted)."""
        return {"kind": "combined", "parts": [p.describe() for p in self.parts]}
