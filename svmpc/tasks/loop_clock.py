"""The control loop's clock: each step's wall time and, optionally, pacing to the simulation's time.

A loop with a planner in the background calls :meth:`LoopClock.tick` at the
start of every step.  With ``realtime`` a step that came early waits until
``k * time_step`` seconds after step 0, so a planner's latency costs the
simulated robot what it would cost a real one; :attr:`LoopClock.walls` holds
the wall time between consecutive ticks (what a slow server must not
lengthen).
"""

from __future__ import annotations

import time


class LoopClock:
    """Wall time between steps (s) and real-time pacing of a control loop."""

    def __init__(self, time_step: float, realtime: bool = False):
        self.time_step = float(time_step)
        self.realtime = bool(realtime)
        self.walls: list[float] = []
        self._start: float | None = None
        self._last: float | None = None

    def tick(self, step: int) -> None:
        """Step ``step`` starts now (after waiting for its time, when paced)."""
        now = time.perf_counter()
        if self._start is None:
            self._start = now
        elif self.realtime:
            wait = self._start + step * self.time_step - now
            if wait > 0.0:
                time.sleep(wait)
                now = time.perf_counter()
        if self._last is not None:
            self.walls.append(now - self._last)
        self._last = now
