"""The arm study among people: its methods, the movers' judge (spheres and meshes) and the table."""

from __future__ import annotations

import pytest

from shipped_files import REPO_ROOT
from svmpc.errors import ConfigError
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.studies.arm_movers import MOVER_METHODS
from svmpc.studies.arm_study import format_table, run_study


def test_study_among_people_runs_every_method_and_judges_the_movers() -> None:
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    result = run_study(scenario, trials=1, steps=25, referee="mesh", log=lambda line: None)
    assert tuple(result.trials) == MOVER_METHODS
    for trials in result.trials.values():
        (trial,) = trials
        assert trial.mover_min_distance is not None and trial.mesh_mover_min_distance is not None
        assert trial.mover_collided is False and trial.mesh_mover_collided is False  # the person is still far
        assert trial.mover_min_distance > 0.5
    assert "min W(x0; 0) = +" in result.value_notes["movers"] and "every start is certified" in result.value_notes["movers"]
    table = format_table(result)
    assert "People (moving obstacles)" in table and "| ssm | 0 | 0 |" in table
    with pytest.raises(ConfigError, match="braking value only"):
        run_study(scenario, trials=1, steps=2, value="none", referee="none", log=lambda line: None)


def test_study_among_people_on_mujoco_moves_the_person_and_gives_mujocos_verdict() -> None:
    pytest.importorskip("mujoco")
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    result = run_study(scenario, trials=1, steps=25, referee="mesh", plant="mujoco", log=lambda line: None)
    ours = run_study(scenario, trials=1, steps=25, referee="mesh", log=lambda line: None)
    for method, trials in result.trials.items():
        (trial,), (other,) = trials, ours.trials[method]
        assert trial.contact_mover_collided is False and trial.contact_mover_rest_contact is False
        assert trial.contact_mover_moving_min_distance == pytest.approx(0.05)  # the person is beyond the gap
        assert other.contact_mover_collided is None  # svmpc's plant has no MuJoCo verdict
        # free of contact the plants agree, and the judge saw the same person at the same substeps
        assert trial.mover_min_distance == pytest.approx(other.mover_min_distance, abs=1e-6)
        assert trial.ee_path[-1] == pytest.approx(other.ee_path[-1], abs=1e-6)
    assert "MuJoCo contacts while moving" in format_table(result)


def test_band_starts_outside_the_person_certificate_are_counted() -> None:
    """Band starts are drawn on V_b, which does not see the person: the study says how many start outside
    the certified set against their trial's person (71 of the 300 band starts of panda_people)."""
    import numpy as np

    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_movers import initial_mover_margins
    from svmpc.studies.arm_trial import initial_states

    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    band = initial_states(scenario, robot, braking, 12, "band")
    margins = initial_mover_margins(scenario, braking, band)
    assert margins.shape == (12,) and np.any(margins < 0.0)  # trials 6, 9, 10 and 11 start inside a person's reach
    uniform = initial_mover_margins(scenario, braking, initial_states(scenario, robot, braking, 12))
    assert np.all(uniform >= 0.0)
