"""A user's Python system on the command line: ``[system] python = "FILE.py:FUNCTION"``."""

import pickle
import shutil
from pathlib import Path

import pytest

from svmpc.errors import ConfigError
from svmpc.scenarios import load_scenario
from svmpc.studies.scenario_study import ScenarioSource
from shipped_files import REPO_ROOT

EXAMPLES = REPO_ROOT / "examples"


@pytest.fixture()
def folder(tmp_path):
    shutil.copy(EXAMPLES / "my_robot.py", tmp_path / "my_robot.py")
    shutil.copy(EXAMPLES / "my_robot.toml", tmp_path / "my_robot.toml")
    return tmp_path


def _edit(folder: Path, old: str, new: str) -> Path:
    path = folder / "my_robot.toml"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_example_loads_with_its_parameters():
    scenario = load_scenario(EXAMPLES / "my_robot.toml")
    assert scenario.system.name == "my-robot" and scenario.system.parameters == {"speed": 1.0, "max_turn_rate": 1.5}
    assert scenario.system_table["python"] == "my_robot.py:make_system"
    assert load_scenario(EXAMPLES / "my_robot.toml").safety_hash() == scenario.safety_hash()


def test_its_parameters_reach_the_dynamics_and_the_safety_hash(folder):
    base = load_scenario(folder / "my_robot.toml")
    faster = load_scenario(_edit(folder, "speed = 1.0", "speed = 2.0"))
    assert faster.system.parameters["speed"] == 2.0 and faster.safety_hash() != base.safety_hash()


def test_a_worker_rebuilds_the_same_scenario(folder):
    scenario = load_scenario(folder / "my_robot.toml")
    rebuilt = pickle.loads(pickle.dumps(ScenarioSource(scenario))).scenario
    assert rebuilt.safety_hash() == scenario.safety_hash()


@pytest.mark.parametrize("old, new, message", [
    ('python = "my_robot.py:make_system"', 'python = "missing.py:make_system"', "Python file not found"),
    ('python = "my_robot.py:make_system"', 'python = "my_robot.py:make_robot"', "defines no 'make_robot'"),
    ('python = "my_robot.py:make_system"', 'python = "my_robot.py:math"', "is not callable"),
    ('python = "my_robot.py:make_system"', 'python = "my_robot.py"', 'expected "FILE.py:FUNCTION"'),
    ('python = "my_robot.py:make_system"', "python = 3", 'expected "FILE.py:FUNCTION"'),
    ('python = "my_robot.py:make_system"', 'python = "my_robot.py:make_system"\nkind = "unicycle3d"', "not both"),
    ("speed = 1.0", "speed = -1.0", "raised ValueError: speed and max_turn_rate must be > 0"),
    ("speed = 1.0", "sped = 1.0", "raised TypeError"),
])
def test_a_bad_factory_is_one_line(folder, old, new, message):
    with pytest.raises(ConfigError) as info:
        load_scenario(_edit(folder, old, new))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_factory_whose_file_raises_on_import_is_one_line(folder):
    (folder / "my_robot.py").write_text("raise RuntimeError('broken\\nfile')\n")
    with pytest.raises(ConfigError, match="importing my_robot.py raised RuntimeError: broken file"):
        load_scenario(folder / "my_robot.toml")


def test_a_factory_that_returns_something_else_is_one_line(folder):
    (folder / "my_robot.py").write_text("def make_system(**kwargs):\n    return 3\n")
    with pytest.raises(ConfigError, match="returned int, not a JaxControlAffineSystem"):
        load_scenario(folder / "my_robot.toml")


def test_the_cli_refuses_a_missing_factory_in_one_line(folder, svmpc_main):
    _edit(folder, 'python = "my_robot.py:make_system"', 'python = "nowhere.py:make_system"')
    status, _, err = svmpc_main(["study", "--scenario", "my_robot.toml"], folder)
    assert status == 2 and "Python file not found" in err and len(err.strip().splitlines()) == 1
