"""The mesh self referee: the Panda's URDF collision meshes against each other, by coal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svmpc.scenarios.arm_scenario import load_arm_scenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm, mesh_referee

from shipped_files import REPO_ROOT

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
# the shoulder tipped forward, the elbow folded onto the upper arm: the fingers inside link2
FOLDED = np.array([0.0, 1.2, 0.0, -3.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def panda():
    scenario = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_self.toml")
    robot = build_arm(scenario)
    return scenario, robot, mesh_referee(scenario, robot).self_referee


def test_the_srdf_pairs_of_collision_objects_are_checked(panda):
    scenario, robot, referee = panda
    assert referee.always_in_contact == ()
    links = {tuple(sorted(p)) for p in referee.pair_links()}
    assert not links & set(scenario.srdf_disabled)
    assert ("panda_hand", "panda_link0") in links and ("panda_link1", "panda_link6") in links
    assert referee.pair_count == 44  # the Panda's 17 collision objects, less the SRDF's and same-body pairs


def test_ready_posture_is_clear_and_a_folded_one_is_in_contact(panda):
    _, robot, referee = panda
    assert referee.min_distance(READY) > 0.1 and not referee.in_contact(READY)
    assert referee.in_contact(FOLDED)
    distance, a, b = referee.closest(FOLDED)
    assert distance <= 0.0 and {a, b} == {"panda_link2", "panda_rightfinger"}
    assert float(referee.distances(FOLDED).min()) == pytest.approx(distance, abs=1e-9)


def test_the_running_minimum_skips_nothing_it_needs(panda):
    _, robot, referee = panda
    rng = np.random.default_rng(3)
    running = math.inf
    for q in rng.uniform(robot.q_lower, robot.q_upper, size=(6, robot.nq)):
        exact = float(referee.distances(q).min())
        running_before = running
        running = referee.min_distance_below(q, running)
        assert running == pytest.approx(min(running_before, exact), abs=1e-9)


def test_sphere_overlap_precedes_mesh_contact(panda):
    """The spheres cover the meshes: a configuration with meshes in contact has overlapping spheres."""
    scenario, robot, referee = panda
    pairs = arm_collision(scenario, robot).self_collision
    assert pairs.min_distance(FOLDED) < 0.0
    rng = np.random.default_rng(11)
    seen = 0
    for q in rng.uniform(robot.q_lower, robot.q_upper, size=(300, robot.nq)):
        if referee.min_distance_below(q, 1e-6) <= 0.0:
            seen += 1
            assert pairs.min_distance(q) < 0.0
    assert seen > 0
