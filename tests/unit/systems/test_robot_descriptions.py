"""Robot descriptions shipped offline: names, paths, and one-line errors for bad URDFs."""

import os

import pytest

from svmpc.errors import ConfigError
from svmpc.systems.robot_descriptions import (
    available_robots,
    load_collision_model,
    load_urdf_model,
    resolve_urdf,
    robot_description,
)

ARM_JOINTS = {"iiwa": 7, "panda": 7, "ur3": 6, "ur5": 6, "ur10": 6, "xarm7": 7, "kinova": 6, "z1": 6}


def test_every_listed_robot_loads_offline_with_its_collision_geometry():
    assert {"iiwa", "panda", "ur5", "ur10", "xarm7", "kinova", "z1"} <= set(available_robots())
    for name in available_robots():
        description = robot_description(name)
        assert description.name == name and os.path.isfile(description.urdf_path)
        model = load_urdf_model(description)
        assert model.nv - len(description.tool_joints) == ARM_JOINTS[name]
        for joint in description.tool_joints:
            assert model.existJointName(joint)
        geometry = load_collision_model(description, model)
        assert geometry.ngeoms > 0
        if description.srdf_path is not None:
            assert os.path.isfile(description.srdf_path)


def test_iiwa_is_the_urdf_the_paper_study_loads():
    pybullet_data = pytest.importorskip("pybullet_data")
    from svmpc.scenarios.shipped import load_shipped

    pybullet_iiwa = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")
    assert robot_description("iiwa").urdf_path == pybullet_iiwa == load_shipped("kuka-paper").robot.urdf_path
    assert "example-robot-data 5.0.0" in robot_description("panda").source


def test_resolve_urdf_takes_names_and_paths(tmp_path):
    assert resolve_urdf("ur5") == robot_description("ur5")
    path = tmp_path / "arm.urdf"
    path.write_text(
        '<robot name="arm"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    description = resolve_urdf(str(path))
    assert description.name == "arm" and description.package_dirs[0] == str(tmp_path)
    assert load_urdf_model(description).nq == 1


def test_unknown_name_lists_the_known_robots():
    with pytest.raises(ConfigError) as info:
        robot_description("pandaa")
    assert "panda" in str(info.value) and "ur5" in str(info.value)
    with pytest.raises(ConfigError, match="known robots"):
        resolve_urdf("pandaa")


@pytest.mark.parametrize("text", [None, "<robot name='x'><link name='a'/><joint", "not xml at all", ""])
def test_missing_or_unparsable_urdf_is_one_line(tmp_path, capfd, text):
    path = tmp_path / "broken.urdf"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_urdf_model(resolve_urdf(str(path)))
    assert "\n" not in str(info.value) and "broken.urdf" in str(info.value)
    assert capfd.readouterr().err == ""  # the URDF parser's own console output is swallowed


def test_missing_mesh_is_one_line(tmp_path):
    path = tmp_path / "mesh.urdf"
    path.write_text('<robot name="x"><link name="a"><collision><geometry><mesh filename="package://nope/m.stl"/>'
                    "</geometry></collision></link></robot>")
    description = resolve_urdf(str(path))
    with pytest.raises(ConfigError, match="collision geometry") as info:
        load_collision_model(description, load_urdf_model(description))
    assert "\n" not in str(info.value)
