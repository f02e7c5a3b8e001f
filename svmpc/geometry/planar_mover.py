"""A disc agent that moves at a bounded speed among a planar robot: ``[mover]`` of a planar scenario.

The safety value of a planar scenario with a mover is over the **relative state**: the robot's state
with its position taken relative to the agent's centre.  The failure set is the disc of ``radius``
around the origin, and the agent's velocity enters the relative dynamics as a bounded disturbance
on the position rates, |d_x|, |d_y| <= ``max_speed`` (the box holds every velocity of norm
``max_speed``).  The grid solver's robust value is then the worst case over every track the agent
can walk at that speed, and it is computed once, for every position of the agent.  Why this, and not
a time-varying failure set: a failure set that moves with time needs the agent's track ahead of time,
which a person does not announce; the relative value needs only the speed bound, and its state has
the robot's dimension (the robot's map and the agent's position together would add two axes).  What
it costs: one agent, and no static obstacles beside it (their value is over absolute positions).

How the agent walks in a study (``track``):

* ``pursuit``: at every control instant it heads for the robot's position at ``max_speed`` (the
  adversary the value is robust to, up to the box's corners);
* ``crossing``: a seeded straight track per trial (:class:`~svmpc.geometry.moving_obstacles.MoverCrossing`,
  its ``height`` unused), starting ``start_distance`` from ``center``.

``value_extent`` is the half-width (m) of the relative grid's position axes: the agent is "far" beyond it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from svmpc.config.toml_fields import read_choice, read_float, reject_unknown_keys
from svmpc.errors import ConfigError
from svmpc.geometry.moving_obstacles import MoverCrossing, Waypoint, parse_crossing, track_position

TRACKS = ("pursuit", "crossing")
DEFAULT_VALUE_EXTENT = 4.0  # m


@dataclass(frozen=True)
class PlanarMover:
    """One disc agent: its radius, speed bound, how it walks in a study and the relative grid's extent."""

    radius: float
    max_speed: float
    track: str = "pursuit"
    crossing: MoverCrossing | None = None
    value_extent: float = DEFAULT_VALUE_EXTENT

    def __post_init__(self) -> None:
        for key in ("radius", "max_speed", "value_extent"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"mover: {key} must be finite and > 0, got {value}")
        if self.track not in TRACKS:
            raise ConfigError(f"mover: track must be one of {', '.join(TRACKS)}, got {self.track!r}")
        if (self.track == "crossing") != (self.crossing is not None):
            raise ConfigError("mover: track = \"crossing\" needs a [mover.crossing] table, and only it does")
        if self.value_extent <= self.radius:
            raise ConfigError(f"mover: value_extent {self.value_extent:g} m must exceed the radius {self.radius:g} m")

    def trial_track(self, trial: int) -> tuple[Waypoint, ...] | None:
        """Trial ``trial``'s track (its crossing's draw; None for pursuit, which has none ahead of time)."""
        return None if self.crossing is None else self.crossing.track(trial)

    def start(self, track: tuple[Waypoint, ...] | None) -> np.ndarray:
        """Where the agent is at time 0 on ``track`` (:meth:`trial_track`): its start, the origin for pursuit (a
        study places the robot relative to it)."""
        return np.zeros(2) if track is None else np.array(track[0].position[:2], dtype=float)

    def walk(self, track: tuple[Waypoint, ...] | None, time: float, position: np.ndarray, robot: np.ndarray,
             dt: float) -> np.ndarray:
        """Where the agent is at ``time + dt`` on ``track``, from ``position`` at ``time``, the robot at ``robot``."""
        if track is not None:
            return track_position(track, time + dt)[:2]
        away = np.asarray(robot, dtype=float) - position
        distance = float(np.hypot(*away))
        step = min(self.max_speed * dt, distance)
        return position + (away / distance * step if distance > 0.0 else 0.0)

    def describe(self) -> dict[str, Any]:
        return {"radius": self.radius, "max_speed": self.max_speed, "track": self.track,
                "crossing": None if self.crossing is None else self.crossing.describe(),
                "value_extent": self.value_extent}


def parse_planar_mover(table: Any, where: str) -> PlanarMover:
    """``[mover]``: radius, max_speed, track ("pursuit" or "crossing" with ``[mover.crossing]``), value_extent."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    reject_unknown_keys(table, {"radius", "max_speed", "track", "crossing", "value_extent"}, where)
    max_speed = read_float(table, "max_speed", where, strictly_positive=True)
    track = read_choice(table, "track", where, TRACKS, "pursuit")
    crossing = parse_crossing(table["crossing"], f"{where}.crossing", max_speed) if "crossing" in table else None
    return PlanarMover(radius=read_float(table, "radius", where, strictly_positive=True), max_speed=max_speed,
                       track=track, crossing=crossing,
                       value_extent=read_float(table, "value_extent", where, strictly_positive=True,
                                               default=DEFAULT_VALUE_EXTENT))
