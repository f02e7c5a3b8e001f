"""Hostile input files and parameters: one project error line each, checked before anything is computed.

Issue 18, cases 1 (binary / UTF-16 scenario), 2 (grid size), 3 (run length), 6 (task files) and
12 (an obstacle over the whole arena).
"""

import pytest

from svmpc.config import limits
from svmpc.config.limits import MAX_GRID_NODES, MAX_SIMULATION_STEPS, MAX_TASK_TEXT_CHARS
from svmpc.errors import ConfigError, SvmpcError
from svmpc.scenarios import load_scenario
from svmpc.tasks import TaskError, load_task_spec
from shipped_files import tiny_unicycle_text


def _scenario(tmp_path, duration="2.0", time_step="0.01", shape="[9, 9, 8]", extra=""):
    path = tmp_path / "s.toml"
    path.write_text(tiny_unicycle_text(**{"duration = 2.0": f"duration = {duration}",
                                          "time_step = 0.01": f"time_step = {time_step}",
                                          "shape = [9, 9, 8]": f"shape = {shape}"}) + extra)
    return path


def _one_line(info):
    message = str(info.value)
    assert "\n" not in message and message
    return message


def test_the_tiny_scenario_loads(tmp_path):
    assert load_scenario(_scenario(tmp_path)).value_grid.shape == (9, 9, 8)


# ---------------------------------------------------------------- case 1: bytes that are not UTF-8 text
@pytest.mark.parametrize("payload, fragment", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "NUL bytes"),
    (tiny_unicycle_text().encode("utf-16"), "UTF-16"),
    (b"name = \"caf\xe9\"\n", "not UTF-8"),
])
def test_binary_or_utf16_scenario_is_one_config_error(tmp_path, payload, fragment):
    path = tmp_path / "bad.toml"
    path.write_bytes(payload)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert fragment in _one_line(info)


def test_scenario_file_size_limit(tmp_path):
    path = _scenario(tmp_path, extra="#" * (limits.MAX_SCENARIO_FILE_BYTES + 1))
    with pytest.raises(ConfigError, match="bytes, more than"):
        load_scenario(path)


@pytest.mark.parametrize("text", ["x = " + "[" * 5000 + "]" * 5000, "x = " + "{a = " * 5000 + "1" + "}" * 5000,
                                  "\n".join(f"[{'.'.join(['a'] * 40)}]" for _ in range(1)),
                                  "x = " + "9" * 5000])
def test_deep_or_huge_toml_is_one_config_error(tmp_path, text):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    _one_line(info)


@pytest.mark.parametrize("argument", [None, 123, b"s.toml", ""])
def test_load_scenario_of_a_non_path_is_a_config_error(argument):
    with pytest.raises(ConfigError, match="expected a file path"):
        load_scenario(argument)


# ---------------------------------------------------------------- case 2: grid size
@pytest.mark.parametrize("shape", ["[1000, 1000, 1000]", f"[{2**63 - 1}, 4, 4]", "[100000, 100000, 4]"])
def test_huge_grid_is_refused_when_parsed(tmp_path, shape):
    with pytest.raises(ConfigError) as info:
        load_scenario(_scenario(tmp_path, shape=shape))
    assert "nodes" in _one_line(info) and f"{MAX_GRID_NODES:,}" in str(info.value)


def test_grid_memory_limit_names_estimate_and_available_memory():
    shape = (400, 400, 400)  # 64 M nodes: under the node cap, ~11 GiB to solve
    assert limits.grid_node_count(shape) <= MAX_GRID_NODES
    needed = limits.estimated_solve_bytes(shape)
    with pytest.raises(ConfigError) as info:
        limits.check_grid_fits(shape, available=int(needed / limits.MEMORY_SHARE) - 1)
    message = _one_line(info)
    assert "GiB to solve" in message and "GiB available" in message
    limits.check_grid_fits(shape, available=int(needed / limits.MEMORY_SHARE) + 1)


def test_available_memory_is_read_from_the_machine():
    available = limits.available_memory_bytes()
    assert available is None or available > 0


def test_the_value_checks_memory_before_solving(monkeypatch, coarse_dubins_scenario):
    from svmpc.safety import scenario_value

    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 2**20)  # 1 MiB free
    monkeypatch.setattr(scenario_value, "scenario_grid_spec", lambda s: pytest.fail("built the grid first"))
    with pytest.raises(ConfigError, match="GiB available"):
        scenario_value.compute_value(coarse_dubins_scenario, progress=False)


# ---------------------------------------------------------------- case 3: run length
@pytest.mark.parametrize("duration, time_step", [("2.0", "1e-300"), ("1e9", "0.01"), ("2000.0", "0.01")])
def test_runs_beyond_the_step_limit_are_refused(tmp_path, duration, time_step):
    with pytest.raises(ConfigError) as info:
        load_scenario(_scenario(tmp_path, duration=duration, time_step=time_step))
    assert f"{MAX_SIMULATION_STEPS:,}" in _one_line(info)


def test_run_at_the_step_limit_is_accepted(tmp_path):
    duration = MAX_SIMULATION_STEPS * 0.01
    assert load_scenario(_scenario(tmp_path, duration=repr(duration))).task.steps == MAX_SIMULATION_STEPS


# ---------------------------------------------------------------- case 6: task files
LANDMARKS = {"dock": (1.0, 1.0)}


@pytest.mark.parametrize("name, text", [
    ("digits.json", '{"goal": [' + "1" * 5000 + ", 0]}"),
    ("digits.toml", "goal = [" + "1" * 5000 + ", 0]"),
    ("deep.toml", "goal = " + "[" * 5000 + "]" * 5000),
    ("deep.json", '{"goal": ' + "[" * 5000 + "]" * 5000 + "}"),
    ("dotted.toml", ".".join(["a"] * 5000) + " = 1"),
    ("comments.toml", "# padding\n" * (MAX_TASK_TEXT_CHARS // 10 + 1) + 'goal = "dock"'),
])
def test_hostile_task_files_are_one_task_error(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(TaskError) as info:
        load_task_spec(path, LANDMARKS)
    assert len(str(info.value)) < 300
    _one_line(info)


def test_ten_megabyte_toml_task_is_refused_before_parsing(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("# c\n" * (10 * 2**20 // 4) + 'goal = "dock"\n')
    with pytest.raises(TaskError, match="bytes, more than"):
        load_task_spec(path, LANDMARKS)


@pytest.mark.parametrize("payload", ['{"goal": "dock"}'.encode("utf-16"), b"\xff\xd8\xff\xe0\x00\x10JFIF"])
def test_binary_task_file_is_one_task_error(tmp_path, payload):
    path = tmp_path / "t.json"
    path.write_bytes(payload)
    with pytest.raises(TaskError):
        load_task_spec(path, LANDMARKS)


def test_small_task_files_still_load(tmp_path):
    (tmp_path / "t.toml").write_text('goal = "dock"\n')
    (tmp_path / "t.json").write_text('{"goal": [0.5, 0.5]}')
    assert load_task_spec(tmp_path / "t.toml", LANDMARKS).goal.landmark == "dock"
    assert load_task_spec(tmp_path / "t.json", LANDMARKS).goal.position == (0.5, 0.5)


# ---------------------------------------------------------------- case 12: an obstacle over the whole arena
def test_obstacle_over_the_whole_arena_reports_the_empty_safe_set(tmp_path):
    from svmpc.safety.scenario_value import compute_value

    path = tmp_path / "s.toml"
    path.write_text(tiny_unicycle_text(**{"radius = 0.3": "radius = 10.0", "goal = [1.5, 0.0]": "goal = [1.5, 1.5]"}))
    scenario = load_scenario(path)  # parses: a valid (if useless) failure set
    with pytest.raises(ConfigError) as info:
        compute_value(scenario, progress=False)
    message = _one_line(info)
    assert "safe set is empty" in message and "safe fraction 0.0%" in message and "0 of" in message


def test_empty_value_superlevel_set_is_reported_after_the_solve():
    import numpy as np

    from svmpc.safety.scenario_value import check_safe_set

    check_safe_set("s", "V", np.array([-1.0, 0.0]))  # one safe node: accepted
    with pytest.raises(SvmpcError, match="safe fraction 0.0%"):
        check_safe_set("s", "V", np.array([-1.0, -0.5]))


def test_an_eroded_value_names_a_finer_grid():
    """V < 0 everywhere although l >= 0 somewhere: the message says the grid may be too coarse."""
    import numpy as np

    from svmpc.safety.scenario_value import check_safe_set

    with pytest.raises(SvmpcError) as info:
        check_safe_set("pendulum", "V", -np.ones((181, 121)), admissible=4_000)
    message = str(info.value)
    assert "\n" not in message and "too coarse" in message and "4,000 nodes" in message
    assert "shape = [361, 241]" in message
