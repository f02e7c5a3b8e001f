"""The arm study with ``[collision] self = true``: the plant counts self-collisions (spheres and meshes), the
table and results.json have their own columns, the record check keeps them honest; without it nothing
changes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.studies.arm_study import SELF_FIELDS, format_table, run_study, write_outputs
from svmpc.studies.arm_trial_batch import ArmTrialCheck

from shipped_files import REPO_ROOT

SELF = REPO_ROOT / "examples" / "arms" / "panda_self.toml"


@pytest.fixture(scope="module")
def study():
    """The baseline alone, 0.6 s of the self scenario's first trial: it folds into itself by then."""
    scenario = load_arm_scenario(SELF)
    return scenario, run_study(scenario, trials=1, steps=60, value="none", log=lambda _: None)


def test_the_baseline_collides_with_itself_and_the_table_says_so(study, tmp_path: Path):
    scenario, result = study
    trial = result.trials["baseline"][0]
    assert trial.self_collided and trial.self_min_distance < 0.0 and not trial.success
    assert trial.mesh_self_collided is not None and trial.mesh_self_min_distance is not None
    summary = result.summaries["baseline"]
    assert summary.self_collisions == 1 and summary.mesh_self_collisions == int(trial.mesh_self_collided)
    table = format_table(result)
    header = table.splitlines()[0]
    assert "self-collisions (spheres)" in header and "mesh self-collisions" in header
    assert header.count("|") == table.splitlines()[1].count("|") == table.splitlines()[2].count("|")
    write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summaries"]["baseline"]["self_collisions"] == 1
    assert data["trials"]["baseline"][0]["self_collided"] is True
    assert data["scenario"]["collision"]["self"]["source"] == "srdf"


def test_the_record_check_holds_the_self_fields(study):
    scenario, result = study
    from svmpc.scenarios.arm_setup import build_arm

    robot = build_arm(scenario)
    trial = result.trials["baseline"][0]
    job = ("baseline", 0, result.initial_states[0])
    check = ArmTrialCheck(robot, 60, False, True, scenario.task.time_step, self_collision=True)
    check(job, trial)
    with pytest.raises(ValueError, match="self-collision fields"):
        ArmTrialCheck(robot, 60, False, True, scenario.task.time_step, self_collision=False)(job, trial)
    with pytest.raises(ValueError, match="self-collision verdict disagrees"):
        check(job, replace(trial, self_collided=not trial.self_collided))
    with pytest.raises(ValueError, match="mesh self-collision verdict disagrees"):
        check(job, replace(trial, mesh_self_collided=not trial.mesh_self_collided))


def test_without_self_collision_the_outputs_have_no_self_fields(tmp_path: Path):
    scenario = replace(load_arm_scenario(SELF), self_collision=False, srdf_disabled=None)
    result = run_study(scenario, trials=1, steps=3, value="none", log=lambda _: None)
    trial = result.trials["baseline"][0]
    assert all(getattr(trial, name, None) is None for name in SELF_FIELDS if hasattr(trial, name))
    assert "self" not in format_table(result).splitlines()[0]
    write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    for fields in (data["summaries"]["baseline"], data["trials"]["baseline"][0]):
        assert not set(fields) & set(SELF_FIELDS)
    assert np.isfinite(trial.min_distance)


def test_braking_on_the_plant_counts_self_collisions():
    """svmpc verify's braking rollouts: a start whose braking path folds the arm into itself fails."""
    from svmpc.safety.braking_value import BrakingValueFunction
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_braking_check import brake_on_plant

    scenario = load_arm_scenario(SELF)
    robot = build_arm(scenario)
    value = BrakingValueFunction.from_scenario(scenario, robot)
    # clear of itself now (nearest pair 8 cm) but folding fast: braking stops with a self pair 7 cm deep
    x = np.concatenate([[0.0, -0.3, 0.0, -2.356, 0.0, 1.571, 0.785], [0.0, 0.8, 0.0, -2.0, 0.0, -1.0, 0.0]])
    assert value.collision.self_collision.min_distance(x[: robot.nq]) > 0.05 and value.value(x) < 0.0
    outcome = brake_on_plant(scenario, robot, value, x)
    assert outcome.collided and outcome.min_clearance < -0.02 and not outcome.limits_violated
    start = np.concatenate([np.array(scenario.initial_states.posture), np.zeros(robot.nq)])  # at rest, clear
    assert not brake_on_plant(scenario, robot, value, start).failed
