"""The arm study on MuJoCo's plant (--plant mujoco): outputs, the record's fingerprint and check, the CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

from cli_runner import svmpc_in_process  # noqa: E402
from shipped_files import REPO_ROOT  # noqa: E402
from svmpc.scenarios.arm_scenario import load_arm_scenario  # noqa: E402
from svmpc.scenarios.arm_setup import build_arm  # noqa: E402
from svmpc.studies.arm_study import format_table, run_study, write_outputs
from svmpc.studies.arm_trial_batch import ArmStudyWorkload, ArmTrialCheck  # noqa: E402

PANDA = REPO_ROOT / "examples" / "arms" / "panda_table.toml"


def test_two_trial_study_on_mujoco_records_the_plant_and_its_contacts(tmp_path: Path) -> None:
    scenario = load_arm_scenario(PANDA)
    result = run_study(scenario, trials=2, steps=8, plant="mujoco", log=lambda _: None)
    ours = run_study(scenario, trials=2, steps=8, log=lambda _: None)
    assert result.plant == "mujoco" and result.plant_description.startswith("MuJoCo ")
    for method, trials in result.trials.items():
        for trial, other in zip(trials, ours.trials[method]):
            assert trial.contact_collided is False and 0.0 < trial.contact_min_distance <= 0.05
            assert other.contact_min_distance is None and other.contact_collided is None
            # free of contact the two plants integrate the same equations
            assert trial.ee_path[-1] == pytest.approx(other.ee_path[-1], abs=1e-6)
            assert (trial.success, trial.collided, trial.mesh_collided) == (other.success, other.collided,
                                                                             other.mesh_collided)
    assert result.summaries["baseline"].contact_collisions == 0
    write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["plant"]["name"] == "mujoco" and "MuJoCo" in data["plant"]["description"]
    assert data["trials"]["baseline"][0]["contact_collided"] is False
    table = format_table(result)
    assert "MuJoCo contact collisions" in table and "Plant: MuJoCo" in table
    assert "MuJoCo contact" not in format_table(ours)
    robot = build_arm(scenario)
    recorded = result.trials["baseline"][0]
    job = ("baseline", 0, result.initial_states[0])
    ArmTrialCheck(robot, 8, False, True, contacts=True)(job, recorded)
    with pytest.raises(ValueError, match="MuJoCo contact fields"):
        ArmTrialCheck(robot, 8, False, True)(job, recorded)
    with pytest.raises(ValueError, match="contact verdict disagrees"):
        ArmTrialCheck(robot, 8, False, True, contacts=True)(job, replace(recorded, contact_collided=True))


def test_the_plant_is_in_the_records_fingerprint() -> None:
    scenario = load_arm_scenario(PANDA)
    from svmpc.control.arm_controllers import arm_settings

    ours = ArmStudyWorkload(scenario, "braking", arm_settings(scenario), None, False)
    theirs = replace(ours, plant="mujoco")
    assert "plant" not in ours.fingerprint_description(3)  # records written before the choice still resume
    described = theirs.fingerprint_description(3)
    assert described["plant"] == "mujoco" and described["mujoco"]
    assert {k: v for k, v in described.items() if k not in ("plant", "mujoco")} == ours.fingerprint_description(3)


def test_cli_plant_option(tmp_path: Path) -> None:
    bad = svmpc_in_process("study", "--scenario", PANDA, "--plant", "bogus", "--out", tmp_path / "x", cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip() == "svmpc: error: --plant must be one of svmpc, mujoco, got 'bogus'"
    run = svmpc_in_process("study", "--scenario", PANDA, "--trials", "1", "--steps", "2", "--value", "none",
                           "--plant", "mujoco", "--out", tmp_path / "run", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "MuJoCo contact collisions" in (tmp_path / "run" / "table.md").read_text()


def test_cli_run_plain_rollout_on_mujoco(tmp_path: Path) -> None:
    run = svmpc_in_process("run", "--scenario", PANDA, "--steps", "2", "--value", "none", "--plant", "mujoco",
                           "--out", tmp_path / "run", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "MuJoCo contacts: none" in run.stdout
    record = json.loads((tmp_path / "run" / "rollout.json").read_text())
    assert record["plant"]["name"] == "mujoco" and record["methods"]["baseline"]["contact_collided"] is False
    tasked = svmpc_in_process("run", "--scenario", PANDA, "--plant", "mujoco", "--goal", "table",
                              "--out", tmp_path / "task", cwd=tmp_path)
    assert tasked.returncode == 2 and "plain rollout" in tasked.stderr and "Traceback" not in tasked.stderr
