"""Shipped scenarios: the paper's car is an ordinary planar file, reached by name from every verb."""

from pathlib import Path

import pytest

from svmpc.errors import ConfigError
from svmpc.scenarios import load_scenario
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.shipped import load_shipped, shipped_names, shipped_path


def test_the_paper_car_loads_with_the_papers_settings():
    scenario = load_shipped("dubins")
    assert scenario.system.name == "dubins4d"
    assert scenario.value_grid.shape == (50, 50, 50, 30)
    assert scenario.task.duration == 2.0 and scenario.task.time_step == 0.01 and scenario.task.steps == 200
    assert len(scenario.planar_geometry.obstacles) == 5
    assert scenario.study.trials == 100 and scenario.study.horizons == (10, 20, 40)
    assert scenario.study.reference_horizon == 20


def test_every_study_horizon_is_myopic():
    """Every plan is shorter than the braking distance: the regime where V_s matters."""
    scenario = load_shipped("dubins")
    p = scenario.system.parameters
    braking = (p["max_speed"] ** 2 - p["min_speed"] ** 2) / (2.0 * p["max_acceleration"])
    for horizon in scenario.study.horizons:
        assert p["max_speed"] * horizon * scenario.task.time_step < braking


def test_safety_hash_ignores_goal_and_study_but_not_obstacles(tmp_path):
    scenario = load_shipped("dubins")
    assert scenario.with_goal((1.0, 1.0)).safety_hash() == scenario.safety_hash()
    text = shipped_path("dubins").read_text()
    assert load_scenario(_write(tmp_path, text.replace("trials = 100", "trials = 3"))).safety_hash() == \
        scenario.safety_hash()
    other = load_scenario(_write(tmp_path, text.replace("radius = 1.0", "radius = 1.1")))
    assert other.safety_hash() != scenario.safety_hash()


def _write(folder: Path, text: str) -> Path:
    path = folder / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("old", "new", "message"), [
    ("trials = 100", "trials = 0", "must be >= 1"),
    ("trials = 100", "trials = 1000000", "at most"),
    ("horizons = [10, 20, 40]", "horizons = [10, 10]", "distinct integers"),
    ("horizons = [10, 20, 40]", "horizons = [1]", "distinct integers"),
    ("horizons = [10, 20, 40]", 'horizons = "10,20"', "distinct integers"),
    ("reference_horizon = 20", "reference_horizon = 30", "one of the horizons"),
    ("reference_horizon = 20", "reference_horizn = 20", "unknown field"),
])
def test_a_bad_study_table_is_one_line(tmp_path, old, new, message):
    text = shipped_path("dubins").read_text()
    assert old in text
    with pytest.raises(ConfigError, match=message):
        load_scenario(_write(tmp_path, text.replace(old, new, 1)))


def test_unknown_shipped_name_names_the_choices():
    with pytest.raises(ConfigError, match="choose one of dubins"):
        shipped_path("dubbins")
    assert "dubins" in shipped_names()


def test_the_removed_vehicle_format_is_refused_in_one_line(tmp_path, svmpc_main):
    old = tmp_path / "old.toml"
    old.write_text('name = "old"\n[vehicle]\nmax_speed = 3.0\n')
    status, _, err = svmpc_main(["study", "--scenario", str(old)], tmp_path)
    assert status == 2 and "[vehicle] format is gone" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("verb", ["value", "verify", "run", "study", "compare", "stress", "sweep"])
def test_every_verb_takes_the_shipped_name(tmp_path, svmpc_main, verb):
    status, out, err = svmpc_main([verb, "dubins", "--help"], tmp_path)
    assert status == 0, err
    assert "--scenario" in out


def test_a_name_and_a_file_together_are_refused(tmp_path, svmpc_main):
    status, _, err = svmpc_main(["study", "dubins", "--scenario", str(shipped_path("dubins"))], tmp_path)
    assert status == 2 and "not both" in err


def test_shipped_kuka_paper_file_holds_the_papers_iiwa_scenario():
    """kuka_paper.toml is the paper's iiwa case study (Figure 2) as the paper set it: its key values, pinned."""
    import math

    from svmpc.control.arm_problem import ArmRowScaling, acceleration_row_scale
    from svmpc.geometry.solid_shapes import Cylinder
    from svmpc.scenarios.arm_setup import build_arm

    kuka = load_shipped("kuka-paper")
    assert kuka.name == "kuka-paper" and kuka.robot_name == "iiwa"
    assert kuka.robot.joints == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 7))
    assert kuka.robot.locked == {"lbr_iiwa_joint_7": 0.0} and kuka.robot.end_effector == "lbr_iiwa_link_7"
    assert kuka.robot.tool_offset == (0.0, 0.0, 0.0)
    # the failure set: the end-effector point in one vertical cylinder, centre (0.52, 0), radius 0.15, z in [0, 1]
    assert kuka.sphere_mode == "end-effector" and kuka.spheres == ()
    assert kuka.obstacles == (Cylinder.vertical((0.52, 0.0), 0.15, 0.0, 1.0),)
    # KUKA LBR iiwa 14 R820 data sheet, A1..A6
    assert kuka.robot.torque == (320.0, 320.0, 176.0, 176.0, 110.0, 40.0)
    range_deg, speed_deg = (170, 120, 170, 120, 170, 120), (85, 85, 100, 75, 130, 135)
    assert kuka.robot.position_upper == tuple(math.radians(d) for d in range_deg)
    assert kuka.robot.position_lower == tuple(-math.radians(d) for d in range_deg)
    assert kuka.robot.velocity == tuple(math.radians(d) for d in speed_deg)
    assert kuka.acceleration_lower == (-3.0, -3.0, -4.0, -4.0, -6.0, -6.0)
    assert kuka.acceleration_upper == (3.0, 3.0, 4.0, 4.0, 6.0, 6.0)
    assert kuka.braking_fraction == 1.0  # the learned and extended records were verified at the full box
    task = kuka.task
    assert task.goal == (0.42, 0.52, 0.55) and task.duration == 1.0 and task.time_step == 0.01
    assert task.planning_horizon == 15 and task.plant_substeps == 10
    # the paper's 15 initial states, seed 0: A1 in [-1.0, -0.8] at [0.9, 1.3] rad/s, drawn as centre +- half width
    init = kuka.initial_states
    assert init.count == 15 and init.seed == 0 and init.blocked_path
    assert init.posture == ((-1.0 + -0.8) / 2, 0.6, 0.0, -1.2, 0.0, 0.8)
    assert init.posture_jitter == ((-0.8 - -1.0) / 2,) + (0.1,) * 5
    assert init.velocity == ((0.9 + 1.3) / 2,) + (0.0,) * 5
    assert init.velocity_jitter == ((1.3 - 0.9) / 2,) + (0.2,) * 5
    # [mpc] acceleration_row_scale: the rows the paper's runs used (the iiwa's figures of ArmRowScaling)
    assert kuka.acceleration_row_scale is not None and len(kuka.acceleration_row_scale) == 6
    assert acceleration_row_scale(kuka, build_arm(kuka)) == tuple(ArmRowScaling().acceleration)
    assert kuka.place_positions() == {"shelf": (0.42, 0.52, 0.55), "tray": (0.42, -0.52, 0.55),
                                      "bin": (0.8, 0.05, 0.3), "home": (0.0, 0.3, 0.9)}


def test_shipped_kuka_is_the_papers_arm_checked_whole():
    """kuka.toml: the paper file's arm, cylinder, box and starts, with whole-arm spheres and the default
    braking share; its safety differs from kuka_paper.toml's only in the collision model and the share."""
    from svmpc.scenarios.arm_scenario import DEFAULT_BRAKING_FRACTION

    whole, paper = load_shipped("kuka"), load_shipped("kuka-paper")
    assert whole.name == "kuka" and whole.sphere_mode == "default" and whole.max_spheres == 32  # fitted to the meshes
    assert whole.braking_fraction == DEFAULT_BRAKING_FRACTION < 1.0
    assert whole.robot.urdf_path == paper.robot.urdf_path and whole.robot.joints == paper.robot.joints
    assert whole.robot.locked == paper.robot.locked and whole.robot.torque == paper.robot.torque
    for field in ("position_lower", "position_upper", "velocity"):
        assert getattr(whole.robot, field) == pytest.approx(getattr(paper.robot, field), abs=1e-5)
    assert whole.obstacles == paper.obstacles
    assert (whole.acceleration_lower, whole.acceleration_upper) == (paper.acceleration_lower,
                                                                    paper.acceleration_upper)
    assert whole.task.goal == paper.task.goal and whole.task.planning_horizon == paper.task.planning_horizon
    assert whole.place_positions() == paper.place_positions()
    assert whole.safety_hash() != paper.safety_hash()  # a value made for one is refused by the other


def test_every_shipped_arm_file_but_the_papers_own_checks_the_whole_arm():
    """Issue 31 item 4: the end-effector-only setting is the paper's, and only kuka_paper.toml uses it."""
    from svmpc.scenarios.shipped import shipped_kind

    from shipped_files import REPO_ROOT, arm_file

    names = [name for name in shipped_names() if shipped_kind(name) == "arm"]
    names += [path.stem for path in sorted((REPO_ROOT / "examples" / "arms").glob("*.toml"))]
    point_only = [name for name in names if load_arm_scenario(arm_file(name)).sphere_mode == "end-effector"]
    assert point_only == ["kuka-paper"]


@pytest.mark.parametrize("verb", ["value", "verify", "run", "study", "compare", "stress", "sweep"])
def test_every_verb_takes_kuka_as_the_shipped_arm_file(tmp_path, svmpc_main, verb):
    status, out, err = svmpc_main([verb, "kuka", "--help"], tmp_path)
    assert status == 0, err
    assert f"--scenario{shipped_path('kuka')}" in "".join(out.split())  # routed to kuka.toml


def test_svmpc_kuka_is_the_kuka_study(tmp_path, svmpc_main):
    status, out, err = svmpc_main(["kuka", "--help"], tmp_path)
    assert status == 0, err
    assert f"svmpcstudy--scenario{shipped_path('kuka')}" in "".join(out.split())


@pytest.mark.parametrize("verb", ["value", "verify", "run", "study", "compare", "stress", "sweep"])
def test_every_verb_takes_kuka_paper_as_the_papers_arm_file(tmp_path, svmpc_main, verb):
    status, out, err = svmpc_main([verb, "kuka-paper", "--help"], tmp_path)
    assert status == 0, err
    assert f"--scenario{shipped_path('kuka-paper')}" in "".join(out.split())  # routed to kuka_paper.toml
