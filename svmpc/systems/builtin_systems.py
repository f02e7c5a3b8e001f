"""The built-in systems a scenario file can name, each a few lines of jax.numpy.

| name | state | controls |
|---|---|---|
| ``dubins4d`` | px, py, theta, v (v saturated in [min_speed, max_speed]) | turn rate, acceleration |
| ``unicycle3d`` | px, py, theta (constant speed) | turn rate |
| ``double_integrator2d`` | px, py, vx, vy (each velocity saturated) | ax, ay |
| ``kinematic_bicycle4d`` | px, py, theta, v (v saturated) | tan(steering angle), acceleration |
| ``kinematic_car5d`` | px, py, theta, v, delta (v and the steering angle delta saturated) | acceleration, steering rate |

Each is an ordinary :class:`~svmpc.systems.jax_system.JaxControlAffineSystem`:
a user system is built exactly the same way (see docs/custom_systems.md).  The
position axes' bounds here are nominal: a scenario's value grid spans its
arena (plus padding) on those axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from svmpc.config.toml_fields import check_file_number
from svmpc.errors import ConfigError
from svmpc.systems.control_affine import SaturatedAxis
from svmpc.systems.jax_system import JaxControlAffineSystem, StateAxis

_PLANE = (StateAxis("px", -5.0, 5.0), StateAxis("py", -5.0, 5.0))
_HEADING = StateAxis("theta", -math.pi, math.pi, periodic=True)


def dubins4d(max_turn_rate: float = 2.5, max_acceleration: float = 3.0, min_speed: float = 0.0,
             max_speed: float = 3.0) -> JaxControlAffineSystem:
    """px' = v cos(theta), py' = v sin(theta), theta' = u1, v' = u2 (the paper's car)."""
    import jax.numpy as jnp

    _require(min_speed < max_speed, f"dubins4d: max_speed ({max_speed}) must exceed min_speed ({min_speed})")

    def drift(x):
        zero = jnp.zeros_like(x[3])
        return jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), zero, zero])

    return JaxControlAffineSystem(
        "dubins4d", (*_PLANE, _HEADING, StateAxis("v", min_speed, max_speed)),
        ("turn_rate", "acceleration"), (-max_turn_rate, -max_acceleration), (max_turn_rate, max_acceleration),
        drift, lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        saturated_axes=(SaturatedAxis(3, 1, min_speed, max_speed),), heading_axis=2, velocity_axes=(3,),
        parameters=dict(max_turn_rate=max_turn_rate, max_acceleration=max_acceleration,
                        min_speed=min_speed, max_speed=max_speed),
    )


def unicycle3d(speed: float = 1.0, max_turn_rate: float = 1.5) -> JaxControlAffineSystem:
    """px' = s cos(theta), py' = s sin(theta), theta' = u at a constant speed s (it can never stop)."""
    import jax.numpy as jnp

    return JaxControlAffineSystem(
        "unicycle3d", (*_PLANE, _HEADING), ("turn_rate",), (-max_turn_rate,), (max_turn_rate,),
        lambda x: jnp.stack([speed * jnp.cos(x[2]), speed * jnp.sin(x[2]), jnp.zeros_like(x[2])]),
        lambda x: jnp.array([[0.0], [0.0], [1.0]]), heading_axis=2,
        parameters=dict(speed=speed, max_turn_rate=max_turn_rate),
    )


def double_integrator2d(max_acceleration: float = 2.0, max_speed: float = 2.0) -> JaxControlAffineSystem:
    """A point robot: p'' = a, |a_i| <= max_acceleration, |v_i| <= max_speed per axis."""
    import jax.numpy as jnp

    def drift(x):
        zero = jnp.zeros_like(x[2])
        return jnp.stack([x[2], x[3], zero, zero])

    return JaxControlAffineSystem(
        "double_integrator2d",
        (*_PLANE, StateAxis("vx", -max_speed, max_speed), StateAxis("vy", -max_speed, max_speed)),
        ("ax", "ay"), (-max_acceleration, -max_acceleration), (max_acceleration, max_acceleration),
        drift, lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        saturated_axes=(SaturatedAxis(2, 0, -max_speed, max_speed), SaturatedAxis(3, 1, -max_speed, max_speed)),
        velocity_axes=(2, 3), parameters=dict(max_acceleration=max_acceleration, max_speed=max_speed),
    )


def kinematic_bicycle4d(wheelbase: float = 0.5, max_steering_angle: float = 0.5, max_acceleration: float = 2.0,
                        min_speed: float = 0.0, max_speed: float = 2.0) -> JaxControlAffineSystem:
    """Rear-axle bicycle: theta' = v tan(delta) / L, v' = a; the control is tan(delta) (control-affine).

    Unlike the Dubins car it cannot turn on the spot: its turn rate is bounded by v tan(delta_max) / L.
    """
    import jax.numpy as jnp

    _require(0.0 < max_steering_angle < math.pi / 2, "kinematic_bicycle4d: max_steering_angle must be in (0, pi/2)")
    _require(min_speed < max_speed, f"kinematic_bicycle4d: max_speed ({max_speed}) must exceed min_speed")
    tan_max = math.tan(max_steering_angle)

    def drift(x):
        zero = jnp.zeros_like(x[3])
        return jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), zero, zero])

    def control_matrix(x):
        zero = jnp.zeros_like(x[3])
        return jnp.stack([jnp.stack([zero, zero]), jnp.stack([zero, zero]),
                          jnp.stack([x[3] / wheelbase, zero]), jnp.stack([zero, zero + 1.0])])

    return JaxControlAffineSystem(
        "kinematic_bicycle4d", (*_PLANE, _HEADING, StateAxis("v", min_speed, max_speed)),
        ("tan_steering", "acceleration"), (-tan_max, -max_acceleration), (tan_max, max_acceleration),
        drift, control_matrix, saturated_axes=(SaturatedAxis(3, 1, min_speed, max_speed),), heading_axis=2,
        velocity_axes=(3,), parameters=dict(wheelbase=wheelbase, max_steering_angle=max_steering_angle,
                        max_acceleration=max_acceleration, min_speed=min_speed, max_speed=max_speed),
    )


def kinematic_car5d(wheelbase: float = 0.5, max_steering_angle: float = 0.5, max_steering_rate: float = 1.5,
                    max_acceleration: float = 2.0, min_speed: float = 0.0,
                    max_speed: float = 2.0) -> JaxControlAffineSystem:
    """A car whose steering angle is a state: theta' = v tan(delta) / L, v' = a, delta' = omega.

    Five state axes (px, py, theta, v, delta); it must steer before it turns, at most
    ``max_steering_rate`` rad/s, and the angle stops at +-``max_steering_angle``.
    """
    import jax.numpy as jnp

    _require(0.0 < max_steering_angle < math.pi / 2, "kinematic_car5d: max_steering_angle must be in (0, pi/2)")
    _require(min_speed < max_speed, f"kinematic_car5d: max_speed ({max_speed}) must exceed min_speed")

    def drift(x):
        zero = jnp.zeros_like(x[3])
        return jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), x[3] * jnp.tan(x[4]) / wheelbase, zero, zero])

    return JaxControlAffineSystem(
        "kinematic_car5d", (*_PLANE, _HEADING, StateAxis("v", min_speed, max_speed),
                            StateAxis("delta", -max_steering_angle, max_steering_angle)),
        ("acceleration", "steering_rate"), (-max_acceleration, -max_steering_rate),
        (max_acceleration, max_steering_rate),
        drift, lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        saturated_axes=(SaturatedAxis(3, 0, min_speed, max_speed),
                        SaturatedAxis(4, 1, -max_steering_angle, max_steering_angle)),
        heading_axis=2, velocity_axes=(3,),
        parameters=dict(wheelbase=wheelbase, max_steering_angle=max_steering_angle,
                        max_steering_rate=max_steering_rate, max_acceleration=max_acceleration,
                        min_speed=min_speed, max_speed=max_speed),
    )


@dataclass(frozen=True)
class BuiltinSystem:
    """A named factory and the defaults of its parameters (all floats)."""

    name: str
    build: Callable[..., JaxControlAffineSystem]
    defaults: Mapping[str, float]
    positive: tuple[str, ...]  # parameters that must be > 0


BUILTIN_SYSTEMS: dict[str, BuiltinSystem] = {
    "dubins4d": BuiltinSystem("dubins4d", dubins4d, dict(max_turn_rate=2.5, max_acceleration=3.0, min_speed=0.0,
                                                        max_speed=3.0), ("max_turn_rate", "max_acceleration",
                                                                         "max_speed")),
    "unicycle3d": BuiltinSystem("unicycle3d", unicycle3d, dict(speed=1.0, max_turn_rate=1.5),
                                ("speed", "max_turn_rate")),
    "double_integrator2d": BuiltinSystem("double_integrator2d", double_integrator2d,
                                         dict(max_acceleration=2.0, max_speed=2.0), ("max_acceleration", "max_speed")),
    "kinematic_bicycle4d": BuiltinSystem(
        "kinematic_bicycle4d", kinematic_bicycle4d,
        dict(wheelbase=0.5, max_steering_angle=0.5, max_acceleration=2.0, min_speed=0.0, max_speed=2.0),
        ("wheelbase", "max_steering_angle", "max_acceleration", "max_speed")),
    "kinematic_car5d": BuiltinSystem(
        "kinematic_car5d", kinematic_car5d,
        dict(wheelbase=0.5, max_steering_angle=0.5, max_steering_rate=1.5, max_acceleration=2.0, min_speed=0.0,
             max_speed=2.0), ("wheelbase", "max_steering_angle", "max_steering_rate", "max_acceleration", "max_speed")),
}


def builtin_system(name: str, parameters: Mapping[str, Any] | None = None,
                   where: str = "system") -> JaxControlAffineSystem:
    """Build the built-in system ``name`` with ``parameters`` (missing ones take their defaults).

    Errors name the field as ``{where}.kind`` or ``{where}.<parameter>`` (a scenario file passes
    its own location, e.g. ``dubins.toml.system``).
    """
    if name not in BUILTIN_SYSTEMS:
        raise ConfigError(f"{where}.kind: unknown system '{name}'; built-in systems: "
                          f"{', '.join(sorted(BUILTIN_SYSTEMS))}")
    entry = BUILTIN_SYSTEMS[name]
    given = dict(parameters or {})
    unknown = sorted(set(given) - set(entry.defaults))
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown parameter(s) {', '.join(unknown)} of '{name}'; "
                          f"allowed: {', '.join(sorted(entry.defaults))}")
    values: dict[str, float] = {}
    for key, default in entry.defaults.items():
        value = given.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{where}.{key}: must be a finite number, got {value!r}")
        check_file_number(value, f"{where}.{key}")
        if key in entry.positive and not value > 0:
            raise ConfigError(f"{where}.{key}: must be > 0, got {value}")
        if key not in entry.positive and value < 0:
            raise ConfigError(f"{where}.{key}: must be >= 0, got {value}")
        values[key] = float(value)
    try:
        return entry.build(**values)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)
