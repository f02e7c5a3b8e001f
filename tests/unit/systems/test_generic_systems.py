"""The generic path's systems: built-in JAX systems against hand-written formulas and a numpy car,
the jitted RK4 against the numpy base implementation, construction checks, fingerprints."""

from __future__ import annotations

import json
import math
from typing import NamedTuple

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.systems.builtin_systems import BUILTIN_SYSTEMS, builtin_system
from svmpc.systems.control_affine import ControlAffineSystem, SaturatedAxis
from svmpc.systems.jax_system import JaxControlAffineSystem, StateAxis

BUILTINS = sorted(BUILTIN_SYSTEMS)

# non-default parameters, so that the test also sees them reach the equations; the speed limits are exact
# in float32 (the jitted RK4 clamps at float32-rounded limits: see test_rk4_clamps_at_the_exact_float64_limits)
PARAMETERS = {
    "dubins4d": dict(max_turn_rate=1.7, max_acceleration=2.2, min_speed=0.5, max_speed=2.5),
    "unicycle3d": dict(speed=1.7, max_turn_rate=1.2),
    "double_integrator2d": dict(max_acceleration=1.5, max_speed=1.25),
    "kinematic_bicycle4d": dict(wheelbase=0.8, max_steering_angle=0.6, max_acceleration=1.5, min_speed=0.25,
                                max_speed=2.5),
    "kinematic_car5d": dict(wheelbase=0.8, max_steering_angle=0.625, max_steering_rate=1.25, max_acceleration=1.5,
                            min_speed=0.25, max_speed=2.5),
}


def _reference(name: str, p: dict, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand-written f(x) (..., n) and G(x) (..., n, m) of each built-in system."""
    zero = np.zeros(x.shape[:-1])
    one = np.ones(x.shape[:-1])
    if name == "unicycle3d":
        s = p["speed"]
        f = np.stack([s * np.cos(x[..., 2]), s * np.sin(x[..., 2]), zero], axis=-1)
        g = np.stack([zero, zero, one], axis=-1)[..., None]
        return f, g
    if name == "kinematic_car5d":
        v = x[..., 3]
        f = np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), v * np.tan(x[..., 4]) / p["wheelbase"], zero,
                      zero], axis=-1)
        g = np.zeros(x.shape[:-1] + (5, 2))
        g[..., 3, 0] = g[..., 4, 1] = 1.0
        return f, g
    if name == "double_integrator2d":
        f = np.stack([x[..., 2], x[..., 3], zero, zero], axis=-1)
    else:  # dubins4d, kinematic_bicycle4d
        v = x[..., 3]
        f = np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), zero, zero], axis=-1)
    turn = x[..., 3] / p["wheelbase"] if name == "kinematic_bicycle4d" else one
    g = np.stack([np.stack([zero, zero], -1), np.stack([zero, zero], -1), np.stack([turn, zero], -1),
                  np.stack([zero, one], -1)], axis=-2)
    return f, g


def _random_states(system, rng, shape, inner=0.0):
    """Uniform states in the box, saturated axes kept ``inner`` away from their limits."""
    lower, upper = system.state_lower.copy(), system.state_upper.copy()
    for axis in system.saturated_axes:
        lower[axis.state_index] += inner
        upper[axis.state_index] -= inner
    return rng.uniform(lower, upper, size=shape + (system.state_dim,))


def _random_controls(system, rng, shape):
    return rng.uniform(system.control_lower, system.control_upper, size=shape + (system.control_dim,))


@pytest.fixture(scope="module")
def systems():
    return {name: builtin_system(name, PARAMETERS[name]) for name in BUILTINS}


# ------------------------------------------------------------------ formulas
@pytest.mark.parametrize("name", BUILTINS)
@pytest.mark.parametrize("batch", [(), (7,), (2, 3)])
def test_builtin_drift_matrix_dynamics_match_hand_written_formula(systems, name, batch):
    system = systems[name]
    rng = np.random.default_rng(11)
    x = _random_states(system, rng, batch, inner=0.05)
    u = _random_controls(system, rng, batch)
    f_ref, g_ref = _reference(name, PARAMETERS[name], x)
    f, g = system.drift(x), system.control_matrix(x)
    assert f.shape == batch + (system.state_dim,)
    assert g.shape == batch + (system.state_dim, system.control_dim)
    np.testing.assert_allclose(f, f_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(g, g_ref, rtol=1e-13, atol=1e-13)
    # inside the saturation limits the control is not altered
    expected = f_ref + np.einsum("...ij,...j->...i", g_ref, u)
    np.testing.assert_allclose(system.dynamics(x, u), expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_metadata(systems, name):
    system = systems[name]
    p = PARAMETERS[name]
    assert system.name == name
    assert system.parameters == {k: float(v) for k, v in p.items()}
    assert system.position_axes == (0, 1)
    assert len(system.state_names) == system.state_dim
    assert np.all(system.control_upper > system.control_lower)
    if name == "kinematic_bicycle4d":
        np.testing.assert_allclose(system.control_upper, [math.tan(p["max_steering_angle"]), p["max_acceleration"]])
    if name != "double_integrator2d":
        assert system.heading_axis == 2 and system.periodic_axes == (2,)
        assert system.state_lower[2] == pytest.approx(-math.pi) and system.state_upper[2] == pytest.approx(math.pi)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_saturation_zeroes_outward_rates_at_limits(systems, name):
    system = systems[name]
    rng = np.random.default_rng(5)
    for axis in system.saturated_axes:
        for limit, sign in ((axis.upper, 1.0), (axis.lower, -1.0)):
            x = _random_states(system, rng, (6,), inner=0.1)
            x[:, axis.state_index] = limit
            u = _random_controls(system, rng, (6,))
            u[:, axis.control_index] = sign * np.abs(u[:, axis.control_index]) + sign * 0.1
            rate = system.dynamics(x, u)[:, axis.state_index]
            np.testing.assert_allclose(rate, 0.0, atol=1e-15)
            u[:, axis.control_index] *= -1.0  # pushing inward is allowed
            rate = system.dynamics(x, u)[:, axis.state_index]
            assert np.all(rate * sign < 0.0)


# ------------------------------------------------------------------ dubins4d against the paper's formulas
class VehicleConfig(NamedTuple):
    max_turn_rate: float
    max_acceleration: float
    min_speed: float
    max_speed: float


class DubinsCar(ControlAffineSystem):
    """The paper's car written out in numpy (a reference, independent of the JAX system):
    px' = v cos(theta), py' = v sin(theta), theta' = u1, v' = u2 with v in [v_min, v_max]."""

    state_dim = 4
    control_dim = 2
    periodic_axes = (2,)

    def __init__(self, vehicle: VehicleConfig):
        self.saturated_axes = (SaturatedAxis(3, 1, vehicle.min_speed, vehicle.max_speed),)
        self._lower = np.array([-vehicle.max_turn_rate, -vehicle.max_acceleration])
        self._upper = np.array([vehicle.max_turn_rate, vehicle.max_acceleration])

    @property
    def control_lower(self) -> np.ndarray:
        return self._lower

    @property
    def control_upper(self) -> np.ndarray:
        return self._upper

    def drift(self, state, xp=np):
        theta, v = state[..., 2], state[..., 3]
        zero = xp.zeros_like(v)
        return xp.stack([v * xp.cos(theta), v * xp.sin(theta), zero, zero], axis=-1)

    def control_matrix(self, state, xp=np):
        return xp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


VEHICLES = [VehicleConfig(2.5, 3.0, 0.0, 3.0), VehicleConfig(1.7, 2.2, 0.5, 2.5)]


def _dubins_states(vehicle, rng, count):
    """Random states with speeds inside, exactly at and just inside the limits (where a step crosses them)."""
    x = np.column_stack([rng.uniform(-5, 5, count), rng.uniform(-5, 5, count), rng.uniform(-math.pi, math.pi, count),
                         rng.uniform(vehicle.min_speed, vehicle.max_speed, count)])
    k = count // 5
    x[:k, 3] = vehicle.max_speed
    x[k:2 * k, 3] = vehicle.min_speed
    x[2 * k:3 * k, 3] = vehicle.max_speed - 1e-3
    x[3 * k:4 * k, 3] = vehicle.min_speed + 1e-3
    return x


def _dubins_controls(vehicle, rng, count):
    u = np.column_stack([rng.uniform(-vehicle.max_turn_rate, vehicle.max_turn_rate, count),
                         rng.uniform(-vehicle.max_acceleration, vehicle.max_acceleration, count)])
    k = count // 5  # push outward at, and across, the limits
    u[:k, 1] = vehicle.max_acceleration
    u[k:2 * k, 1] = -vehicle.max_acceleration
    u[2 * k:3 * k, 1] = vehicle.max_acceleration
    u[3 * k:4 * k, 1] = -vehicle.max_acceleration
    return u


@pytest.mark.parametrize("vehicle", VEHICLES, ids=["default", "other"])
def test_dubins4d_dynamics_match_dubins_car(vehicle):
    car = DubinsCar(vehicle)
    system = builtin_system("dubins4d", dict(max_turn_rate=vehicle.max_turn_rate,
                                             max_acceleration=vehicle.max_acceleration,
                                             min_speed=vehicle.min_speed, max_speed=vehicle.max_speed))
    rng = np.random.default_rng(2)
    x, u = _dubins_states(vehicle, rng, 50), _dubins_controls(vehicle, rng, 50)
    np.testing.assert_allclose(system.control_lower, car.control_lower, rtol=0, atol=0)
    np.testing.assert_allclose(system.control_upper, car.control_upper, rtol=0, atol=0)
    assert system.saturated_axes == car.saturated_axes
    np.testing.assert_allclose(system.drift(x), car.drift(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(system.dynamics(x, u), car.dynamics(x, u), rtol=0, atol=1e-12)
    rates = system.dynamics(x, u)[:20, 3]
    np.testing.assert_array_equal(rates, 0.0)  # at the limits, pushed outward: saturated
    for i in range(0, 50, 7):  # single states too
        np.testing.assert_allclose(system.dynamics(x[i], u[i]), car.dynamics(x[i], u[i]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("vehicle", VEHICLES, ids=["default", "other"])
@pytest.mark.parametrize("dt, substeps", [(0.01, 1), (0.01, 4), (0.2, 3)])
def test_dubins4d_rk4_matches_dubins_car_with_clamping(vehicle, dt, substeps):
    car = DubinsCar(vehicle)
    system = builtin_system("dubins4d", dict(max_turn_rate=vehicle.max_turn_rate,
                                             max_acceleration=vehicle.max_acceleration,
                                             min_speed=vehicle.min_speed, max_speed=vehicle.max_speed))
    rng = np.random.default_rng(3)
    x, u = _dubins_states(vehicle, rng, 50), _dubins_controls(vehicle, rng, 50)
    got = system.rk4_step(x, u, dt, substeps)
    expected = car.rk4_step(x, u, dt, substeps)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert np.all(got[:, 3] <= vehicle.max_speed) and np.all(got[:, 3] >= vehicle.min_speed)
    # states pushed across a limit end exactly on it
    np.testing.assert_array_equal(got[:10, 3], vehicle.max_speed)
    np.testing.assert_array_equal(got[10:20, 3], vehicle.min_speed)
    if dt * vehicle.max_acceleration / substeps > 2e-3:
        np.testing.assert_array_equal(got[20:30, 3], vehicle.max_speed)
        np.testing.assert_array_equal(got[30:40, 3], vehicle.min_speed)
    for i in (0, 13, 27, 44):
        np.testing.assert_allclose(system.rk4_step(x[i], u[i], dt, substeps), car.rk4_step(x[i], u[i], dt, substeps),
                                   rtol=0, atol=1e-12)


# ------------------------------------------------------------------ jitted RK4 against the numpy base RK4
@pytest.mark.parametrize("name", BUILTINS)
@pytest.mark.parametrize("dt, substeps", [(0.01, 1), (0.3, 3)])
def test_jax_rk4_matches_numpy_base_rk4(systems, name, dt, substeps):
    system = systems[name]
    rng = np.random.default_rng(7)
    x = _random_states(system, rng, (40,))
    for axis in system.saturated_axes:  # some states on the limits
        x[:8, axis.state_index] = axis.upper
        x[8:16, axis.state_index] = axis.lower
    u = _random_controls(system, rng, (40,))
    got = system.rk4_step(x, u, dt, substeps)
    expected = ControlAffineSystem.rk4_step(system, x, u, dt, substeps)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    single = system.rk4_step(x[3], u[3], dt, substeps)
    assert single.shape == (system.state_dim,)
    np.testing.assert_allclose(single, ControlAffineSystem.rk4_step(system, x[3], u[3], dt, substeps),
                               rtol=0, atol=1e-12)


def test_user_system_rk4_matches_numpy_base_rk4():
    """A user system with a state-dependent G and a saturated axis, not a built-in one."""
    import jax.numpy as jnp

    system = JaxControlAffineSystem(
        "pendulum-cart", (StateAxis("p", -2, 2), StateAxis("q", -3, 3), StateAxis("phi", -math.pi, math.pi, True),
                          StateAxis("w", -1.0, 1.0)),
        ("a", "b"), (-1.0, -2.0), (1.0, 2.0),
        lambda x: jnp.stack([x[1], -jnp.sin(x[2]) + 0.1 * x[3], x[3], -0.2 * x[3]]),
        lambda x: jnp.stack([jnp.stack([0.0 * x[0], 0.0 * x[0]]), jnp.stack([jnp.cos(x[2]), 0.0 * x[0]]),
                             jnp.stack([0.0 * x[0], 0.5 + x[0] ** 2]), jnp.stack([0.0 * x[0] + 1.0, 0.0 * x[0]])]),
        saturated_axes=(SaturatedAxis(3, 0, -1.0, 1.0),), heading_axis=2,
    )
    rng = np.random.default_rng(0)
    x = _random_states(system, rng, (30,))
    u = _random_controls(system, rng, (30,))
    np.testing.assert_allclose(system.rk4_step(x, u, 0.1, 3), ControlAffineSystem.rk4_step(system, x, u, 0.1, 3),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("name, parameters, axis", [
    ("dubins4d", {"min_speed": 0.1, "max_speed": 2.2}, 3),
    ("double_integrator2d", {"max_speed": 1.3}, 2),
])
def test_rk4_clamps_at_the_exact_float64_limits(name, parameters, axis):
    system = builtin_system(name, parameters)
    limit = next(a for a in system.saturated_axes if a.state_index == axis)
    x = (system.state_lower + system.state_upper) / 2.0
    u = np.zeros(system.control_dim)
    x[axis], u[limit.control_index] = limit.upper - 1e-3, system.control_upper[limit.control_index]
    up = system.rk4_step(x, u, 0.05, 2)[axis]
    x[axis], u[limit.control_index] = limit.lower + 1e-3, system.control_lower[limit.control_index]
    down = system.rk4_step(x, u, 0.05, 2)[axis]
    assert (up, down) == (limit.upper, limit.lower)


# ------------------------------------------------------------------ construction checks
AXES = (StateAxis("px", -5, 5), StateAxis("py", -5, 5), StateAxis("theta", -math.pi, math.pi, periodic=True))


def _unicycle(**overrides):
    import jax.numpy as jnp

    arguments = dict(
        name="my-unicycle", state_axes=AXES, control_names=("turn_rate",), control_lower=(-1.5,),
        control_upper=(1.5,), drift=lambda x: jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), jnp.zeros_like(x[2])]),
        control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]), heading_axis=2,
    )
    arguments.update(overrides)
    return JaxControlAffineSystem(**arguments)


def _bad_system_cases():
    import jax.numpy as jnp

    return {
        "drift-shape": (dict(drift=lambda x: jnp.stack([x[0], x[1]])), "drift"),
        "drift-matrix-shape": (dict(drift=lambda x: jnp.zeros((3, 1))), "drift"),
        "matrix-shape": (dict(control_matrix=lambda x: jnp.zeros((3, 2))), "control_matrix"),
        "matrix-vector": (dict(control_matrix=lambda x: jnp.zeros(3)), "control_matrix"),
        "drift-not-finite": (dict(drift=lambda x: jnp.stack([jnp.log(x[0]), x[1], x[2]])), "not finite"),
        "matrix-not-finite": (dict(control_matrix=lambda x: jnp.stack([x[:1] / 0.0, x[1:2], x[2:3]])),
                              "not finite"),
        "drift-nan-off-centre": (dict(drift=lambda x: jnp.stack([jnp.sqrt(x[0]), x[1], x[2]])), "not finite"),
        "drift-raises": (dict(drift=lambda x: x @ jnp.ones((5,))), "drift"),
        "controls-inverted": (dict(control_lower=(1.5,), control_upper=(-1.5,)), "lower < upper"),
        "controls-equal": (dict(control_lower=(1.0,), control_upper=(1.0,)), "lower < upper"),
        "controls-count": (dict(control_lower=(-1.0, -1.0)), "one lower and one upper"),
        "controls-not-finite": (dict(control_upper=(math.inf,)), "finite"),
        "controls-not-numbers": (dict(control_lower=("low",)), "numbers"),
        "saturated-state-out-of-range": (dict(saturated_axes=(SaturatedAxis(3, 0, -1.0, 1.0),)), "saturated axis"),
        "saturated-negative-index": (dict(saturated_axes=(SaturatedAxis(-1, 0, -1.0, 1.0),)), "saturated axis"),
        "saturated-control-out-of-range": (dict(saturated_axes=(SaturatedAxis(0, 1, -1.0, 1.0),)),
                                           "saturated axis"),
        "saturated-inverted": (dict(saturated_axes=(SaturatedAxis(0, 0, 1.0, -1.0),)), "lower < upper"),
        "position-axes": (dict(position_axes=(0, 0)), "position_axes"),
        "position-axes-range": (dict(position_axes=(0, 3)), "position_axes"),
        "heading-not-periodic": (dict(heading_axis=0), "heading_axis"),
        "empty-name": (dict(name=""), "name"),
        "no-axes": (dict(state_axes=()), "state axis"),
    }


@pytest.mark.parametrize("case", sorted(_bad_system_cases()))
def test_bad_system_is_a_one_line_config_error(case):
    overrides, fragment = _bad_system_cases()[case]
    with pytest.raises(ConfigError) as info:
        _unicycle(**overrides)
    message = str(info.value)
    assert "\n" not in message
    assert fragment in message


def test_drift_returning_a_list_is_taken_as_an_array():
    system = _unicycle(drift=lambda x: [x[0], x[1], x[2]])
    np.testing.assert_allclose(system.drift(np.array([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("lower, upper, periodic, fragment", [
    (0.0, math.pi, True, "periodic"),
    (-math.pi, 2 * math.pi, True, "periodic"),
    (0.0, 2 * math.pi + 1e-3, True, "periodic"),
    (1.0, 1.0, False, "must exceed"),
    (2.0, 1.0, False, "must exceed"),
    (0.0, math.inf, False, "finite"),
    (math.nan, 1.0, False, "finite"),
])
def test_bad_state_axis_is_a_one_line_config_error(lower, upper, periodic, fragment):
    with pytest.raises(ConfigError) as info:
        StateAxis("a", lower, upper, periodic)
    assert "\n" not in str(info.value) and fragment in str(info.value)


def test_periodic_axis_spanning_one_turn_elsewhere_is_accepted():
    axis = StateAxis("phi", 0.0, 2 * math.pi, periodic=True)
    assert axis.upper - axis.lower == pytest.approx(2 * math.pi)


@pytest.mark.parametrize("name, parameters, fragment", [
    ("hovercraft", {}, "unknown system 'hovercraft'"),
    ("unicycle3d", {"wheels": 3}, "unknown parameter"),
    ("unicycle3d", {"speed": -1}, "speed: must be > 0"),
    ("unicycle3d", {"speed": 0}, "speed: must be > 0"),
    ("unicycle3d", {"max_turn_rate": 0.0}, "max_turn_rate: must be > 0"),
    ("dubins4d", {"max_speed": -3.0}, "max_speed: must be > 0"),
    ("dubins4d", {"min_speed": -0.5}, "min_speed: must be >= 0"),
    ("dubins4d", {"min_speed": 3.0}, "must exceed min_speed"),
    ("double_integrator2d", {"max_acceleration": 0}, "max_acceleration: must be > 0"),
    ("kinematic_bicycle4d", {"wheelbase": -0.5}, "wheelbase: must be > 0"),
    ("kinematic_bicycle4d", {"max_steering_angle": 2.0}, "max_steering_angle"),
    ("kinematic_car5d", {"max_steering_angle": 2.0}, "max_steering_angle"),
    ("kinematic_car5d", {"max_steering_rate": 0.0}, "max_steering_rate: must be > 0"),
    ("kinematic_car5d", {"min_speed": 3.0}, "must exceed min_speed"),
    ("unicycle3d", {"speed": "fast"}, "finite number"),
    ("unicycle3d", {"speed": True}, "finite number"),
    ("unicycle3d", {"speed": [1.0]}, "finite number"),
    ("unicycle3d", {"speed": None}, "finite number"),
    ("unicycle3d", {"speed": math.nan}, "finite number"),
    ("unicycle3d", {"speed": math.inf}, "finite number"),
])
def test_bad_builtin_is_a_one_line_config_error(name, parameters, fragment):
    with pytest.raises(ConfigError) as info:
        builtin_system(name, parameters)
    assert "\n" not in str(info.value)
    assert fragment in str(info.value)


def test_builtin_defaults_and_integer_parameters():
    system = builtin_system("unicycle3d", {"speed": 2})
    assert system.parameters == {"speed": 2.0, "max_turn_rate": 1.5}
    assert isinstance(system.parameters["speed"], float)
    assert builtin_system("dubins4d").parameters == dict(BUILTIN_SYSTEMS["dubins4d"].defaults)


# ------------------------------------------------------------------ description and fingerprint
@pytest.mark.parametrize("name", BUILTINS)
def test_describe_is_stable_and_json(name):
    a = builtin_system(name, PARAMETERS[name])
    b = builtin_system(name, PARAMETERS[name])
    first = a.describe()
    assert first == a.describe() == b.describe()
    assert json.loads(json.dumps(first)) == first
    fingerprint = first["dynamics_fingerprint"]
    assert isinstance(fingerprint, str) and len(fingerprint) == 16
    int(fingerprint, 16)


def test_fingerprints_of_builtins_differ():
    prints = {builtin_system(name).dynamics_fingerprint() for name in BUILTINS}
    assert len(prints) == len(BUILTINS)


def test_fingerprint_changes_with_the_dynamics():
    import jax.numpy as jnp

    base = _unicycle().dynamics_fingerprint()
    assert _unicycle(name="renamed").dynamics_fingerprint() == base  # the name is not the dynamics
    assert _unicycle(control_lower=(-1.0,)).dynamics_fingerprint() == base  # bounds are described elsewhere
    faster = _unicycle(drift=lambda x: jnp.stack([2.0 * jnp.cos(x[2]), 2.0 * jnp.sin(x[2]), jnp.zeros_like(x[2])]))
    swapped = _unicycle(drift=lambda x: jnp.stack([jnp.sin(x[2]), jnp.cos(x[2]), jnp.zeros_like(x[2])]))
    state_dependent = _unicycle(control_matrix=lambda x: jnp.stack([0.0 * x[:1], 0.0 * x[:1], 1.0 + 0.0 * x[:1]]))
    assert len({base, faster.dynamics_fingerprint(), swapped.dynamics_fingerprint(),
                state_dependent.dynamics_fingerprint()}) == 4
    assert builtin_system("unicycle3d", {"speed": 2.0}).dynamics_fingerprint() != \
        builtin_system("unicycle3d").dynamics_fingerprint()
    assert builtin_system("kinematic_bicycle4d", {"wheelbase": 1.0}).dynamics_fingerprint() != \
        builtin_system("kinematic_bicycle4d").dynamics_fingerprint()
    # described parameters and bounds still separate systems whose equations are the same
    assert builtin_system("dubins4d", {"max_speed": 2.0}).describe() != builtin_system("dubins4d").describe()


def test_fingerprint_sees_a_changed_constant_control_matrix():
    import jax.numpy as jnp

    one = _unicycle(control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]))
    two = _unicycle(control_matrix=lambda x: jnp.array([[0.0], [0.0], [2.0]]))
    np.testing.assert_allclose(two.control_matrix(np.zeros(3))[2, 0], 2.0)
    assert one.dynamics_fingerprint() != two.dynamics_fingerprint()
