"""The 3-D HTML replay: every frame, every mesh, nothing loaded from the network, bad input refused."""

from __future__ import annotations

import os
import re

import numpy as np
import pinocchio as pin
import pytest

from svmpc.errors import ConfigError, StateError
from svmpc.plots.arm_replay import write_arm_replay
from svmpc.plots.meshcat_page import read_page_commands
from svmpc.plots.replay_obstacles import check_obstacles, obstacle_commands, rotation_taking
from svmpc.systems.robot_descriptions import resolve_urdf
from svmpc.systems.urdf_visuals import reduced_visual_model
from meshcat.path import Path as ScenePath

T = 12
IIWA_URDF = resolve_urdf("iiwa").urdf_path  # the paper's arm (the shipped scenario kuka)
OBSTACLES = [
    {"type": "sphere", "center": [0.3, 0.5, 0.8], "radius": 0.1},
    {"type": "box", "center": [-0.4, 0.3, 0.3], "half_extents": [0.1, 0.2, 0.05],
     "rotation": [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]},
    {"type": "capsule", "start": [-0.3, -0.5, 0.2], "end": [0.0, -0.5, 0.6], "radius": 0.05},
    {"type": "cylinder", "center": [0.52, 0.0, 0.5], "axis": [0.0, 0.0, 1.0], "radius": 0.15, "half_length": 0.5},
    {"type": "plane", "normal": [0.0, 0.0, 1.0], "offset": 0.0},
]
XML_NAMESPACES = {"http://www.w3.org/1999/xhtml"}  # identifiers inside three.js, never fetched


@pytest.fixture(scope="module")
def iiwa():
    return reduced_visual_model(IIWA_URDF, locked_joints={"lbr_iiwa_joint_7": 0.0})  # kuka.toml's arm


@pytest.fixture(scope="module")
def panda_urdf():
    import example_robot_data

    robots = example_robot_data.getModelPath("panda_description/urdf/panda.urdf")
    urdf = os.path.join(robots, "panda_description", "urdf", "panda.urdf")
    share = os.path.dirname(os.path.dirname(os.path.normpath(robots)))  # holds example-robot-data/
    return urdf, share


def iiwa_trial(model, steps=T):
    rng = np.random.default_rng(0)
    q = np.zeros((steps, model.nq))
    q[:, 0] = np.linspace(-1.0, 0.5, steps)
    q[:, 1:] = 0.3 * rng.standard_normal(model.nq - 1)
    centres = rng.uniform(-0.5, 0.5, (steps, 4, 3))
    radii = np.array([0.1, 0.05, 0.08, 0.0])
    plans = np.cumsum(rng.uniform(0.0, 0.01, (steps, 16, 3)), axis=1) + np.array([0.5, 0.0, 0.5])
    return q, (centres, radii), plans


def animation_clips(commands):
    [animation] = [c for c in commands if c["type"] == "set_animation"]
    return {entry["path"]: entry["clip"] for entry in animation["animations"]}


def track(clip, name):
    [found] = [t for t in clip["tracks"] if t["name"] == "." + name]
    return found


def discrete_value(keys, frame):
    """A boolean track's value at ``frame`` (three.js holds each key until the next one)."""
    return [key["value"] for key in keys if key["time"] <= frame][-1]


def test_every_frame_of_every_object(iiwa, tmp_path):
    model, visual = iiwa
    q, spheres, plans = iiwa_trial(model)
    plans[3] = np.nan  # a step without a plan (e.g. a fallback step)
    path = write_arm_replay(tmp_path / "replay.html", model, visual, q, 0.01, spheres, OBSTACLES, plans, "iiwa <test>")
    commands = read_page_commands(path)
    clips = animation_clips(commands)
    robot = [p for p in clips if p.startswith("/meshcat/robot/")]
    assert len(robot) == visual.ngeoms == 8
    data, geometry_data = model.createData(), visual.createData()
    pin.forwardKinematics(model, data, q[7])
    pin.updateGeometryPlacements(model, data, visual, geometry_data)
    for index, node in enumerate(sorted(robot, key=lambda p: int(p.rsplit("/", 1)[1].split("_")[0]))):
        clip = clips[node]
        assert clip["fps"] == pytest.approx(100.0)
        for name in ("position", "quaternion"):
            keys = track(clip, name)["keys"]
            assert [key["time"] for key in keys] == list(range(T))
        np.testing.assert_allclose(track(clip, "position")["keys"][7]["value"],
                                   geometry_data.oMg[index].translation, atol=1e-12)
        x, y, z, w = track(clip, "quaternion")["keys"][7]["value"]
        np.testing.assert_allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), geometry_data.oMg[index].rotation,
                                   atol=1e-9)
    spheres_nodes = sorted(p for p in clips if p.startswith("/meshcat/spheres/"))
    assert len(spheres_nodes) == 4
    for j, node in enumerate(spheres_nodes):
        keys = track(clips[node], "position")["keys"]
        assert len(keys) == T
        np.testing.assert_allclose([key["value"] for key in keys], spheres[0][:, j], atol=1e-12)
    plan_nodes = {int(p.rsplit("_", 1)[1]): clips[p] for p in clips if p.startswith("/meshcat/plans/")}
    assert sorted(plan_nodes) == [k for k in range(T) if k != 3]
    for step, clip in plan_nodes.items():  # each plan is shown during its own step only
        keys = track(clip, "visible")["keys"]
        assert [discrete_value(keys, frame) for frame in range(T)] == [frame == step for frame in range(T)]
    lines = {c["path"]: c for c in commands if c["type"] == "set_object" and c["path"].endswith("/line")}
    assert len(lines) == T - 1
    obstacle_parts = {c["path"].split("/")[3] for c in commands
                      if c["type"] == "set_object" and c["path"].startswith("/meshcat/obstacles/")}
    assert obstacle_parts == {f"{i}_{o['type']}" for i, o in enumerate(OBSTACLES)}
    assert "iiwa &lt;test&gt;" in path.read_text(encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html"]  # no temporary left behind


def test_one_frame_replays(iiwa, tmp_path):
    model, visual = iiwa
    q, (centres, radii), plans = iiwa_trial(model, steps=1)
    commands = read_page_commands(write_arm_replay(tmp_path / "one.html", model, visual, q, 0.01, (centres, radii),
                                                   [], plans))
    clips = animation_clips(commands)
    assert all(len(t["keys"]) == 1 for clip in clips.values() for t in clip["tracks"])


def test_nothing_is_loaded_from_the_network(iiwa, tmp_path):
    model, visual = iiwa
    q, spheres, plans = iiwa_trial(model)
    text = write_arm_replay(tmp_path / "r.html", model, visual, q, 0.01, spheres, OBSTACLES, plans).read_text("utf-8")
    assert set(re.findall(r"https?://[^\s\"'<>)\\]*", text)) <= XML_NAMESPACES
    assert not re.search(r"<(script|link|img|iframe|source)\b[^>]*\b(src|href)\s*=", text, re.I)
    assert "<script>" in text and len(text) > 800_000  # the viewer's JavaScript is inlined


def mesh_payloads(commands):
    """The bytes or text of every mesh file a page embeds, per scene path."""
    payloads = {}
    for command in commands:
        if command["type"] != "set_object":
            continue
        body = command["object"]
        if body["object"].get("type") == "_meshfile_object":
            payloads[command["path"]] = body["object"]["data"]
        for geometry in body.get("geometries", []):
            if geometry.get("type") == "_meshfile_geometry":
                data = geometry["data"]
                payloads[command["path"]] = data.data if hasattr(data, "data") else data
    return payloads


def test_every_mesh_is_embedded_obj_dae_and_stl(iiwa, panda_urdf, tmp_path):
    model, visual = iiwa
    q, _, _ = iiwa_trial(model, steps=3)
    payloads = mesh_payloads(read_page_commands(write_arm_replay(tmp_path / "iiwa.html", model, visual, q, 0.01)))
    assert len(payloads) == visual.ngeoms
    for geometry in visual.geometryObjects:
        assert geometry.meshPath.endswith(".obj")
        with open(geometry.meshPath, encoding="utf-8") as handle:
            assert handle.read() in payloads.values()

    urdf, share = panda_urdf
    locked = {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}
    panda, panda_visual = reduced_visual_model(urdf, [share], locked)
    assert panda.nq == 7
    full = pin.buildModelFromUrdf(urdf)
    collision = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION, package_dirs=[share])
    panda_full_q = np.tile(pin.neutral(full), (3, 1))
    for geometry_model, robot, configurations, suffix in ((panda_visual, panda, np.tile(pin.neutral(panda), (3, 1)),
                                                          ".dae"), (collision, full, panda_full_q, ".stl")):
        path = write_arm_replay(tmp_path / f"panda{suffix}.html", robot, geometry_model, configurations, 0.02)
        commands = read_page_commands(path)
        payloads = list(mesh_payloads(commands).values())
        meshes = [g for g in geometry_model.geometryObjects if g.meshPath.endswith(suffix)]
        assert len(payloads) == len(meshes) >= 9
        for geometry in meshes:
            with open(geometry.meshPath, "rb") as handle:
                raw = handle.read()
            assert (raw.decode("utf-8") if suffix == ".dae" else raw) in payloads
        boxes = [c["object"]["geometries"][0] for c in commands if c["type"] == "set_object"
                 and c["object"]["geometries"] and c["object"]["geometries"][0]["type"] == "BoxGeometry"
                 and c["path"].startswith("/meshcat/robot/")]
        assert len(boxes) == geometry_model.ngeoms - len(meshes)  # the Panda's finger pads are URDF boxes


@pytest.mark.parametrize("mutate, error, words", [
    (lambda a: dict(a, configurations=a["configurations"][:, :5]), StateError, "shape"),
    (lambda a: dict(a, configurations=np.where(np.arange(6) == 2, np.nan, a["configurations"])), StateError,
     "not finite"),
    (lambda a: dict(a, configurations=np.zeros((0, 6))), StateError, "T = 0"),
    (lambda a: dict(a, configurations="q"), StateError, "real numbers"),
    (lambda a: dict(a, time_step=0.0), ConfigError, "time_step"),
    (lambda a: dict(a, spheres=(a["spheres"][0][:-1], a["spheres"][1])), StateError, "shape"),
    (lambda a: dict(a, spheres=(a["spheres"][0], -a["spheres"][1])), StateError, ">= 0"),
    (lambda a: dict(a, plans=a["plans"][:, :, :2]), StateError, "shape"),
    (lambda a: dict(a, plans=np.where(np.arange(3) == 1, np.inf, a["plans"])), StateError, "not finite"),
    (lambda a: dict(a, obstacles=[{"type": "sphere", "center": [0, 0, 0], "radius": -1.0}]), ConfigError, "> 0"),
    (lambda a: dict(a, obstacles=[{"type": "sphere", "center": [0, 0, 0], "radius": 1.0, "r": 1}]), ConfigError,
     "unknown"),
    (lambda a: dict(a, obstacles=[{"type": "cone"}]), ConfigError, "type must be"),
    (lambda a: dict(a, obstacles=[{"type": "plane", "normal": [0, 0, 2], "offset": 0.0}]), ConfigError, "unit"),
    (lambda a: dict(a, obstacles=[dict(OBSTACLES[1], rotation=np.diag([1.0, 1.0, -1.0]).tolist())]), ConfigError,
     "rotation"),
])
def test_bad_input_is_one_line(iiwa, tmp_path, mutate, error, words):
    model, visual = iiwa
    q, spheres, plans = iiwa_trial(model)
    target = tmp_path / "replay.html"
    target.write_text("previous")
    arguments = mutate({"configurations": q, "time_step": 0.01, "spheres": spheres, "obstacles": OBSTACLES,
                        "plans": plans})
    with pytest.raises(error) as caught:
        write_arm_replay(target, model, visual, **arguments)
    message = str(caught.value)
    assert words in message and "\n" not in message
    assert target.read_text() == "previous"


def test_a_visual_model_of_another_robot_is_refused(iiwa, tmp_path):
    model, _ = iiwa  # 6 DoF; the unreduced geometry hangs link 7 on joint 7, which the reduced model lacks
    _, full_visual = reduced_visual_model(IIWA_URDF)
    with pytest.raises(ConfigError, match="same reduced model"):
        write_arm_replay(tmp_path / "r.html", model, full_visual, np.zeros((2, 6)), 0.01)


def test_obstacle_poses():
    capsule, cylinder, plane = check_obstacles([OBSTACLES[2], OBSTACLES[3],
                                                {"type": "plane", "normal": [0.0, 0.6, 0.8], "offset": 0.25}])
    commands = obstacle_commands([OBSTACLES[2], {"type": "plane", "normal": [0.0, 0.6, 0.8], "offset": 0.25}],
                                 ScenePath(("o",)))
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands if c["type"] == "set_transform"}
    body = transforms["/o/0_capsule/body"]
    np.testing.assert_allclose(body[:3, 3], 0.5 * (capsule["start"] + capsule["end"]))
    np.testing.assert_allclose(body[:3, 1], (capsule["end"] - capsule["start"]) / 0.5, atol=1e-12)  # three.js y along the axis
    slab = transforms["/o/1_plane/body"]
    top_centre = slab[:3, 3] + slab[:3, 2] * 0.01  # half the slab's thickness along its normal
    assert float(plane["normal"] @ top_centre) == pytest.approx(0.25)
    np.testing.assert_allclose(slab[:3, 2], plane["normal"], atol=1e-12)
    for source, target in ((np.array([0.0, 1.0, 0.0]), cylinder["axis"]), (np.array([0.0, 0.0, 1.0]), -np.eye(3)[2])):
        rotation = rotation_taking(source, target)
        np.testing.assert_allclose(rotation @ source, target, atol=1e-12)
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)


def test_urdf_visuals_bad_input_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="URDF not found"):
        reduced_visual_model(tmp_path / "missing.urdf")
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='a'/><joint")
    with pytest.raises(ConfigError, match="cannot load bad.urdf"):
        reduced_visual_model(tmp_path / "bad.urdf")
    with pytest.raises(ConfigError, match="no joint named 'elbow'"):
        reduced_visual_model(IIWA_URDF, locked_joints={"elbow": 0.0})
