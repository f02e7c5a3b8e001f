"""Generic scenarios: the TOML format, the safety hash, the memory check, the grid value and its artifact."""

from __future__ import annotations

import copy
import json
import time
import tomllib
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest

import svmpc.config.limits as limits
import svmpc.safety.scenario_value as scenario_value
from svmpc.control.scenario_controller import controller_for_scenario
from svmpc.config.limits import estimated_solve_bytes
from svmpc.config.scenario_tables import ValueGridConfig
from svmpc.errors import ArtifactError, ConfigError
from svmpc.geometry import Box, ConvexPolygon, Disc
from svmpc.safety.scenario_value import (
    cached_value_path,
    check_grid_fits,
    compute_value,
    load_value,
    resolve_value,
    scenario_grid_spec,
)
from svmpc.safety.value_artifact import save_value_function
from svmpc.scenarios import load_scenario, parse_scenario
from svmpc.systems.builtin_systems import builtin_system
from shipped_files import REPO_ROOT

EXAMPLE = REPO_ROOT / "examples" / "unicycle3d.toml"
COARSE = [21, 21, 16]
GiB = 2**30


def _example_table() -> dict:
    with open(EXAMPLE, "rb") as handle:
        return tomllib.load(handle)


def _variant(edit=None, coarse=True) -> dict:
    data = copy.deepcopy(_example_table())
    if coarse:
        data["value_grid"].update(shape=list(COARSE), max_time=2.0)
    if edit is not None:
        edit(data)
    return data


@pytest.fixture(scope="module")
def coarse_scenario():
    return parse_scenario(_variant())


@pytest.fixture(scope="module")
def coarse_value(coarse_scenario):
    return compute_value(coarse_scenario, progress=False, allow_unconverged=True)


# ------------------------------------------------------------------ the file format
def test_load_example_scenario():
    scenario = load_scenario(EXAMPLE)
    table = _example_table()  # the example may be tuned: compare with the file, not with fixed numbers
    assert scenario.name == table["name"]
    assert scenario.system.name == "unicycle3d"
    parameters = {k: float(v) for k, v in table["system"].items() if k != "kind"}
    assert scenario.system.parameters == {"speed": 1.0, "max_turn_rate": 1.5, **parameters}
    assert scenario.system_table == {"kind": "unicycle3d", **scenario.system.parameters}
    kinds = {"box": Box, "polygon": ConvexPolygon, "disc": Disc}
    assert [type(o) for o in scenario.failure.obstacles] == [kinds[o["kind"]] for o in table["obstacles"]]
    assert scenario.arena is not None and scenario.arena.x_max == table["arena"]["x_max"]
    assert scenario.task.goal == tuple(table["task"]["goal"])
    assert scenario.task.steps == round(table["task"]["duration"] / table["task"]["time_step"])
    assert scenario.value_grid.shape == tuple(table["value_grid"]["shape"])
    assert scenario.mpc.value_margin == table.get("mpc", {}).get("value_margin", 0.1)
    assert scenario.landmark_positions() == {m["name"]: tuple(m["position"]) for m in table.get("landmarks", [])}
    assert scenario.source == str(EXAMPLE)
    json.dumps(scenario.to_dict())  # JSON-compatible
    lower, upper = scenario.grid_bounds()
    pad, arena = scenario.value_grid.padding, table["arena"]
    np.testing.assert_allclose(lower[:2], [arena["x_min"] - pad, arena["y_min"] - pad])
    np.testing.assert_allclose(upper[:2], [arena["x_max"] + pad, arena["y_max"] + pad])
    spec = scenario_grid_spec(scenario)
    assert spec.periodic == (False, False, True) and spec.axis_names == ("px", "py", "theta")


def test_load_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(bad)


def test_toml_errors_name_the_file(tmp_path):
    path = tmp_path / "mine.toml"
    text = EXAMPLE.read_text().replace("radius = 0.8", "radius = -0.8")
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"mine\.toml\.obstacles\[2\]\.radius"):
        load_scenario(path)


REJECTED = {
    "unknown-top-level-key": (lambda d: d.update(colour="red"), "colour"),
    "unknown-system-kind": (lambda d: d["system"].update(kind="hovercraft"), "hovercraft"),
    "missing-system-kind": (lambda d: d["system"].pop("kind"), "system.kind"),
    "unknown-system-parameter": (lambda d: d["system"].update(wheels=3), "wheels"),
    "negative-system-parameter": (lambda d: d["system"].update(speed=-1.0), "speed"),
    "system-not-a-table": (lambda d: d.update(system="unicycle3d"), "system"),
    "grid-shape-too-short": (lambda d: d["value_grid"].update(shape=[21, 21]), "value_grid.shape"),
    "grid-shape-too-long": (lambda d: d["value_grid"].update(shape=[21, 21, 16, 9]), "value_grid.shape"),
    "grid-shape-not-integers": (lambda d: d["value_grid"].update(shape=[21, 21.5, 16]), "value_grid.shape"),
    "grid-shape-too-few-nodes": (lambda d: d["value_grid"].update(shape=[21, 21, 3]), "value_grid.shape"),
    "grid-unknown-key": (lambda d: d["value_grid"].update(nodes=3), "value_grid"),
    "goal-outside-arena": (lambda d: d["task"].update(goal=[6.0, 0.0]), "task.goal"),
    "goal-on-the-wall": (lambda d: d["task"].update(goal=[5.0, 0.0]), "task.goal"),
    "obstacle-negative-radius": (lambda d: d["obstacles"][2].update(radius=-0.5), "obstacles[2].radius"),
    "obstacle-zero-radius": (lambda d: d["obstacles"][2].update(radius=0.0), "obstacles[2].radius"),
    "obstacle-unknown-kind": (lambda d: d["obstacles"][0].update(kind="blob"), "obstacles[0].kind"),
    "obstacle-unknown-field": (lambda d: d["obstacles"][2].update(height=2.0), "obstacles[2]"),
    "obstacle-box-negative-extent": (lambda d: d["obstacles"][0].update(half_extents=[1.0, -0.4]),
                                     "obstacles[0].half_extents"),
    "obstacle-polygon-not-convex": (lambda d: d["obstacles"][1].update(vertices=[[0, 0], [2, 0], [1, 0.2], [1, 2]]),
                                    "obstacles[1].vertices"),
    "obstacles-not-an-array": (lambda d: d.update(obstacles={"kind": "disc"}), "obstacles"),
    "missing-task": (lambda d: d.pop("task"), "[task]"),
    "missing-value-grid": (lambda d: d.pop("value_grid"), "[value_grid]"),
    "task-duration-not-whole-steps": (lambda d: d["task"].update(duration=1.005, time_step=0.01), "task"),
    "arena-unknown-key": (lambda d: d["arena"].update(z_min=0.0), "arena"),
    "mpc-unknown-key": (lambda d: d["mpc"].update(horizon=5), "mpc"),
    "landmark-outside": (lambda d: d["landmarks"][0].update(position=[9.0, 0.0]), "landmarks[0].position"),
    "no-failure-set": (lambda d: (d.pop("arena"), d.pop("obstacles")), "arena"),
    "empty-name": (lambda d: d.update(name=""), "name"),
    "name-with-a-nul": (lambda d: d.update(name="a\u0000b"), "name: control characters"),
    # found by a bad-input sweep: an arena bound of -1e308 overflowed float32 and the value was saved
    "number-beyond-1e9": (lambda d: d["arena"].update(x_min=-1e308), "arena.x_min"),
    "system-parameter-beyond-1e9": (lambda d: d["system"].update(speed=1e300), "system.speed"),
    "grid-checks-beyond-the-cap": (lambda d: d["value_grid"].update(check_interval=1e-9), "check_interval"),
}


@pytest.mark.parametrize("case", sorted(REJECTED))
def test_parse_scenario_rejects(case):
    edit, field = REJECTED[case]
    with pytest.raises(ConfigError) as info:
        parse_scenario(_variant(edit))
    message = str(info.value)
    assert "\n" not in message
    assert field in message, message


@pytest.mark.parametrize("edit", [lambda d: d["system"].update(kind="hovercraft"),
                                  lambda d: d["system"].update(speed=-1.0)], ids=["kind", "parameter"])
def test_system_errors_carry_the_field_location(edit):
    with pytest.raises(ConfigError, match=r"scenario\.system\."):
        parse_scenario(_variant(edit))


def test_other_systems_parse_with_their_grid_shapes():
    for kind, shape in (("dubins4d", [11, 11, 8, 5]), ("double_integrator2d", [11, 11, 5, 5]),
                        ("kinematic_bicycle4d", [11, 11, 8, 5])):
        data = _variant(lambda d: (d.update(system={"kind": kind}), d["value_grid"].update(shape=shape)))
        scenario = parse_scenario(data)
        assert scenario.system.name == kind and scenario.value_grid.shape == tuple(shape)


# ------------------------------------------------------------------ the safety hash
def test_safety_hash_covers_what_the_value_depends_on(coarse_scenario):
    base = coarse_scenario.safety_hash()
    assert parse_scenario(_variant()).safety_hash() == base  # stable

    def changed(edit):
        return parse_scenario(_variant(edit)).safety_hash() != base

    assert changed(lambda d: d["obstacles"][2].update(radius=0.9))
    assert changed(lambda d: d["obstacles"][0].update(center=[0.0, 0.1]))
    assert changed(lambda d: d["obstacles"].pop(1))
    assert changed(lambda d: d["arena"].update(x_max=4.5))
    assert changed(lambda d: d["value_grid"].update(shape=[21, 21, 18]))
    assert changed(lambda d: d["value_grid"].update(shape=[23, 21, 16]))
    assert changed(lambda d: d["value_grid"].update(padding=0.6))
    assert changed(lambda d: d["system"].update(speed=1.2))
    assert changed(lambda d: d["system"].update(max_turn_rate=1.0))
    assert not changed(lambda d: d["task"].update(goal=[-3.0, 2.0]))
    assert not changed(lambda d: d["task"].update(duration=5.0))
    assert not changed(lambda d: d["mpc"].update(value_margin=0.3, path_margin=0.05, max_sqp_iterations=7))
    assert not changed(lambda d: d.pop("mpc"))
    assert not changed(lambda d: d.pop("landmarks"))
    assert not changed(lambda d: d.update(name="renamed"))
    assert coarse_scenario.with_goal((1.0, 4.0)).safety_hash() == base


# ------------------------------------------------------------------ memory check
def test_estimated_solve_bytes_is_linear_in_the_node_count():
    one = estimated_solve_bytes((21, 21, 16))
    assert one > 0
    assert estimated_solve_bytes((42, 21, 16)) == 2 * one
    assert estimated_solve_bytes((21, 21, 64)) == 4 * one
    assert estimated_solve_bytes((16, 21, 21)) == one  # only the node count and the number of axes matter
    per_node_3d = estimated_solve_bytes((100, 100, 100)) / 1e6
    per_node_4d = estimated_solve_bytes((100, 100, 100, 1)) / 1e6
    assert per_node_4d > per_node_3d  # one more axis costs more per node
    for n in (10, 20, 40, 80):
        assert estimated_solve_bytes((n, 50, 50, 30)) == n * estimated_solve_bytes((1, 50, 50, 30))


def test_check_grid_fits_refuses_a_huge_grid_and_accepts_a_small_one():
    with pytest.raises(ConfigError) as info:
        check_grid_fits((2000,) * 4, available=64 * GiB)
    message = str(info.value)
    assert "\n" not in message and "[2000, 2000, 2000, 2000]" in message and "fewer nodes" in message
    check_grid_fits(tuple(COARSE), available=1 * GiB)
    limit = estimated_solve_bytes((50, 50, 50, 30))
    with pytest.raises(ConfigError):
        check_grid_fits((50, 50, 50, 30), available=int(limit / 0.8) - 1)
    check_grid_fits((50, 50, 50, 30), available=int(limit / 0.8) + 1)


def test_check_grid_fits_without_a_memory_reading_does_not_refuse(monkeypatch):
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: None)
    check_grid_fits((2000,) * 4)  # documented: no reading, no refusal


def test_compute_value_refuses_a_huge_grid_before_allocating(monkeypatch):
    scenario = parse_scenario(_variant(lambda d: (d.update(system={"kind": "dubins4d"}),
                                                  d["value_grid"].update(shape=[120] * 4))))  # under the parser's node cap

    def no_allocation(*args, **kwargs):
        raise AssertionError("the grid was built before the memory check")

    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 16 * GiB)
    monkeypatch.setattr(scenario_value, "scenario_grid_spec", no_allocation)
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ConfigError, match="use fewer nodes"):
            compute_value(scenario, progress=False, allow_unconverged=True)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - start < 1.0
    assert peak < 16 * 2**20


def test_check_grid_fits_message_counts_nodes_without_overflow():
    with pytest.raises(ConfigError, match="100,000,000,000,000,000,000 nodes"):
        check_grid_fits((100000,) * 4, available=16 * GiB)


# ------------------------------------------------------------------ the value, its artifact and the cache
def test_compute_value_on_a_coarse_grid(coarse_scenario, coarse_value):
    vf = coarse_value
    assert vf.values.shape == tuple(COARSE)
    assert vf.spec == scenario_grid_spec(coarse_scenario)
    assert vf.metadata["safety_hash"] == coarse_scenario.safety_hash()
    report = vf.metadata["convergence"]
    assert report["converged"] is False and report["simulated_time"] == pytest.approx(2.0)
    assert 0.0 < report["safe_fraction"] < 1.0
    # V <= l at every node (postprocessor min(V, l)); V < 0 in the obstacles and outside the walls
    margin = coarse_scenario.failure.margin_grid(vf.spec.node_states())
    assert np.all(vf.values <= margin + 1e-5)
    assert vf.value(np.array([-2.5, -2.0, 0.3])) < 0.0  # inside the disc
    assert vf.value(np.array([0.0, 0.0, 0.0])) < 0.0  # inside the box
    json.dumps(vf.metadata)


def test_save_and_reload_value(tmp_path, coarse_scenario, coarse_value):
    path = save_value_function(coarse_value, tmp_path / "unicycle.npz")
    assert path.exists()
    with pytest.raises(ArtifactError, match="did not converge"):
        load_value(path, coarse_scenario)
    vf = load_value(path, coarse_scenario, require_converged=False)
    np.testing.assert_array_equal(vf.values, coarse_value.values.astype(np.float32))
    assert vf.spec == coarse_value.spec
    assert vf.metadata["safety_hash"] == coarse_scenario.safety_hash()
    assert vf.system is coarse_scenario.system
    state = np.array([3.1, -1.2, 0.4])
    assert vf.value_and_gradient(state)[0] == pytest.approx(coarse_value.value(state), abs=1e-6)
    # a goal, an MPC setting, the name may change: the same value serves
    other_goal = parse_scenario(_variant(lambda d: (d["task"].update(goal=[-3.0, 3.0]), d.update(name="x"))))
    assert load_value(path, other_goal, require_converged=False).values.shape == tuple(COARSE)


@pytest.mark.parametrize("edit", [
    lambda d: d["obstacles"][2].update(radius=0.9),
    lambda d: d["obstacles"].append({"kind": "disc", "center": [3.0, -3.0], "radius": 0.5}),
    lambda d: d["system"].update(speed=1.5),
    lambda d: d["value_grid"].update(padding=0.75),
], ids=["obstacle-radius", "obstacle-added", "system-parameter", "grid-padding"])
def test_load_value_refuses_another_scenario(tmp_path, coarse_value, edit):
    path = save_value_function(coarse_value, tmp_path / "unicycle.npz")
    with pytest.raises(ArtifactError, match="another scenario"):
        load_value(path, parse_scenario(_variant(edit)), require_converged=False)


def test_load_value_refuses_missing_and_corrupt_files(tmp_path, coarse_scenario):
    with pytest.raises(ArtifactError, match="not found"):
        load_value(tmp_path / "none.npz", coarse_scenario)
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file")
    with pytest.raises(ArtifactError):
        load_value(corrupt, coarse_scenario)


def test_obstacle_covering_the_whole_arena_is_a_config_error():
    scenario = parse_scenario(_variant(lambda d: d["obstacles"].append(
        {"kind": "disc", "center": [0.0, 0.0], "radius": 20.0})))
    start = time.perf_counter()
    with pytest.raises(ConfigError, match="covers the whole grid"):
        compute_value(scenario, progress=False, allow_unconverged=True)
    assert time.perf_counter() - start < 5.0  # refused before the solve


def test_cached_value_path_and_resolve_value(tmp_path):
    # a tolerance so loose that the first convergence check passes: a "converged" value in one chunk
    scenario = parse_scenario(_variant(lambda d: d["value_grid"].update(shape=[11, 11, 8], tolerance=1e3)))
    path = cached_value_path(scenario, tmp_path)
    assert path.parent == tmp_path
    assert path.name == f"unicycle3d-{scenario.safety_hash()[:16]}.npz"
    other = parse_scenario(_variant(lambda d: (d["value_grid"].update(shape=[11, 11, 8], tolerance=1e3),
                                               d["obstacles"].pop(0))))
    assert cached_value_path(other, tmp_path) != path
    assert cached_value_path(scenario.with_goal((0.0, 4.0)), tmp_path) == path
    lines: list[str] = []
    vf, used = resolve_value(scenario, cache_dir=tmp_path, progress=False, log=lines.append)
    assert used == path and path.exists() and "computing" in lines[0]
    again, used_again = resolve_value(scenario, cache_dir=tmp_path, progress=False, log=lines.append)
    assert used_again == path and "reusing cache" in lines[-1]
    np.testing.assert_array_equal(again.values, vf.values)
    explicit, explicit_path = resolve_value(scenario, value_path=path, progress=False, log=lines.append)
    assert explicit_path == path and explicit.values.shape == (11, 11, 8)
    with pytest.raises(ArtifactError):
        resolve_value(other, value_path=path, progress=False, log=lines.append)


def test_scenario_in_code_checks_its_grid_and_goal(coarse_scenario):
    with pytest.raises(ConfigError, match="value_grid.shape has 4 entries"):
        replace(coarse_scenario, value_grid=ValueGridConfig((11, 11, 8, 5), 0.5, "low", 1e-3, 1.0, 0.1))
    with pytest.raises(ConfigError, match="has 4 state axes"):
        replace(coarse_scenario, system=builtin_system("dubins4d"))
    with pytest.raises(ConfigError, match="outside the arena"):
        coarse_scenario.with_goal((7.0, 0.0))


def test_safety_hash_covers_user_failure_functions_and_combined_parts(coarse_scenario):
    """A user l(x) is fingerprinted (constants included) and a combined failure hashes every part."""
    import jax.numpy as jnp

    from svmpc.geometry import CombinedFailure, FunctionFailure, PlanarFailureGeometry

    def function(centre):
        point = jnp.asarray(np.array(centre))
        return FunctionFailure(lambda x: jnp.hypot(x[0] - point[0], x[1] - point[1]) - 0.5, 3, "pond")

    planar = coarse_scenario.planar_geometry
    moved = PlanarFailureGeometry(planar.position_axes, planar.arena,
                                  planar.obstacles[:-1] + (Disc((-1.0, -1.0), 0.5),))
    hashes = {
        replace(coarse_scenario, failure=failure).safety_hash()
        for failure in (function((1.0, 1.0)), function((2.0, 1.0)),
                        CombinedFailure((planar, function((1.0, 1.0)))),
                        CombinedFailure((moved, function((1.0, 1.0)))))
    }
    assert len(hashes) == 4
    again = replace(coarse_scenario, failure=CombinedFailure((planar, function((1.0, 1.0)))))
    assert again.safety_hash() in hashes


def test_mpc_line_search_reaches_the_controller():

    assert parse_scenario(_variant()).mpc.line_search == "merit"  # the default, as MpcSettings'
    scenario = parse_scenario(_variant(lambda d: d.setdefault("mpc", {}).update(line_search="filter")))
    assert scenario.mpc.line_search == "filter"
    vf = compute_value(parse_scenario(_variant(lambda d: d["value_grid"].update(shape=[9, 9, 8]))),
                       progress=False, allow_unconverged=True)
    assert controller_for_scenario(scenario, vf).settings.line_search == "filter"
    with pytest.raises(ConfigError, match="line_search"):
        parse_scenario(_variant(lambda d: d.setdefault("mpc", {}).update(line_search="armijo")))


def test_a_solve_of_too_many_cfl_steps_is_refused_before_its_first_step(tmp_path):
    """max_speed = 1e-12 made the speed axes' cells 3e-13 wide: ~1e14 CFL steps in one uninterruptible XLA
    loop (the sweep's process ignored SIGTERM). It is refused before the first step, in one line."""
    text = (REPO_ROOT / "examples" / "double_integrator2d.toml").read_text()
    text = text.replace("max_speed = 1.5", "max_speed = 1e-12").replace("shape = [31, 31, 13, 13]",
                                                                          "shape = [11, 11, 7, 7]")
    path = tmp_path / "slow.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"CFL step is .* steps, more than 1,000,000") as info:
        compute_value(load_scenario(path), progress=False, allow_unconverged=True)
    assert "\n" not in str(info.value)
