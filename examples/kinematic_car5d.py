"""The 5-D car's safety value (steering angle as a state), sharded over two devices, against one device.

Run: python examples/kinematic_car5d.py  (20x20x16x6x5 grid: well under a minute a solve on 2 cores).
The same from the command line: svmpc value --scenario examples/kinematic_car5d.toml --devices 2
"""

from pathlib import Path

from svmpc.safety.grid_sharding import request_host_devices

request_host_devices(2)  # before JAX starts: two CPU devices where there is no GPU (docs/scale.md)

import numpy as np  # noqa: E402

import svmpc  # noqa: E402

scenario = svmpc.load_scenario(Path(__file__).with_name("kinematic_car5d.toml"))
one = svmpc.compute_value(scenario, devices=1)
two = svmpc.compute_value(scenario, devices=2)
print(f"{scenario.system.name}: grid {list(scenario.value_grid.shape)}, "
      f"safe fraction {np.mean(one.values >= 0):.1%}, max |V_2 - V_1| = {np.max(np.abs(two.values - one.values)):.1e}")
print("value at rest, heading east, wheels straight, at (-4, -4):", round(one.value([-4.0, -4.0, 0.0, 0.0, 0.0]), 3))
