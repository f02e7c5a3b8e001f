"""SV-MPC for a constant-speed unicycle among a rotated box, a triangle and a disc.

Run: python examples/unicycle3d.py  (41x41x36 grid: about a minute on 2 cores;
the unicycle cannot stop, so its value converges slowly, over ~250 s of simulated time).
The same scenario as a file: svmpc study --scenario examples/unicycle3d.toml
"""

import math
import sys

import jax.numpy as jnp

import svmpc

# 1. The system: x = (px, py, theta), u = turn rate, constant speed 1 m/s, in jax.numpy.
system = svmpc.JaxControlAffineSystem(
    name="my-unicycle",
    state_axes=(svmpc.StateAxis("px", -5, 5), svmpc.StateAxis("py", -5, 5),
                svmpc.StateAxis("theta", -math.pi, math.pi, periodic=True)),
    control_names=("turn_rate",), control_lower=(-1.5,), control_upper=(1.5,),
    drift=lambda x: jnp.stack([jnp.cos(x[2]), jnp.sin(x[2]), 0.0 * x[2]]),
    control_matrix=lambda x: jnp.array([[0.0], [0.0], [1.0]]),
    heading_axis=2,
)
# 2. The failure set: leave the arena or enter an obstacle.
failure = svmpc.PlanarFailureGeometry((0, 1), svmpc.Arena(-5, 5, -5, 5), (
    svmpc.Box(center=(0.0, 0.0), half_extents=(1.0, 0.4), angle=math.radians(30)),
    svmpc.ConvexPolygon(vertices=((2.0, 1.5), (3.2, 1.8), (2.6, 3.0))),
    svmpc.Disc(center=(-2.5, -2.0), radius=0.8),
))
# 3. The task and the grid of the value function.
scenario = svmpc.Scenario(
    "unicycle-example", system, failure, svmpc.TaskConfig(goal=(4.0, 0.0), duration=8.0, time_step=0.01),
    svmpc.ValueGridConfig(shape=(41, 41, 36), padding=0.5, accuracy="low", tolerance=1e-3, max_time=400.0,
                          check_interval=0.5),
)
# 4. Everything downstream: the converged safety value, then SV-MPC and the baseline from one safe state.
value = svmpc.compute_value(scenario)
results = svmpc.compare_methods(scenario, value, seed=0, horizon=20)  # one safe start, both methods
out = sys.argv[1] if len(sys.argv) > 1 else "runs/example_unicycle3d.png"
svmpc.single_rollout_figure(scenario, value, results, "unicycle3d: SV-MPC vs baseline", out)
print(f"wrote {out}")
