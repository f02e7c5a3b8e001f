"""A planar scenario's [mover]: parsing, the agent's walk, and the relative scenario it makes."""

from __future__ import annotations

import numpy as np
import pytest

from shipped_files import tiny_pursuit_scenario, tiny_pursuit_text
from svmpc.config.input_files import parse_toml_text
from svmpc.errors import ConfigError
from svmpc.geometry.planar_mover import PlanarMover, parse_planar_mover

CROSSING = """
[mover.crossing]
seed = 3
speed = [0.5, 1.0]
closest_approach = [0.0, 0.5]
start_distance = 3.0
"""


def test_the_relative_scenario_is_the_agents_disc_with_its_speed_as_disturbance() -> None:
    scenario = tiny_pursuit_scenario(tiny_pursuit_text())
    planar = scenario.planar_geometry
    assert planar.arena is None and planar.obstacles[0].radius == 0.5
    assert scenario.disturbance_description() == {"px": 1.0, "py": 1.0}
    lower, upper = scenario.grid_bounds()
    assert (lower[:2] == -4.0).all() and (upper[:2] == 4.0).all()
    assert "mover" in scenario.safety_dict()  # another agent, another value
    faster = tiny_pursuit_scenario(tiny_pursuit_text(**{"max_speed = 1.0 ": "max_speed = 1.5 "}))
    assert faster.safety_hash() != scenario.safety_hash()


def test_pursuit_heads_for_the_robot_and_a_crossing_follows_its_track() -> None:
    mover = PlanarMover(radius=0.5, max_speed=1.0)
    assert mover.trial_track(0) is None and mover.start(None) == pytest.approx([0.0, 0.0])
    here = mover.walk(None, 0.0, np.zeros(2), np.array([3.0, 4.0]), 0.1)
    assert here == pytest.approx([0.06, 0.08])  # 0.1 m towards the robot
    assert mover.walk(None, 0.0, np.zeros(2), np.array([0.01, 0.0]), 0.1) == pytest.approx([0.01, 0.0])
    table = parse_toml_text(tiny_pursuit_text(**{'track = "pursuit"': 'track = "crossing"'}) + CROSSING, "x",
                            ConfigError)["mover"]
    crossing = parse_planar_mover(table, "mover")
    track = crossing.trial_track(7)
    start = crossing.start(track)
    assert np.hypot(*start) == pytest.approx(3.0, abs=1e-9)  # start_distance from the centre
    positions = [crossing.walk(track, t, start, np.zeros(2), 0.01) for t in np.arange(0.0, 3.0, 0.01)]
    steps = np.hypot(*np.diff(np.array(positions), axis=0).T)
    assert steps.max() <= 1.0 * 0.01 + 1e-12  # never faster than its bound


@pytest.mark.parametrize("change, message", [
    ({"radius = 0.5 ": "radius = -0.5 "}, "must be > 0"),
    ({'track = "pursuit"': 'track = "crossing"'}, "needs a \\[mover.crossing\\] table"),
    ({'track = "pursuit"': 'track = "orbit"'}, "track: expected one of pursuit, crossing"),
    ({"value_extent = 4.0": "value_extent = 0.4"}, "must exceed the radius"),
    ({"[mover]": "[arena]\nx_min = -1.0\nx_max = 1.0\ny_min = -1.0\ny_max = 1.0\n[mover]"}, "no \\[arena\\]"),
    ({"[mover]": "[mover]\nspeed = 2.0"}, "unknown"),
])
def test_bad_mover_tables_are_one_line(change: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as error:
        tiny_pursuit_scenario(tiny_pursuit_text(**change))
    assert "\n" not in str(error.value)
