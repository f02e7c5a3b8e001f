"""The paper's Dubins scenario file as a generic :class:`~svmpc.scenarios.scenario.Scenario`.

``svmpc dubins`` keeps the paper's scenario format (``[vehicle]`` limits and
circular obstacles, svmpc/config/scenarios/dubins_default.toml) and its value
artifacts; its controllers, plant and figures run on the generic path through
this conversion: the built-in ``dubins4d`` system, the arena and one disc per
obstacle.
"""

from __future__ import annotations

from svmpc.config.dubins_scenario import DubinsScenario
from svmpc.geometry import Arena, Disc, PlanarFailureGeometry
from svmpc.scenarios.scenario import Scenario
from svmpc.systems.builtin_systems import dubins4d


def scenario_from_dubins(dubins: DubinsScenario) -> Scenario:
    """The same car, walls, discs, task, grid and MPC settings on the generic path."""
    v = dubins.vehicle
    system = dubins4d(v.max_turn_rate, v.max_acceleration, v.min_speed, v.max_speed)
    a = dubins.arena
    failure = PlanarFailureGeometry((0, 1), Arena(a.x_min, a.x_max, a.y_min, a.y_max),
                                    tuple(Disc(o.center, o.radius) for o in dubins.obstacles))
    table = {"kind": "dubins4d", **system.parameters}
    return Scenario(dubins.name, system, failure, dubins.task, dubins.value_grid, dubins.mpc, dubins.landmarks,
                    None, table, dubins.source)
