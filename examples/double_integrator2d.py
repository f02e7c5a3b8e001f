"""SV-MPC for a point robot with acceleration control (p'' = a) among a box, a triangle and discs.

Run: python examples/double_integrator2d.py  (coarse 31x31x13x13 grid: a few minutes on 2 cores).
The same scenario as a file: svmpc study --scenario examples/double_integrator2d.toml
"""

import sys

import jax.numpy as jnp

import svmpc

# 1. x = (px, py, vx, vy), u = (ax, ay); each velocity saturates in [-1.5, 1.5] m/s.
vmax, amax = 1.5, 2.0
system = svmpc.JaxControlAffineSystem(
    name="my-point-robot",
    state_axes=(svmpc.StateAxis("px", -4, 4), svmpc.StateAxis("py", -4, 4),
                svmpc.StateAxis("vx", -vmax, vmax), svmpc.StateAxis("vy", -vmax, vmax)),
    control_names=("ax", "ay"), control_lower=(-amax, -amax), control_upper=(amax, amax),
    drift=lambda x: jnp.stack([x[2], x[3], 0.0 * x[2], 0.0 * x[3]]),
    control_matrix=lambda x: jnp.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
    saturated_axes=(svmpc.SaturatedAxis(2, 0, -vmax, vmax), svmpc.SaturatedAxis(3, 1, -vmax, vmax)),
    velocity_axes=(2, 3),
)
failure = svmpc.PlanarFailureGeometry((0, 1), svmpc.Arena(-4, 4, -4, 4), (
    svmpc.Box(center=(0.0, 0.0), half_extents=(0.6, 1.2)),
    svmpc.ConvexPolygon(vertices=((1.8, 1.2), (3.0, 1.5), (2.2, 2.6))),
    svmpc.Disc(center=(-2.2, 2.0), radius=0.6), svmpc.Disc(center=(2.0, -2.2), radius=0.7),
))
scenario = svmpc.Scenario(
    "point-robot-example", system, failure, svmpc.TaskConfig(goal=(3.2, 0.0), duration=6.0, time_step=0.01),
    svmpc.ValueGridConfig(shape=(31, 31, 13, 13), padding=0.5, accuracy="low", tolerance=1e-3, max_time=200.0,
                          check_interval=0.1),
    svmpc.MpcConfig(value_margin=0.2),
)
value = svmpc.compute_value(scenario)
results = svmpc.compare_methods(scenario, value, seed=0, horizon=20)  # one safe start, both methods
out = sys.argv[1] if len(sys.argv) > 1 else "runs/example_double_integrator2d.png"
svmpc.single_rollout_figure(scenario, value, results, "double_integrator2d: SV-MPC vs baseline", out)
print(f"wrote {out}")
