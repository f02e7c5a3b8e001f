"""The plant of a planar scenario with a moving agent (``[mover]``), in the agent's frame.

The closed loop sees the robot's state relative to the agent (:mod:`svmpc.geometry.planar_mover`);
the plant keeps the absolute state and the agent's position.  One control period: RK4 of the
absolute state (the scenario's plant, :func:`~svmpc.simulation.system_plant.scenario_plant`'s
substeps), then the agent walks its track (or pursues the robot's position at the period's start),
and the new relative state is returned.  The failure margin is the distance to the agent's disc at
the samples; the referee (``"continuous"``) checks it along the robot's RK4 dense path against the
agent's position at the same instants (the agent linear in time over the period).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.closed_loop import Plant
from svmpc.simulation.system_plant import PLANT_SUBSTEPS, check_referee
from svmpc.systems.dense_path import DENSE_SAMPLES, rk4_dense_path


class MoverPlant:
    """One trial's plant among a moving agent: :meth:`plant` is the closed loop's :class:`Plant`.

    ``agent`` is where the agent is now (the controller reads it); ``path`` the robot's absolute
    states at every control instant."""

    def __init__(self, scenario: Scenario, trial: int, relative_start: np.ndarray, referee: str = "continuous",
                 substeps: int = PLANT_SUBSTEPS):
        if scenario.mover is None:
            raise ValueError("a mover plant needs a scenario with a [mover]")
        self.scenario, self.mover, self.trial = scenario, scenario.mover, int(trial)
        self.referee, self.substeps = check_referee(referee), int(substeps)
        self.axes = list(scenario.system.position_axes)
        self.dt = float(scenario.task.time_step)
        self.time = 0.0
        self.track = self.mover.trial_track(self.trial)  # drawn once per trial (None: pursuit)
        self.agent = self.mover.start(self.track)
        self.path = [self.absolute(np.asarray(relative_start, dtype=float))]

    def absolute(self, relative: np.ndarray) -> np.ndarray:
        """The absolute state of ``relative`` with the agent where it is now."""
        x = np.array(relative, dtype=float)
        x[self.axes] += self.agent
        return x

    def relative(self, absolute: np.ndarray) -> np.ndarray:
        x = np.array(absolute, dtype=float)
        x[self.axes] -= self.agent
        return x

    def margin(self, relative: np.ndarray) -> float:
        """Distance from the robot's position to the agent's disc (m; < 0 inside it)."""
        return float(np.hypot(*np.asarray(relative, dtype=float)[self.axes]) - self.mover.radius)

    def _step(self, relative: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, float]:
        x = self.absolute(relative)
        system = self.scenario.system
        path = rk4_dense_path(system, x, np.asarray(control, dtype=float), self.dt, self.substeps)
        start = self.agent
        end = self.mover.walk(self.track, self.time, start, x[self.axes], self.dt)
        count = self.substeps * DENSE_SAMPLES
        share = (np.arange(1, count + 1, dtype=float) / count)[:, None]
        agents = (1.0 - share) * start + share * end
        along = float(np.min(np.hypot(*(path.samples[:, self.axes] - agents).T)) - self.mover.radius)
        self.agent, self.time = end, self.time + self.dt
        self.path.append(np.array(path.end, dtype=float))
        return self.relative(path.end), along

    def plant(self) -> Plant:
        """The closed loop's plant (one per trial: it moves this trial's agent)."""
        m = self.mover
        description = (f"RK4, {self.substeps} substeps of {self.dt / self.substeps * 1e3:g} ms; a disc agent of "
                       f"radius {m.radius:g} m at up to {m.max_speed:g} m/s ({m.track})")
        plant = Plant(step=lambda x, u: self._step(x, u)[0], failure_margin=self.margin, description=description)
        if self.referee == "none":
            return plant
        words = (f"the distance to the agent's disc along the robot's path every "
                 f"{self.dt / self.substeps / DENSE_SAMPLES * 1e3:.3g} ms, the agent at the same instants")
        return replace(plant, refereed_step=self._step, referee=words)
