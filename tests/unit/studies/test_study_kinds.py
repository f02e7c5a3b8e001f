"""One study engine, two kinds: ``svmpc.run_study`` runs a planar file and an arm file, and each kind's
report has the same three parts (results.json's content, table.md's, ``write``)."""

from __future__ import annotations

import json

import pytest

import svmpc
from shipped_files import REPO_ROOT
from svmpc.errors import ConfigError
from svmpc.safety.value_artifact import save_value_function
from svmpc.studies.arm_study import ArmStudyConfig
from svmpc.studies.scenario_study import StudyConfig


def _written(report, out):
    paths = report.write(out)
    assert [p.name for p in paths] == ["results.json", "table.md"]
    assert json.loads(paths[0].read_text()) == json.loads(json.dumps(report.results))
    assert paths[1].read_text() == report.table
    return report.results


def test_a_planar_scenario(tmp_path, coarse_dubins_scenario, coarse_dubins_value):
    path = save_value_function(coarse_dubins_value, tmp_path / "v.npz")
    report = svmpc.run_study(coarse_dubins_scenario, path, StudyConfig(trials=2, horizons=(10,), workers=1),
                             log=lambda _: None)
    results = _written(report, tmp_path / "out")
    assert [row["method"] for row in results["table"]] == ["SV-MPC (10)", "Baseline (10)"]
    assert {o.method for o in report.outcomes} == {"svmpc-10", "baseline-10"}


def test_an_arm_scenario(tmp_path):
    scenario = svmpc.load_scenario(REPO_ROOT / "examples" / "arms" / "panda_table.toml")
    report = svmpc.run_study(scenario, config=ArmStudyConfig(trials=1, steps=15, referee="none"), log=lambda _: None)
    results = _written(report, tmp_path / "out")
    assert list(results["summaries"]) == ["baseline", "sv-mpc-braking"]
    assert len(results["trials"]["sv-mpc-braking"]) == 1 and "| sv-mpc-braking |" in report.table


def test_a_config_of_the_other_kind_is_refused(coarse_dubins_scenario):
    arm = svmpc.load_scenario(REPO_ROOT / "examples" / "arms" / "panda_table.toml")
    with pytest.raises(TypeError, match="ArmStudyConfig"):
        svmpc.run_study(arm, config=StudyConfig())
    with pytest.raises(TypeError, match="StudyConfig"):
        svmpc.run_study(coarse_dubins_scenario, "v.npz", ArmStudyConfig())
    with pytest.raises(TypeError, match="path of a saved value"):
        svmpc.run_study(coarse_dubins_scenario, object(), StudyConfig())


@pytest.mark.parametrize("fields, message", [({"starts": "corner"}, "starts"), ({"referee": "x"}, "referee"),
                                             ({"plant": "x"}, "plant"), ({"value": "none", "baseline": False}, "none"),
                                             ({"trials": 0}, "trials"), ({"workers": 0}, "workers")])
def test_an_arm_config_is_checked(fields, message):
    with pytest.raises(ConfigError, match=message):
        ArmStudyConfig(**fields)
