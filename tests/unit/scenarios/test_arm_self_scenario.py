"""``[collision] self``: off by default (the scenario and its safety hash as before), on in the safety hash,
validated in one line (exit status 2 from the CLI)."""

from __future__ import annotations

import pytest

from svmpc.config.toml_fields import read_toml
from svmpc.errors import ConfigError
from svmpc.scenarios.arm_scenario import load_arm_scenario, parse_arm_scenario

from cli_runner import svmpc_in_process
from shipped_files import REPO_ROOT

TABLE = REPO_ROOT / "examples" / "arms" / "panda_table.toml"
SELF = REPO_ROOT / "examples" / "arms" / "panda_self.toml"


def _table(**collision):
    data = read_toml(TABLE)
    data["collision"].update(collision)
    return data


def test_off_by_default_leaves_the_scenario_as_it_was():
    plain = load_arm_scenario(TABLE)
    assert not plain.self_collision and plain.srdf_disabled is None
    assert "self" not in plain.to_dict()["collision"]
    assert parse_arm_scenario(_table(self=False)).safety_hash() == plain.safety_hash()


def test_on_enters_the_safety_hash_with_the_srdf_pairs(tmp_path):
    plain = parse_arm_scenario(_table())
    on = parse_arm_scenario(_table(self=True))
    assert on.self_collision and on.srdf_disabled and ("panda_link0", "panda_link1") in on.srdf_disabled
    described = on.to_dict()["collision"]["self"]
    assert described["source"] == "srdf" and ["panda_link0", "panda_link1"] in described["disabled"]
    assert on.safety_hash() != plain.safety_hash()
    srdf = tmp_path / "mine.srdf"
    srdf.write_text('<robot name="panda"><disable_collisions link1="panda_link0" link2="panda_link1"/></robot>')
    mine = parse_arm_scenario(_table(self=True, srdf=str(srdf)))
    assert mine.srdf_disabled == (("panda_link0", "panda_link1"),)
    assert mine.safety_hash() != on.safety_hash()


def test_a_urdf_without_srdf_falls_back_to_adjacency(tmp_path):
    from svmpc.scenarios.arm_self_collision import parse_self_collision, self_collision_description

    robot = {"urdf": str(tmp_path / "arm.urdf")}  # a robot by path: no SRDF unless [collision] srdf names one
    assert parse_self_collision({"self": True}, "s.collision", "default", robot) == (True, None)
    assert self_collision_description(None)["source"] == "adjacency"
    assert parse_self_collision({}, "s.collision", "default", robot) == (False, None)


@pytest.mark.parametrize("collision, message", [
    ({"self": "yes"}, "collision.self: expected true or false"),
    ({"self": 1}, "collision.self: expected true or false"),
    ({"srdf": "x.srdf"}, "collision.srdf: only used with self = true"),
    ({"self": True, "srdf": 3}, "collision.srdf: expected an SRDF file path"),
    ({"self": True, "srdf": "missing.srdf"}, "SRDF not found"),
    ({"self": True, "mode": "end-effector"}, "needs whole-arm spheres"),
    ({"self_collision": True}, "self_collision"),
])
def test_bad_fields_are_one_line_errors(collision, message):
    with pytest.raises(ConfigError, match=message):
        parse_arm_scenario(_table(**collision))


def test_bad_field_exits_2_from_the_cli(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SELF.read_text().replace("self = true ", 'self = "on"'))
    run = svmpc_in_process("study", "--scenario", bad, "--trials", "1", cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert "bad.toml.collision.self: expected true or false" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
