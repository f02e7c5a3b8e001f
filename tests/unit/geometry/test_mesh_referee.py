"""The mesh referee: the URDF's collision meshes against the obstacles, by coal."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry.mesh_referee import MeshReferee
from svmpc.geometry.solid_shapes import Capsule, Cylinder, HalfSpace, OrientedBox, Sphere
from svmpc.scenarios.arm_setup import arm_collision, build_arm, mesh_referee
from svmpc.scenarios.shipped import load_shipped
from svmpc.systems.robot_descriptions import load_collision_model, load_urdf_model, resolve_urdf

HALF = 0.05  # m, half side of the test link's cube


def _cube_stl(path, half: float) -> None:
    corners = np.array(list(itertools.product((-half, half), repeat=3)))
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = ["solid cube"]
    for a, b, c, d in faces:
        for tri in ((a, b, c), (a, c, d)):
            lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {x} {y} {z}" for x, y, z in corners[list(tri)]]
            lines += ["endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


def _arm(tmp_path, geometry: str):
    """One revolute joint about z at the origin; the moving link's collision is ``geometry``, centred on the
    joint; the base carries a large box (fixed: the referee skips it)."""
    _cube_stl(tmp_path / "cube.stl", HALF)
    inertial = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    base = '<collision><geometry><box size="2 2 2"/></geometry></collision>'
    link = f"<collision><geometry>{geometry}</geometry></collision>" if geometry else ""
    path = tmp_path / "arm.urdf"
    path.write_text(f'<robot name="arm"><link name="base">{inertial}{base}</link><link name="tip">{inertial}{link}'
                    '</link><joint name="j" type="revolute"><parent link="base"/><child link="tip"/>'
                    '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>')
    description = resolve_urdf(str(path))
    model = load_urdf_model(description)
    return model, load_collision_model(description, model)


@pytest.mark.parametrize("geometry", ['<mesh filename="cube.stl"/>', f'<box size="{2 * HALF} {2 * HALF} {2 * HALF}"/>'])
def test_distance_to_a_sphere_is_the_known_one(tmp_path, geometry):
    model, collision = _arm(tmp_path, geometry)
    referee = MeshReferee(model, collision, [Sphere((0.5, 0.0, 0.0), 0.05)])
    assert referee.object_count == 1 and referee.links == ["tip"]  # the base's box is on a fixed link: skipped
    assert referee.min_distance(np.zeros(1)) == pytest.approx(0.5 - HALF - 0.05, abs=1e-6)
    # turned by 45 degrees the cube's edge faces the sphere
    assert referee.min_distance(np.array([math.pi / 4])) == pytest.approx(0.5 - HALF * math.sqrt(2) - 0.05, abs=1e-6)
    distance, link, obstacle = referee.closest(np.zeros(1))
    assert (link, obstacle) == ("tip", 0) and distance == pytest.approx(0.4, abs=1e-6)


def test_penetration_is_negative_at_least_as_deep_as_the_deepest_vertex(tmp_path):
    model, collision = _arm(tmp_path, '<mesh filename="cube.stl"/>')
    q = np.zeros(1)
    # a plane 2 cm above the cube's centre: the lowest vertices are 7 cm under it
    plane = MeshReferee(model, collision, [HalfSpace((0.0, 0.0, 1.0), 0.02)])
    assert plane.min_distance(q) == pytest.approx(-(HALF + 0.02), abs=1e-6)
    # a box that swallows the cube: no triangle crosses its surface, every vertex 45 cm deep
    box = MeshReferee(model, collision, [OrientedBox((0.0, 0.0, 0.0), (0.5, 0.5, 0.5))])
    assert box.min_distance(q) <= -(0.5 - HALF) + 1e-6
    assert box.in_contact(q) and plane.in_contact(q)


def test_every_obstacle_type_and_the_closest_one(tmp_path):
    model, collision = _arm(tmp_path, '<mesh filename="cube.stl"/>')
    obstacles = [HalfSpace((0.0, 0.0, 1.0), -1.0), OrientedBox((0.0, 0.6, 0.0), (0.1, 0.1, 0.1)),
                 Cylinder((0.0, 0.0, 0.5), (1.0, 0.0, 0.0), 0.1, 0.3), Capsule((-0.5, 0.0, -0.3), (-0.5, 0.0, 0.3), 0.1),
                 Sphere((0.4, 0.0, 0.0), 0.05)]
    referee = MeshReferee(model, collision, obstacles)
    table = referee.distances(np.zeros(1))
    expected = [1.0 - HALF, 0.5 - HALF, 0.4 - HALF, 0.4 - HALF, 0.35 - HALF]
    assert table[0] == pytest.approx(expected, abs=1e-6)
    assert referee.closest(np.zeros(1)) == (pytest.approx(0.3, abs=1e-6), "tip", 4)
    assert referee.min_distance_below(np.zeros(1), 0.1) == 0.1  # nothing below the ceiling


def test_no_collision_geometry_is_one_line(tmp_path):
    model, collision = _arm(tmp_path, "")
    with pytest.raises(ConfigError, match="no collision geometry") as info:
        MeshReferee(model, collision, [Sphere((0.5, 0.0, 0.0), 0.05)])
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="q must be"):
        MeshReferee(*_arm(tmp_path, '<mesh filename="cube.stl"/>'), [Sphere((0.5, 0.0, 0.0), 0.05)]).min_distance(
            np.array([math.nan]))


@pytest.fixture(scope="module")
def kuka():
    scenario = load_shipped("kuka-paper")
    robot = build_arm(scenario)
    return scenario, robot, mesh_referee(scenario, robot)


def test_pruned_minimum_is_every_pairs_minimum_and_agrees_with_coal_collisions(kuka):
    scenario, _, referee = kuka
    rng = np.random.default_rng(7)
    q0 = np.array(scenario.initial_states.posture)
    negative = 0
    for _ in range(40):
        q = q0 + rng.uniform(-1.0, 1.0, q0.size)
        fast = referee.min_distance(q)
        assert fast == referee.distances(q).min()
        assert (fast < 0.0) == referee.in_contact(q)  # coal's collision query says the same
        negative += fast < 0.0
    assert 0 < negative < 40  # both kinds of posture were tried


def test_kuka_end_effector_point_outside_while_link_5_is_inside(kuka):
    """The paper's iiwa checks one point: with A1 at -0.2 rad the end effector is outside the cylinder
    while the mesh of link 5 is inside it."""
    scenario, robot, referee = kuka
    assert scenario.sphere_mode == "end-effector"
    q = np.array([-0.2, 0.6, 0.0, -1.2, 0.0, 0.8])
    point = float(arm_collision(scenario, robot).pair_distances(q).min())
    distance, link, obstacle = referee.closest(q)
    assert point > 0.0  # the controller's model: safe
    assert distance < 0.0 and link == "lbr_iiwa_link_5" and obstacle == 0  # the referee: a collision
