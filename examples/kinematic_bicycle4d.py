"""SV-MPC for a kinematic bicycle (no turning on the spot) among a rotated box, a polygon and a disc.

Run: python examples/kinematic_bicycle4d.py  (coarse 31x31x24x11 grid: a few minutes on 2 cores).
The same scenario as a file: svmpc study --scenario examples/kinematic_bicycle4d.toml
"""

import math
import sys

import jax.numpy as jnp

import svmpc

# 1. x = (px, py, theta, v), u = (tan(steering angle), acceleration); theta' = v tan(delta) / L.
wheelbase, tan_max = 0.5, math.tan(0.6)
system = svmpc.JaxControlAffineSystem(
    name="my-bicycle",
    state_axes=(svmpc.StateAxis("px", -5, 5), svmpc.StateAxis("py", -5, 5),
                svmpc.StateAxis("theta", -math.pi, math.pi, periodic=True), svmpc.StateAxis("v", 0.0, 2.0)),
    control_names=("tan_steering", "acceleration"), control_lower=(-tan_max, -2.0), control_upper=(tan_max, 2.0),
    drift=lambda x: jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), 0.0 * x[3], 0.0 * x[3]]),
    control_matrix=lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [x[3] / wheelbase, 0.0], [0.0, 1.0]]),
    saturated_axes=(svmpc.SaturatedAxis(3, 1, 0.0, 2.0),), heading_axis=2, velocity_axes=(3,),
)
failure = svmpc.PlanarFailureGeometry((0, 1), svmpc.Arena(-5, 5, -5, 5), (
    svmpc.Box(center=(0.0, 0.5), half_extents=(0.8, 0.8), angle=math.radians(45)),
    svmpc.ConvexPolygon(vertices=((2.2, -1.0), (3.4, -1.4), (3.0, -2.6), (2.0, -2.2))),
    svmpc.Disc(center=(-2.5, 2.0), radius=0.8),
))
scenario = svmpc.Scenario(
    "bicycle-example", system, failure,
    svmpc.TaskConfig(goal=(4.0, 0.0), duration=6.0, time_step=0.01, heading_weight=1.0),  # turn towards the goal
    svmpc.ValueGridConfig(shape=(31, 31, 24, 11), padding=0.5, accuracy="low", tolerance=1e-3, max_time=60.0,
                          check_interval=0.1),
    svmpc.MpcConfig(value_margin=0.2),
)
value = svmpc.compute_value(scenario)
# Seed 1: seed 0 starts nearly at rest facing away from the goal, and a 0.2 s plan cannot turn a slow
# bicycle (its turn rate is v tan(delta) / L): both methods park there (a local minimum, not a safety issue).
results = svmpc.compare_methods(scenario, value, seed=1, horizon=20)  # one safe start, both methods
out = sys.argv[1] if len(sys.argv) > 1 else "runs/example_kinematic_bicycle4d.png"
svmpc.single_rollout_figure(scenario, value, results, "kinematic_bicycle4d: SV-MPC vs baseline", out)
print(f"wrote {out}")
