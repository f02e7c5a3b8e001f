"""Self-collision sphere pairs: distances and Jacobians, the SRDF's disabled pairs, the fallback rule."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry.arm_spheres import CollisionSphere, SphereModel
from svmpc.geometry.self_collision import (
    SKIP_ADJACENT,
    SKIP_ALWAYS,
    SKIP_SAME_BODY,
    SKIP_SRDF,
    SelfCollision,
    SelfPairRule,
    candidate_pairs,
    select_sphere_pairs,
)
from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.systems.robot_descriptions import load_collision_model, load_urdf_model, robot_description
from svmpc.systems.srdf_files import read_srdf_disabled, srdf_disabled_pairs

from derivative_checks import check_gradient
from shipped_files import REPO_ROOT

PANDA_SELF = REPO_ROOT / "examples" / "arms" / "panda_self.toml"


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario(PANDA_SELF)
    robot = build_arm(scenario)
    return scenario, robot, arm_collision(scenario, robot).self_collision


def test_pair_distance_is_centre_distance_less_radii(panda):
    _, robot, pairs = panda
    q = np.array([0.3, -0.4, 0.2, -2.5, 0.1, 1.8, 0.5])
    centres, radii = pairs.spheres.centers(q), pairs.spheres.radii()
    i, j = pairs.pairs[:, 0], pairs.pairs[:, 1]
    expected = np.linalg.norm(centres[i] - centres[j], axis=1) - radii[i] - radii[j]
    np.testing.assert_allclose(pairs.pair_distances(q), expected, atol=1e-14)
    qs = np.array([q, q + 0.2, q - 0.1])
    along = pairs.pair_distances_along(qs)
    for t, qt in enumerate(qs):
        np.testing.assert_allclose(along[t], pairs.pair_distances(qt), atol=1e-14)


def test_pair_jacobians_match_finite_differences(panda):
    _, robot, pairs = panda
    rng = np.random.default_rng(7)
    for q in rng.uniform(robot.q_lower, robot.q_upper, size=(4, robot.nq)):
        distances, jacobians = pairs.pair_distances_and_jacobians(q)
        np.testing.assert_allclose(distances, pairs.pair_distances(q), atol=1e-14)
        check_gradient(pairs.pair_distances, jacobians, q, rtol=1e-5, atol=1e-7)


def test_coincident_centres_get_a_unit_direction(panda):
    _, robot, _ = panda
    # joints 1 and 2 of the Panda share their origin: spheres centred there coincide in every configuration
    spheres = SphereModel(robot.model, [CollisionSphere("panda_link1", (0.0, 0.0, 0.0), 0.05),
                                        CollisionSphere("panda_link2", (0.0, 0.0, 0.0), 0.04)])
    pairs = SelfCollision(spheres, np.array([[0, 1]]))
    q = np.array([0.3, -0.4, 0.2, -2.5, 0.1, 1.8, 0.5])
    distance, rows = pairs.pair_distances_and_jacobians(q)
    np.testing.assert_allclose(distance, [-0.09], atol=1e-12)
    _, jacobians = spheres.centers_and_jacobians(q)
    np.testing.assert_allclose(rows[0], jacobians[0, 0] - jacobians[1, 0], atol=1e-12)  # along x


def test_panda_srdf_disabled_pairs():
    description = robot_description("panda")
    disabled = read_srdf_disabled(description.srdf_path)
    assert len(disabled) == 35 and all(a < b for a, b in disabled)
    for pair in (("panda_link0", "panda_link1"), ("panda_hand", "panda_link7"), ("panda_link1", "panda_link3"),
                 ("panda_hand", "panda_link5")):
        assert pair in disabled
    for pair in (("panda_link0", "panda_link5"), ("panda_hand", "panda_link1"), ("panda_leftfinger", "panda_link2")):
        assert pair not in disabled
    # the same link pairs as pinocchio's own SRDF reader leaves of every pair of the URDF's collision objects
    full = load_urdf_model(description)
    geometry = load_collision_model(description, full)
    geometry.addAllCollisionPairs()
    pin.removeCollisionPairs(full, geometry, description.srdf_path)
    kept = {tuple(sorted((full.frames[geometry.geometryObjects[p.first].parentFrame].name,
                          full.frames[geometry.geometryObjects[p.second].parentFrame].name)))
            for p in geometry.collisionPairs}
    links = {full.frames[o.parentFrame].name for o in geometry.geometryObjects}
    ours = {p for p in itertools.combinations(sorted(links), 2) if p not in disabled}
    # pinocchio skips pairs on one joint (the hand and fingers hang from joint 7 with the fingers' joints)
    assert kept <= ours and len(kept) == 20


def test_srdf_errors_are_one_line(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        read_srdf_disabled(tmp_path / "none.srdf")
    with pytest.raises(ConfigError, match="not well-formed"):
        srdf_disabled_pairs("<robot><disable_collisions", "x.srdf")
    with pytest.raises(ConfigError, match="needs link1 and link2"):
        srdf_disabled_pairs('<robot><disable_collisions link1="a"/></robot>', "x.srdf")
    with pytest.raises(ConfigError, match="entity"):
        srdf_disabled_pairs('<!DOCTYPE r [<!ENTITY a "b">]><robot/>', "x.srdf")
    assert srdf_disabled_pairs('<robot><disable_collisions link1="b" link2="a" reason="Never"/></robot>') == (("a", "b"),)


def test_panda_pairs_follow_the_srdf(panda):
    scenario, robot, pairs = panda
    selection = pairs.selection
    assert selection.rule.source == "srdf" and selection.always_overlapping == ()
    assert set(selection.skipped) == {SKIP_SAME_BODY, SKIP_SRDF}
    disabled = set(scenario.srdf_disabled)
    links = {tuple(sorted(p)) for p in pairs.pair_links()}
    assert links and not links & disabled
    assert ("panda_link0", "panda_link5") in links and ("panda_hand", "panda_link1") in links
    # the base's spheres take part (the obstacle rows leave them out)
    assert any(s.link == "panda_link0" for s in pairs.spheres.spheres)
    assert not any(s.link == "panda_link0" for s in arm_collision(scenario, robot).spheres.spheres)


def test_fallback_skips_same_body_and_adjacent_links_and_keeps_never_overlapping_pairs(panda):
    _, robot, pairs = panda
    spheres = pairs.spheres
    rule = SelfPairRule(None, samples=200)
    candidates, skipped = candidate_pairs(spheres, rule)
    joints = spheres.parent_joints()
    parents = robot.model.parents
    for i, j in candidates:
        assert joints[i] != joints[j] and parents[joints[i]] != joints[j] and parents[joints[j]] != joints[i]
    assert skipped[SKIP_SAME_BODY] > 0 and skipped[SKIP_ADJACENT] > 0
    selection = select_sphere_pairs(spheres, rule, robot.q_lower, robot.q_upper)
    assert selection.rule.source == "adjacency"
    # pairs the SRDF calls "Never" (link1-link3) are checked by the fallback: a sample is not a proof
    links = {tuple(sorted(p)) for p in SelfCollision(spheres, selection.pairs).pair_links()}
    assert ("panda_link1", "panda_link3") in links
    assert selection.never_overlapping > 0
    assert len(selection.pairs) == len(candidates) - skipped.get(SKIP_ALWAYS, 0)


def test_fallback_drops_pairs_overlapping_at_every_sample(panda):
    _, robot, _ = panda
    # two big spheres on links 2 and 4 around joint 3's axis: they overlap whatever the joints do
    spheres = SphereModel(robot.model, [CollisionSphere("panda_link2", (0.0, 0.0, 0.0), 0.3),
                                        CollisionSphere("panda_link4", (0.0, 0.0, 0.0), 0.3),
                                        CollisionSphere("panda_hand", (0.0, 0.0, 0.0), 0.01)])
    selection = select_sphere_pairs(spheres, SelfPairRule(None, samples=50), robot.q_lower, robot.q_upper)
    assert selection.skipped[SKIP_ALWAYS] == 1
    assert selection.always_overlapping == (("panda_link2", "panda_link4"),)
    assert [tuple(p) for p in selection.pairs] == [(0, 2), (1, 2)]


def test_bad_pairs_are_refused(panda):
    _, _, pairs = panda
    with pytest.raises(ConfigError, match="no sphere pair"):
        SelfCollision(pairs.spheres, np.zeros((0, 2)))
    with pytest.raises(ConfigError, match="distinct"):
        SelfCollision(pairs.spheres, np.array([[0, 0]]))
    with pytest.raises(ConfigError, match="samples"):
        SelfPairRule(None, samples=0)
