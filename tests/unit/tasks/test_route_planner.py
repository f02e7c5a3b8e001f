"""The grid A* route planner on analytic maps: straight when free, through gaps, around dead ends,
closest reachable point (with a note) for goals inside obstacles or enclosed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svmpc.errors import ConfigError
from svmpc.geometry import Arena, Box, Disc, PlanarFailureGeometry
from svmpc.tasks import parse_task_spec
from svmpc.tasks.route_planner import RoutePlanner

ARENA = Arena(-5.0, 5.0, -5.0, 5.0)
CLEARANCE = 0.4


def _planner(*obstacles) -> RoutePlanner:
    return RoutePlanner.for_geometry(PlanarFailureGeometry((0, 1), ARENA, tuple(obstacles)), clearance=CLEARANCE)


def _polyline(start, leg):
    return [tuple(start), *leg.points]


def _length(points):
    return sum(math.dist(a, b) for a, b in zip(points, points[1:]))


def _keeps_clearance(planner, points, clearance):
    for a, b in zip(points, points[1:]):
        t = np.linspace(0.0, 1.0, 200)[:, None]
        segment = (1 - t) * np.asarray(a) + t * np.asarray(b)
        if np.min(planner._margin(segment)) < clearance - 1e-9:
            return False
    return True


def test_free_line_is_a_single_point():
    leg = _planner(Disc((0.0, 3.0), 0.5)).plan_leg((-3.0, 0.0), (3.0, 0.0))
    assert leg.points == ((3.0, 0.0),) and leg.note is None


def test_route_goes_through_the_gap_of_a_wall_and_is_nearly_shortest():
    # a wall x in [-0.2, 0.2] across the arena, with a gap y in (1.0, 2.6)
    planner = _planner(Box((0.0, -2.0), (0.2, 3.0)), Box((0.0, 3.8), (0.2, 1.2)))
    start, goal = (-3.0, 0.0), (3.0, 0.0)
    leg = planner.plan_leg(start, goal)
    points = _polyline(start, leg)
    assert leg.note is None and leg.target == goal
    assert all(1.4 - 0.11 <= y <= 2.2 + 0.11 for x, y in leg.points if abs(x) <= 0.2)  # through the gap
    assert _keeps_clearance(planner, points, CLEARANCE - 0.11)  # the grid's resolution
    # analytic shortest path at the clearance: tangent to the inflated corners (+-0.2, 1.0), radius 0.4
    centre_distance = math.dist(start, (-0.2, 1.0))
    tangent = math.sqrt(centre_distance**2 - CLEARANCE**2)
    to_start = math.atan2(start[1] - 1.0, start[0] + 0.2) % (2 * math.pi)
    arc = to_start - math.acos(CLEARANCE / centre_distance) - math.pi / 2
    shortest = 2 * (tangent + CLEARANCE * arc) + 0.4
    assert shortest - 0.05 <= _length(points) <= shortest + 0.25


def test_route_avoids_the_pocket_of_a_u_shaped_obstacle():
    u_shape = (Box((1.5, 0.0), (0.25, 2.0)), Box((0.0, 1.75), (1.5, 0.25)), Box((0.0, -1.75), (1.5, 0.25)))
    planner = _planner(*u_shape)
    start, goal = (-4.0, 0.0), (4.0, 0.0)
    leg = planner.plan_leg(start, goal)
    points = _polyline(start, leg)
    assert leg.note is None and len(leg.points) >= 2
    assert all(abs(y) >= 2.0 + CLEARANCE - 0.15 for x, y in leg.points[:-1])  # corners outside the U's arms
    assert all(not (-1.5 < x < 1.25 and abs(y) < 1.5) for x, y in points)  # never in the pocket


def test_goal_inside_an_obstacle_moves_to_the_closest_reachable_point_with_a_note():
    planner = _planner(Disc((2.0, 0.0), 1.0))
    leg = planner.plan_leg((-3.0, 0.0), (2.0, 0.0))
    assert leg.moved and "inside an obstacle" in leg.note
    assert math.dist(leg.target, (2.0, 0.0)) == pytest.approx(1.0 + CLEARANCE, abs=planner.resolution)
    assert leg.points[-1] == leg.target


def test_enclosed_goal_moves_outside_the_enclosure_with_a_note():
    ring = (Box((2.0, 1.5), (1.5, 0.2)), Box((2.0, -1.5), (1.5, 0.2)), Box((0.5, 0.0), (0.2, 1.5)),
            Box((3.5, 0.0), (0.2, 1.5)))
    planner = _planner(*ring)
    leg = planner.plan_leg((-3.0, 0.0), (2.0, 0.0))
    assert leg.moved and "enclosed" in leg.note
    x, y = leg.target
    assert not (0.5 < x < 3.5 and abs(y) < 1.5)  # outside the box it cannot enter
    assert math.dist(leg.target, (2.0, 0.0)) <= 1.5 + 0.2 + CLEARANCE + 0.15


def test_goal_outside_the_arena_moves_inside_with_a_note():
    leg = _planner().plan_leg((0.0, 0.0), (30.0, 0.0))
    assert leg.moved and "outside the arena" in leg.note
    assert leg.target == pytest.approx((5.0 - CLEARANCE, 0.0), abs=0.11)


def test_start_within_the_clearance_still_plans():
    planner = _planner(Disc((0.0, 0.0), 1.0))
    leg = planner.plan_leg((1.1, 0.0), (-3.0, 0.0))
    assert leg.note is None and leg.target == (-3.0, 0.0) and len(leg.points) >= 2


def test_route_of_a_task_keeps_its_waypoints_and_flags_planned_points():
    planner = _planner(Disc((0.0, 0.0), 1.0))
    spec = parse_task_spec({"goal": "b", "waypoints": ["a"], "label": "x"}, {"a": (3.0, 0.0), "b": (-3.0, 0.5)})
    routed = planner.route(spec, (-3.0, 0.0))
    route = routed.spec.route
    assert [t.landmark for t in route if not t.planned] == ["a", "b"]
    assert routed.planned_waypoints == sum(t.planned for t in route) >= 2
    assert routed.spec.goal == spec.goal and routed.notes == () and routed.spec.label == "x"
    assert routed.in_sight((-3.0, 0.0), (-3.0, 4.0)) and not routed.in_sight((-3.0, 0.0), (3.0, 0.0))


def test_bad_planner_settings_are_config_errors():
    geometry = PlanarFailureGeometry((0, 1), ARENA, ())
    with pytest.raises(ConfigError):
        RoutePlanner.for_geometry(geometry, clearance=-1.0)
    with pytest.raises(ConfigError):
        RoutePlanner.for_geometry(geometry, resolution=0.0)
    with pytest.raises(ConfigError):
        RoutePlanner.for_geometry(geometry, resolution=1e-3)  # too fine a grid
