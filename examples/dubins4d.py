"""SV-MPC for the 4-D Dubins car among a rotated wall, a pentagon, a disc and a no-go strip.

Run: python examples/dubins4d.py  (coarse 31x31x24x11 grid: a few minutes on 2 cores).
The same scenario as a file: svmpc study --scenario examples/dubins4d.toml
"""

import math
import sys

import jax.numpy as jnp

import svmpc

# 1. x = (px, py, theta, v), u = (turn rate, acceleration); the speed saturates in [0, 2] m/s.
system = svmpc.JaxControlAffineSystem(
    name="my-dubins-car",
    state_axes=(svmpc.StateAxis("px", -5, 5), svmpc.StateAxis("py", -5, 5),
                svmpc.StateAxis("theta", -math.pi, math.pi, periodic=True), svmpc.StateAxis("v", 0.0, 2.0)),
    control_names=("turn_rate", "acceleration"), control_lower=(-2.5, -3.0), control_upper=(2.5, 3.0),
    drift=lambda x: jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), 0.0 * x[3], 0.0 * x[3]]),
    control_matrix=lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
    saturated_axes=(svmpc.SaturatedAxis(state_index=3, control_index=1, lower=0.0, upper=2.0),),
    heading_axis=2, velocity_axes=(3,),
)
failure = svmpc.PlanarFailureGeometry((0, 1), svmpc.Arena(-5, 5, -5, 5), (
    svmpc.Box(center=(0.5, 1.0), half_extents=(1.5, 0.25), angle=math.radians(-20)),
    svmpc.ConvexPolygon(vertices=((2.0, -1.5), (3.0, -2.0), (3.3, -3.0), (2.4, -3.6), (1.6, -2.8))),
    svmpc.Disc(center=(-2.5, -1.5), radius=0.9),
    svmpc.HalfPlane(normal=(0.0, 1.0), offset=4.2),  # failure where y > 4.2
))
scenario = svmpc.Scenario(
    "dubins-example", system, failure,
    svmpc.TaskConfig(goal=(4.0, 0.0), duration=6.0, time_step=0.01, heading_weight=1.0),  # turn towards the goal
    svmpc.ValueGridConfig(shape=(31, 31, 24, 11), padding=0.5, accuracy="low", tolerance=1e-3, max_time=12.0,
                          check_interval=0.1),
    svmpc.MpcConfig(value_margin=0.2),
)
value = svmpc.compute_value(scenario)
results = svmpc.compare_methods(scenario, value, seed=0, horizon=20)  # one safe start, both methods
out = sys.argv[1] if len(sys.argv) > 1 else "runs/example_dubins4d.png"
svmpc.single_rollout_figure(scenario, value, results, "dubins4d: SV-MPC vs baseline", out)
print(f"wrote {out}")
