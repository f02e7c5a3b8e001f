"""The arm study on a whole-arm scenario (Panda, 32 spheres, 4 obstacles): outputs, replay, workers."""

from __future__ import annotations

import json
from dataclasses import fields, replace
from pathlib import Path

import pytest

from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.plots.arm_study_replay import write_study_replay
from svmpc.plots.arm_figures import write_figures
from svmpc.studies.arm_study import format_table, run_study, write_outputs
from svmpc.studies.arm_trial import PlantError
from shipped_files import REPO_ROOT

ROOT = REPO_ROOT


def test_panda_study_smoke_writes_outputs_and_replays(tmp_path: Path) -> None:
    scenario = load_arm_scenario(ROOT / "examples" / "arms" / "panda_table.toml")
    result = run_study(scenario, trials=1, steps=4, record_replay=True)
    paths = write_outputs(result, tmp_path) + write_figures(result, tmp_path) + write_study_replay(result, tmp_path)
    assert all(p.exists() for p in paths) and len(paths) == 5
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data["summaries"]) == {"baseline", "sv-mpc-braking"}
    assert data["braking_torque_margin_min_Nm"] >= 0.0
    trial = result.trials["sv-mpc-braking"][0]
    assert len(trial.closest_distances) == 4 and len(trial.joint_path) == 5 and len(trial.plan_paths) == 4
    assert "collisions" in format_table(result) and "acceleration-box margin" in format_table(result)


def test_workers_and_friction_run(tmp_path: Path) -> None:
    scenario = load_arm_scenario(ROOT / "examples" / "arms" / "ur5_shelf.toml")
    serial = run_study(scenario, trials=2, steps=3, value="none", friction=PlantError(0.5, 0.2))
    pooled = run_study(scenario, trials=2, steps=3, value="none", friction=PlantError(0.5, 0.2), workers=2)
    assert [r.cost for r in serial.trials["baseline"]] == [r.cost for r in pooled.trials["baseline"]]
    for a, b in zip(serial.trials["baseline"], pooled.trials["baseline"]):  # every field, the paths included
        differ = [f.name for f in fields(a) if f.name not in ("solve_times", "mesh_min_distance")
                  and getattr(a, f.name) != getattr(b, f.name)]
        assert not differ, f"trial {a.trial}: {differ} differ between the serial and the pooled run"
        # the referee's coal distances: equal up to round-off (once seen to differ under a loaded run)
        assert a.mesh_min_distance == pytest.approx(b.mesh_min_distance, abs=1e-9)
    assert serial.trials["baseline"][0].friction_acceleration_bound > 0.0
    assert "Unmodelled plant friction" in format_table(serial)


def test_cli_arm_writes_every_output(tmp_path: Path) -> None:
    from cli_runner import svmpc_in_process

    run = svmpc_in_process("study", "--scenario", ROOT / "examples" / "arms" / "ur5_shelf.toml", "--trials", "1",
                           "--steps", "2", "--out", tmp_path, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    for name in ("results.json", "table.md", "ee_trajectories.png", "spheres.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_mesh_referee_columns_are_written_and_round_trip(tmp_path: Path) -> None:
    """A tiny study on the paper's iiwa (one point checked): the mesh referee's verdict in results.json and the
    table, the record's codec keeps it, a record without it is refused, and --referee none leaves it out."""
    import pytest

    from svmpc.errors import ConfigError
    from svmpc.execution.result_codec import decode_result, encode_result
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.scenarios.shipped import load_shipped
    from svmpc.studies.arm_trial_batch import ArmTrialCheck

    scenario = load_shipped("kuka-paper")
    result = run_study(scenario, trials=1, steps=5, value="none", log=lambda _: None)
    write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())
    trial, summary = data["trials"]["baseline"][0], data["summaries"]["baseline"]
    assert isinstance(trial["mesh_min_distance"], float) and trial["mesh_collided"] == (trial["mesh_min_distance"] < 0)
    assert summary["mesh_min_distance"] == trial["mesh_min_distance"] and summary["mesh_collisions"] in (0, 1)
    assert "mesh collisions" in (tmp_path / "table.md").read_text()
    recorded = result.trials["baseline"][0]
    assert decode_result(json.loads(json.dumps(encode_result(recorded), allow_nan=False))) == recorded
    robot = build_arm(scenario)
    job = ("baseline", 0, result.initial_states[0])
    ArmTrialCheck(robot, 5, False, True)(job, recorded)
    with pytest.raises(ValueError, match="mesh referee"):
        ArmTrialCheck(robot, 5, False, True)(job, replace(recorded, mesh_min_distance=None, mesh_collided=None))
    with pytest.raises(ValueError, match="mesh referee"):
        ArmTrialCheck(robot, 5, False, False)(job, recorded)
    with pytest.raises(ValueError, match="disagrees"):
        ArmTrialCheck(robot, 5, False, True)(job, replace(recorded, mesh_collided=not recorded.mesh_collided))
    plain = run_study(scenario, trials=1, steps=2, value="none", referee="none", log=lambda _: None)
    assert plain.trials["baseline"][0].mesh_min_distance is None and "mesh" not in format_table(plain)
    with pytest.raises(ConfigError, match="referee"):
        run_study(scenario, trials=1, steps=2, value="none", referee="spheres")


def test_an_inertia_error_plant_and_the_torque_observer_run_and_say_so(tmp_path: Path) -> None:
    """--plant-inertia scales the plant's links (seeded corners, the same for every method); the observer
    changes the torques the plant gets; both are in the plant's description and the record's fingerprint."""
    from svmpc.studies.arm_trial_batch import ArmStudyWorkload

    scenario = load_arm_scenario(ROOT / "examples" / "arms" / "ur5_shelf.toml")
    exact = run_study(scenario, trials=1, steps=3, value="none", referee="none", log=lambda _: None)
    heavy = run_study(scenario, trials=1, steps=3, value="none", referee="none", log=lambda _: None,
                      friction=PlantError(inertia=0.1))
    observed = run_study(scenario, trials=1, steps=3, value="none", referee="none", log=lambda _: None,
                         friction=PlantError(inertia=0.1), torque_observer=True)
    paths = [r.trials["baseline"][0].ee_path for r in (exact, heavy, observed)]
    assert paths[0] != paths[1] != paths[2]
    from svmpc.control.arm_controllers import arm_settings

    base = ArmStudyWorkload(scenario, "none", arm_settings(scenario), None, False)
    assert "torque_observer" not in base.fingerprint_description(1)
    assert replace(base, torque_observer=True).fingerprint_description(1)["torque_observer"] is True
    with pytest.raises(Exception, match="plant-inertia must be below"):
        PlantError(inertia=0.6)


def test_cli_refuses_a_model_error_the_box_cannot_absorb(tmp_path: Path) -> None:
    from cli_runner import svmpc_in_process

    text = (ROOT / "examples" / "arms" / "panda_table.toml").read_text() + "\n[model_error]\ninertia = 0.1\n"
    path = tmp_path / "panda_error.toml"
    path.write_text(text)
    run = svmpc_in_process("study", "--scenario", path, "--trials", "1", "--steps", "2", "--out", tmp_path / "o",
                           cwd=ROOT)
    assert run.returncode == 2 and "cannot be certified" in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_no_baseline_runs_sv_mpc_alone_with_the_same_trials(tmp_path: Path) -> None:
    from svmpc.control.arm_controllers import arm_settings
    from svmpc.errors import ConfigError
    from svmpc.studies.arm_trial_batch import ArmStudyWorkload

    scenario = load_arm_scenario(ROOT / "examples" / "arms" / "panda_table.toml")
    both = run_study(scenario, trials=1, steps=3, referee="none", log=lambda _: None)
    alone = run_study(scenario, trials=1, steps=3, referee="none", log=lambda _: None, baseline=False)
    assert set(alone.trials) == {"sv-mpc-braking"} and set(both.trials) == {"baseline", "sv-mpc-braking"}
    assert alone.trials["sv-mpc-braking"][0].ee_path == both.trials["sv-mpc-braking"][0].ee_path
    assert "| baseline |" not in format_table(alone)
    workload = ArmStudyWorkload(scenario, "braking", arm_settings(scenario), None, False)
    assert "baseline" not in workload.fingerprint_description(1)  # records written before the option resume
    assert replace(workload, baseline=False).fingerprint_description(1)["baseline"] is False
    with pytest.raises(ConfigError, match="baseline only"):
        run_study(scenario, trials=1, steps=2, value="none", baseline=False)


def test_band_starts_lie_in_the_braking_sets_boundary_band() -> None:
    import numpy as np

    from svmpc.control.arm_controllers import braking_value_function
    from svmpc.errors import ConfigError
    from svmpc.scenarios.arm_setup import build_arm
    from svmpc.studies.arm_trial import BAND_WIDTH, initial_states

    scenario = load_arm_scenario(ROOT / "svmpc" / "config" / "scenarios" / "kuka.toml")
    robot = build_arm(scenario)
    braking = braking_value_function(scenario, robot)
    uniform = initial_states(scenario, robot, braking, 4)
    band = initial_states(scenario, robot, braking, 4, "band")
    values = [braking.value(x) for x in band]
    assert all(0.0 <= v <= BAND_WIDTH for v in values), values
    assert np.all(np.abs(band[:, robot.nq:]) <= robot.v_max + 1e-12)
    assert np.array_equal(band[0, :robot.nq], uniform[0, :robot.nq])  # the same first posture, pushed
    assert np.array_equal(initial_states(scenario, robot, braking, 4), uniform)  # uniform draws unchanged
    with pytest.raises(ConfigError, match="starts must be one of"):
        initial_states(scenario, robot, braking, 1, "corner")


def test_cli_refuses_corner_starts_for_an_arm(tmp_path: Path) -> None:
    from cli_runner import svmpc_in_process

    run = svmpc_in_process("study", "--scenario", ROOT / "examples" / "arms" / "panda_table.toml", "--trials", "1",
                           "--starts", "corner", "--out", tmp_path / "o", cwd=ROOT)
    assert run.returncode == 2 and "--starts must be one of uniform, band" in run.stderr
    assert "Traceback" not in run.stderr
