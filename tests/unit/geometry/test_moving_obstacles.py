"""Moving obstacles of bounded speed: tracks, their speed check, grown distances, the live feed, [[movers]]."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from cli_runner import svmpc_in_process
from shipped_files import REPO_ROOT
from svmpc.errors import ConfigError, StateError
from svmpc.geometry.moving_obstacles import (
    DEFAULT_MAX_SPEED, MoverCrossing, MoverFeed, MoverObservations, MovingObstacle, Waypoint, parse_movers)
from svmpc.scenarios.arm_scenario import load_arm_scenario, parse_arm_scenario

PERSON = {"name": "person", "shape": "capsule", "radius": 0.25, "half_length": 0.5,
          "waypoints": [{"time": 0.0, "position": [2.0, 0.0, 0.9]}, {"time": 2.0, "position": [-1.0, 0.0, 0.9]}]}


def _mover(**changes: object) -> dict:
    table = copy.deepcopy(PERSON)
    table.update(changes)
    return table


def test_track_is_piecewise_linear_and_held_at_its_ends() -> None:
    (person,) = parse_movers([PERSON], "movers")
    assert person.max_speed == DEFAULT_MAX_SPEED == 1.6
    assert np.allclose(person.position_at(-1.0), [2.0, 0.0, 0.9])
    assert np.allclose(person.position_at(1.0), [0.5, 0.0, 0.9])
    assert np.allclose(person.position_at(5.0), [-1.0, 0.0, 0.9])


@pytest.mark.parametrize("table, message", [
    (_mover(waypoints=[{"time": 0.0, "position": [2.0, 0.0, 0.9]}, {"time": 1.0, "position": [0.0, 0.0, 0.9]}]),
     "moves at 2 m/s from 0 s to 1 s, faster than its max_speed 1.6 m/s"),
    (_mover(max_speed=1.0), "faster than its max_speed 1 m/s"),
    (_mover(waypoints=[{"time": 1.0, "position": [0, 0, 0]}, {"time": 1.0, "position": [0, 0, 0]}]),
     "times must increase"),
    (_mover(radius=-0.1), "radius: must be > 0"),
    (_mover(shape="cube"), "shape: expected one of capsule, sphere"),
    (_mover(half_length=None), "missing field 'half_length'"),
    (_mover(shape="sphere"), "a sphere has no half_length"),
    (_mover(colour="red"), "colour"),
    (_mover(crossing={"seed": 0, "speed": [0.5, 1.0], "closest_approach": [0.4, 0.8], "start_distance": 2.0}),
     "exactly one of waypoints"),
    (_mover(waypoints=None, crossing={"seed": 0, "speed": [0.5, 2.0], "closest_approach": [0.4, 0.8],
                                      "start_distance": 2.0}), "faster than the mover's max_speed"),
    (_mover(waypoints=[{"time": 0.0, "position": [0.0, 0.0]}]), "expected a list of 3 numbers"),
])
def test_bad_movers_are_one_line_config_errors(table: dict, message: str) -> None:
    table = {k: v for k, v in table.items() if v is not None}
    with pytest.raises(ConfigError, match=None) as error:
        parse_movers([table], "movers")
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_too_fast_track_exits_2_with_one_line(tmp_path) -> None:
    text = (REPO_ROOT / "examples" / "arms" / "panda_people.toml").read_text()
    start = text.index("[movers.crossing]")
    bad = text[:start] + ("waypoints = [{time = 0.0, position = [2.0, 0.0, 0.9]}, "
                          "{time = 0.5, position = [1.0, 0.0, 0.9]}]\n")
    path = tmp_path / "fast.toml"
    path.write_text(bad)
    done = svmpc_in_process("study", "--scenario", str(path), "--trials", "1", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "faster than its max_speed 1.6 m/s" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_movers_enter_the_safety_hash_and_static_files_keep_theirs() -> None:
    people = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    table = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_table.toml")
    assert "movers" not in table.to_dict() and "movers" in people.to_dict()
    from dataclasses import replace

    assert replace(people, movers=(), name=table.name, places=table.places).safety_hash() == table.safety_hash()
    faster = replace(people, movers=(replace(people.movers[0], max_speed=2.0),))
    assert faster.safety_hash() != people.safety_hash() != table.safety_hash()


def test_crossing_tracks_are_seeded_within_their_bounds() -> None:
    crossing = MoverCrossing(seed=3, speed=(0.8, 1.6), closest_approach=(0.45, 1.0), start_distance=2.0,
                             start_time=(0.0, 0.6), height=0.9)
    person = MovingObstacle("p", "capsule", 0.25, 1.6, 0.5, crossing=crossing)
    for trial in range(20):
        track = person.for_trial(trial).track
        assert track == person.for_trial(trial).track  # seeded
        a, b = track[-2], track[-1]
        speed = math.dist(a.position, b.position) / (b.time - a.time)
        assert 0.8 <= speed <= 1.6 + 1e-12
        p, q = np.array(a.position[:2]), np.array(b.position[:2])
        d = p - q
        closest = abs(p[0] * d[1] - p[1] * d[0]) / np.linalg.norm(d)  # distance of the line from the base axis
        assert 0.45 - 1e-9 <= closest <= 1.0 + 1e-9
        assert np.isclose(np.linalg.norm(p), 2.0) and np.isclose(np.linalg.norm(q), 2.0)


def test_grown_distance_is_the_distance_to_every_reachable_placement() -> None:
    """The capsule grown by g is the union of the capsule moved by any displacement of length <= g."""
    rng = np.random.default_rng(0)
    person = MovingObstacle("p", "capsule", 0.25, 1.6, 0.5, axis=(0.2, 0.1, 1.0),
                            track=(Waypoint(0.0, (0.0, 0.0, 0.0)),))
    position = np.array([0.3, -0.2, 0.9])
    points = rng.uniform(-2.0, 2.0, (3, 200))
    growth = 0.4
    grown = person.distances(points, position, growth)
    # brute force: the segment densely sampled, every displacement of length <= growth on a sphere's lattice
    a, b = person.segment(position)
    segment = a[:, None] + np.linspace(0.0, 1.0, 401)[None, :] * (b - a)[:, None]
    directions = rng.normal(size=(3, 400))
    directions /= np.linalg.norm(directions, axis=0)
    shifts = np.hstack([np.zeros((3, 1)), growth * directions])
    brute = np.full(points.shape[1], np.inf)
    for shift in shifts.T:
        moved = segment + shift[:, None]
        d = np.linalg.norm(points[:, :, None] - moved[:, None, :], axis=0).min(axis=1) - person.radius
        brute = np.minimum(brute, d)
    assert np.all(grown <= brute + 1e-9)  # never larger than any reachable placement's distance
    # attained outside the grown set: the capsule moved by growth towards the point (its nearest sample)
    gaps = points[:, :, None] - segment[:, None, :]
    nearest = segment[:, np.linalg.norm(gaps, axis=0).argmin(axis=1)]
    towards = (points - nearest) / np.linalg.norm(points - nearest, axis=0)
    moved = np.linalg.norm(points - (nearest + growth * towards), axis=0) - person.radius
    outside = grown > 0.0
    assert outside.sum() > 100 and np.max(np.abs(moved - grown)[outside]) < 1e-4
    sphere = MovingObstacle("s", "sphere", 0.3, 1.6, track=(Waypoint(0.0, (0.0, 0.0, 0.0)),))
    d = sphere.distances(points, position, growth)
    assert np.allclose(d, np.linalg.norm(points - position[:, None], axis=0) - 0.3 - growth)


def test_distance_gradient_matches_finite_differences() -> None:
    person = MovingObstacle("p", "capsule", 0.25, 1.6, 0.5, track=(Waypoint(0.0, (0.0, 0.0, 0.0)),))
    position = np.array([0.1, 0.2, 0.9])
    points = np.random.default_rng(1).uniform(-1.0, 1.0, (3, 20))
    _, grad = person.distances(points, position, 0.1, gradient=True)
    e = 1e-6
    for i in range(3):
        step = np.zeros((3, 1))
        step[i] = e
        fd = (person.distances(points + step, position, 0.1) - person.distances(points - step, position, 0.1)) / (2 * e)
        assert np.allclose(fd, grad[i], atol=1e-6)


def test_live_feed_checks_every_observed_jump() -> None:
    person = MovingObstacle("p", "sphere", 0.3, 1.5, track=(Waypoint(0.0, (0.0, 0.0, 0.0)),))
    feed = MoverFeed(person, [0.0, 0.0, 1.0], 0.0)
    feed.update([0.015, 0.0, 1.0], 0.01)  # 1.5 m/s: at the bound
    assert np.allclose(feed.position, [0.015, 0.0, 1.0]) and feed.time == 0.01
    with pytest.raises(StateError, match="observed jump of 2 m/s .* faster than its max_speed 1.5 m/s"):
        feed.update([0.035, 0.0, 1.0], 0.02)
    assert np.allclose(feed.position, [0.015, 0.0, 1.0])  # a refused observation changes nothing
    with pytest.raises(StateError, match="not after the last observation"):
        feed.update([0.015, 0.0, 1.0], 0.005)
    with pytest.raises(StateError, match="3 finite numbers"):
        feed.update([np.nan, 0.0, 1.0], 0.03)
    observations = MoverObservations([person])
    seen: list[int] = []
    observations.subscribe(lambda: seen.append(observations.version))
    observations.observe([[0.01, 0.0, 0.0]], 0.01)
    assert seen == [1] and np.allclose(observations.positions(), [[0.01, 0.0, 0.0]])
    with pytest.raises(StateError):
        observations.observe([[1.0, 0.0, 0.0]], 0.02)


def test_parse_arm_scenario_reads_movers() -> None:
    people = load_arm_scenario(REPO_ROOT / "examples" / "arms" / "panda_people.toml")
    (person,) = people.movers
    assert (person.shape, person.radius, person.max_speed) == ("capsule", 0.25, 1.6)
    assert person.crossing is not None and person.for_trial(0).track
    data = {key: value for key, value in people.to_dict().items()}
    assert data["movers"][0]["crossing"]["speed"] == [0.8, 1.6]
    with pytest.raises(ConfigError, match="expected 1 to 8"):
        parse_movers([], "movers")
    assert parse_arm_scenario is not None
