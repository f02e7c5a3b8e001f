"""The fused scheme sharded over several CPU devices equals the one-device solve, for every built-in system.

JAX reads XLA_FLAGS when it starts, so the sharded solves run in a child process started with
--xla_force_host_platform_device_count=4; the test process keeps its own single device.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from shipped_files import REPO_ROOT

# small grids whose leading axis 1, 2 and 4 devices divide
SHAPES = {
    "dubins4d": (8, 9, 8, 5),
    "unicycle3d": (8, 11, 8),
    "double_integrator2d": (8, 9, 5, 5),
    "kinematic_bicycle4d": (8, 9, 8, 5),
    "kinematic_car5d": (8, 7, 6, 4, 4),
}

CHILD = r"""
import dataclasses, json, sys
import numpy as np
from svmpc.safety.converged_solve import ConvergenceSettings, solve_converged_avoid
from svmpc.safety.grid_sharding import grid_sharding
from svmpc.safety.scenario_value import scenario_grid_spec
from svmpc.scenarios import load_scenario
from svmpc.systems.rate_disturbance import RateDisturbance

out = {}
accuracies = json.loads(sys.argv[2])
for name, shape in json.loads(sys.argv[1]).items():
    scenario = load_scenario(f"examples/{name}.toml")
    scenario = dataclasses.replace(scenario, value_grid=dataclasses.replace(scenario.value_grid, shape=tuple(shape)))
    spec = scenario_grid_spec(scenario)
    margin = np.asarray(scenario.failure.margin_grid(spec.node_states()), dtype=np.float32)
    disturbance = RateDisturbance((spec.ndim - 1,), (0.2,), spec.ndim) if name == "dubins4d" else None
    for accuracy in accuracies:
        settings = ConvergenceSettings(accuracy=accuracy, max_time=0.2)
        for devices in (1, 4):
            values, report = solve_converged_avoid(scenario.system, spec, margin, settings, progress=False,
                                                   disturbance=disturbance, sharding=grid_sharding(devices, shape))
            out[f"{name}/{accuracy}/{devices}"] = {"values": values.ravel().tolist(), "steps": report.solver_steps,
                                                   "residual": report.residual}
print(json.dumps(out))
"""


def _solve(shapes: dict, accuracies: tuple[str, ...]) -> dict:
    """Each system's solves on 1 and 4 forced CPU devices, in a child process: {name/accuracy/devices: run}."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu",
               PYTHONPATH=str(REPO_ROOT))
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps(shapes), json.dumps(accuracies)], cwd=REPO_ROOT,
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def solves():
    return _solve(SHAPES, ("low",))  # compiling dominates: ~10 jits, tens of seconds on 2 cores


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_sharded_value_equals_the_single_device_value(solves, name):
    _check_same_as_one_device(solves, name)


@pytest.mark.slow
def test_second_order_sharded_value_equals_the_single_device_value():
    """The disturbed Dubins car at "medium" (second order, TVD RK2): wider stencils, the same halo rule."""
    _check_same_as_one_device(_solve({"dubins4d": SHAPES["dubins4d"]}, ("medium",)), "dubins4d")


def _check_same_as_one_device(solves: dict, name: str) -> None:
    runs = {key: run for key, run in solves.items() if key.startswith(f"{name}/")}
    assert runs
    for key, run in runs.items():
        _, accuracy, devices = key.split("/")
        single = solves[f"{name}/{accuracy}/1"]
        values, reference = np.array(run["values"]), np.array(single["values"])
        assert run["steps"] == single["steps"], key  # the same CFL steps
        assert np.max(np.abs(values - reference)) <= 1e-5, key  # float32 round-off of another fusion
        clear = np.abs(reference) > 1e-5
        assert np.array_equal(values[clear] >= 0, reference[clear] >= 0), key  # the same safe set
        assert run["residual"] == pytest.approx(single["residual"], rel=1e-4, abs=1e-6), key


def test_one_device_takes_the_unsharded_path():
    from svmpc.safety.grid_sharding import grid_sharding

    assert grid_sharding(1, (8, 9)) is None


def test_too_many_devices_and_an_indivisible_axis_are_refused_in_one_line():
    from svmpc.errors import ConfigError
    from svmpc.safety.grid_sharding import check_devices_divide, grid_sharding

    with pytest.raises(ConfigError, match=r"do not divide .* give it 9 or 12 nodes") as info:
        check_devices_divide((10, 4), 3, "--devices", "px")
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="at least one node"):
        check_devices_divide((4, 4), 8, "--devices")
    import jax

    with pytest.raises(ConfigError, match="JAX sees .*xla_force_host_platform_device_count"):
        grid_sharding(2 * len(jax.devices()), (64, 4))


def test_the_memory_check_is_per_device_and_names_the_devices_a_grid_needs():
    from svmpc.config import limits
    from svmpc.errors import ConfigError

    shape = (64, 50, 50, 30, 10)
    one = limits.estimated_solve_bytes(shape)
    assert limits.estimated_solve_bytes(shape, 4) * 4 == one  # the leading axis split evenly
    gpu = int(one / 3 / limits.MEMORY_SHARE)  # a third of the grid fits one device: 4 (dividing 64) are needed
    with pytest.raises(ConfigError, match=r"per device on 2 devices .* it would need 4 devices") as info:
        limits.check_grid_fits(shape, available=gpu, devices=2, devices_per_pool=1, pool="of gpu memory")
    assert "\n" not in str(info.value)
    limits.check_grid_fits(shape, available=gpu, devices=4, devices_per_pool=1)
    # CPU devices of one host share its RAM: four of them need the whole grid's memory there
    with pytest.raises(ConfigError, match="for the 4 that share it"):
        limits.check_grid_fits(shape, available=gpu, devices=4)
    with pytest.raises(ConfigError, match="no device count that divides its leading axis fits it"):
        limits.check_grid_fits((7, 50, 50, 30, 10), available=gpu // 100, devices=1)


def test_the_learned_value_training_names_its_jax_device():
    import jax

    from svmpc.safety.learned.training import device_label

    assert device_label().startswith(jax.devices()[0].platform)
