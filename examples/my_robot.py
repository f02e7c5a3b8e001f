"""A system of your own for the command line: examples/my_robot.toml names ``make_system`` below.

    svmpc study --scenario examples/my_robot.toml --trials 2 --horizons 10
    svmpc verify --scenario examples/my_robot.toml

A unicycle with a speed you choose in the scenario file ([system] speed = ...): x = (px, py, theta),
u = turn rate. Any JaxControlAffineSystem works; its parameters are the [system] table's other keys.
"""

import math

import jax.numpy as jnp

import svmpc


def make_system(speed: float = 1.0, max_turn_rate: float = 1.5) -> svmpc.JaxControlAffineSystem:
    if not speed > 0 or not max_turn_rate > 0:
        raise ValueError(f"speed and max_turn_rate must be > 0, got {speed}, {max_turn_rate}")
    return svmpc.JaxControlAffineSystem(
        name="my-robot",
        state_axes=(svmpc.StateAxis("px", -5, 5), svmpc.StateAxis("py", -5, 5),
                    svmpc.StateAxis("theta", -math.pi, math.pi, periodic=True)),
        control_names=("turn_rate",), control_lower=(-max_turn_rate,), control_upper=(max_turn_rate,),
        drift=lambda x: jnp.stack([speed * jnp.cos(x[2]), speed * jnp.sin(x[2]), 0.0 * x[2]]),
        control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]),
        heading_axis=2,
        parameters={"speed": speed, "max_turn_rate": max_turn_rate},
    )
