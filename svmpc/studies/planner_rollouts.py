"""A command through a language-model planner, SV-MPC and the baseline, while the robot runs.

SV-MPC runs first with the live planner (:func:`svmpc.tasks.live_task_run.run_live_task`,
the planner in a background thread); every reply (or failure) of the client is recorded
with its latency and *replayed* to the baseline, with the same latency, so both methods
get the same task at about the same step and the model is asked once.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import numpy as np

from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.scenario import Scenario
from svmpc.simulation.system_plant import scenario_plant
from svmpc.studies.scenario_study import Method, build_controller
from svmpc.studies.task_rollouts import route_planner
from svmpc.tasks.background_planner import BackgroundPlanner
from svmpc.tasks.language_model_planner import LanguageModelPlanner
from svmpc.tasks.live_task_run import LiveTaskRollout, run_live_task
from svmpc.tasks.route_planner import DEFAULT_CLEARANCE


class RecordingClient:
    """Wraps a client; records each reply (or exception) and its latency, in order."""

    def __init__(self, client: Callable[[str], str]):
        self.client = client
        self.log: list[tuple[Any, float]] = []
        self._lock = threading.Lock()

    @property
    def last(self) -> Any:  # the wrapped client's exchange record, for the request log
        return getattr(self.client, "last", None)

    def __call__(self, prompt: str) -> str:
        start = time.monotonic()
        try:
            reply: Any = self.client(prompt)
        except Exception as exc:  # noqa: BLE001 - replayed as it was
            with self._lock:
                self.log.append((exc, time.monotonic() - start))
            raise
        with self._lock:
            self.log.append((reply, time.monotonic() - start))
        return reply


class ReplayClient:
    """Plays a :class:`RecordingClient`'s log back, each reply after its recorded latency."""

    def __init__(self, log: list[tuple[Any, float]], cap: float):
        self._log = list(log)
        self._cap = cap

    def __call__(self, prompt: str) -> str:
        if not self._log:
            raise RuntimeError("no recorded reply to replay")
        reply, latency = self._log.pop(0)
        time.sleep(min(latency, self._cap))
        if isinstance(reply, BaseException):
            raise reply
        return reply


def run_planner_method(scenario: Scenario, value_function: SafetyValueFunction | None, method: Method,
                       planner: LanguageModelPlanner, command: str, initial_state: np.ndarray, deadline: float,
                       timeout: float | None = None, use_route: bool = True, clearance: float = DEFAULT_CLEARANCE,
                       realtime: bool = True) -> LiveTaskRollout:
    """One method, its task from ``planner`` in the background (see the module docstring)."""
    system = scenario.system
    controller = build_controller(scenario, method, value_function if method.uses_value else None)
    speed = system.speed if getattr(system, "velocity_axes", ()) else None
    routes = route_planner(scenario, clearance) if use_route else None
    background = BackgroundPlanner(planner, deadline)
    return run_live_task(controller, scenario_plant(scenario), background, command, initial_state,
                         scenario.task.time_step, system.position_axes, speed, timeout,
                         routes.route if routes is not None else None,
                         routes.in_sight if routes is not None else None, realtime)


def run_planner_rollouts(scenario: Scenario, value_function: SafetyValueFunction, client: Callable[[str], str],
                         landmarks: dict, command: str, initial_state: np.ndarray, horizon: int, deadline: float,
                         timeout: float | None = None, use_route: bool = True,
                         clearance: float = DEFAULT_CLEARANCE, notes: str = "", arena: Any = None,
                         realtime: bool = True) -> dict[str, LiveTaskRollout]:
    """SV-MPC with the live client, then the baseline with its replies replayed (name -> rollout)."""
    recording = RecordingClient(client)
    runs: dict[str, LiveTaskRollout] = {}
    live = LanguageModelPlanner(recording, landmarks, arena, notes)
    svmpc = Method(True, horizon)
    runs[svmpc.name] = run_planner_method(scenario, value_function, svmpc, live, command, initial_state, deadline,
                                          timeout, use_route, clearance, realtime)
    replay = LanguageModelPlanner(ReplayClient(recording.log, 2.0 * deadline), landmarks, arena, notes)
    baseline = Method(False, horizon)
    runs[baseline.name] = run_planner_method(scenario, None, baseline, replay, command, initial_state, deadline,
                                             timeout, use_route, clearance, realtime)
    return runs


def landmarks_in_failure(scenario: Scenario, landmarks: dict) -> tuple[str, ...]:
    """The landmarks inside the scenario's planar failure set (none without a planar geometry)."""
    geometry = scenario.planar_geometry
    if geometry is None:
        return ()
    a0, a1 = scenario.system.position_axes
    state = np.zeros(scenario.system.state_dim)
    inside = []
    for name, (x, y) in landmarks.items():
        state[a0], state[a1] = x, y
        if geometry.contains(state):
            inside.append(name)
    return tuple(sorted(inside))
