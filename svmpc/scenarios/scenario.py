"""A scenario: one system, its failure geometry, a task, and the value and MPC settings.

This one object feeds everything downstream: the grid value
(:func:`svmpc.safety.scenario_value.compute_value`), SV-MPC and the baseline
(:mod:`svmpc.control.system_problem`), the plant, the study and the figures.
It is built in code (any :class:`~svmpc.systems.jax_system.JaxControlAffineSystem`,
any failure margin) or read from a TOML file naming a built-in system
(:func:`svmpc.scenarios.scenario_file.load_scenario`).

The *safety hash* covers what V_s depends on: the system (its description and
a fingerprint of its traced dynamics), the failure geometry and the value grid.
A value artifact records it, so a goal or an MPC setting can change without
invalidating a saved value, and anything else cannot.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from svmpc.config.scenario_tables import (Landmark, MpcConfig, StudyDefaults, TaskConfig, ValueGridConfig,
                                          ValueSolveConfig)
from svmpc.config.toml_fields import canonical_sha256
from svmpc.errors import ConfigError, StateError
from svmpc.geometry import Arena, CombinedFailure, PlanarFailureGeometry
from svmpc.geometry.planar_mover import PlanarMover
from svmpc.scenarios.custom_cost import CustomCost
from svmpc.systems.jax_system import JaxControlAffineSystem
from svmpc.systems.rate_disturbance import RateDisturbance


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything SV-MPC needs for one robot in one map."""

    name: str
    system: JaxControlAffineSystem
    failure: Any  # PlanarFailureGeometry, FunctionFailure or CombinedFailure (svmpc.geometry)
    task: TaskConfig
    value_grid: ValueGridConfig
    mpc: MpcConfig = MpcConfig()
    landmarks: tuple[Landmark, ...] = ()
    cost: CustomCost | None = None
    system_table: Mapping[str, Any] | None = None  # the [system] table of a file (built-in systems)
    source: str = field(default="<memory>")
    disturbance: RateDisturbance | None = None  # bounded rate disturbance: the value is then robust to it
    study: StudyDefaults = StudyDefaults()  # what 'svmpc study' runs by default ([study] of a file)
    value_solve: ValueSolveConfig = ValueSolveConfig()  # how the value is solved ([value]: devices); not hashed
    # a disc agent ([mover], svmpc.geometry.planar_mover): the state is then relative to the agent's centre, the
    # failure set the disc around the origin, and the agent's speed a disturbance on the position rates
    mover: PlanarMover | None = None

    def __post_init__(self) -> None:
        system = self.system
        if len(self.value_grid.shape) != system.state_dim:
            raise ConfigError(
                f"scenario '{self.name}': value_grid.shape has {len(self.value_grid.shape)} entries, the system "
                f"'{system.name}' has {system.state_dim} state axes ({', '.join(system.state_names)})"
            )
        if system.position_axes is None:
            raise ConfigError(f"scenario '{self.name}': the system must name its position_axes (the goal's plane)")
        if self.disturbance is not None and self.disturbance.state_dim != system.state_dim:
            raise ConfigError(f"scenario '{self.name}': the disturbance is for {self.disturbance.state_dim} state "
                              f"axes, the system has {system.state_dim}")
        planar = self.planar_geometry
        if planar is not None and tuple(planar.position_axes) != tuple(system.position_axes):
            raise ConfigError(
                f"scenario '{self.name}': the failure geometry uses state axes {planar.position_axes} as position, "
                f"the system {tuple(system.position_axes)}"
            )
        if self.mover is not None:
            self._check_mover()
        if self.cost is not None:
            self.cost.check(system.state_dim, system.control_dim)
        for label, point in (("task.goal", self.task.goal), *((f"landmark {m.name}", m.position)
                                                             for m in self.landmarks)):
            if planar is not None and planar.arena is not None and not _inside(planar.arena, point):
                raise ConfigError(f"scenario '{self.name}': {label} {tuple(point)} lies outside the arena")

    # ------------------------------------------------------------------ geometry
    @property
    def planar_geometry(self) -> PlanarFailureGeometry | None:
        """The shape-based part of the failure margin (None for a pure user function)."""
        if isinstance(self.failure, PlanarFailureGeometry):
            return self.failure
        if isinstance(self.failure, CombinedFailure):
            return next((p for p in self.failure.parts if isinstance(p, PlanarFailureGeometry)), None)
        return None

    @property
    def arena(self) -> Arena | None:
        planar = self.planar_geometry
        return None if planar is None else planar.arena

    def grid_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the value grid: the system's state box, the position axes spanning the arena plus padding
        (with a mover: +/- its value_extent around the agent)."""
        lower, upper = self.system.state_lower.copy(), self.system.state_upper.copy()
        if self.mover is not None:
            return self._relative_box(lower, upper)
        arena = self.arena
        if arena is not None:
            pad = self.value_grid.padding
            a0, a1 = self.system.position_axes
            lower[a0], upper[a0] = arena.x_min - pad, arena.x_max + pad
            lower[a1], upper[a1] = arena.y_min - pad, arena.y_max + pad
        return lower, upper

    def sampling_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The box studies draw initial states from: inside the arena, every other axis over its bounds (with a
        mover: relative positions within its value_extent)."""
        lower, upper = self.system.state_lower.copy(), self.system.state_upper.copy()
        if self.mover is not None:
            return self._relative_box(lower, upper)
        arena = self.arena
        if arena is not None:
            a0, a1 = self.system.position_axes
            lower[a0], upper[a0] = arena.x_min, arena.x_max
            lower[a1], upper[a1] = arena.y_min, arena.y_max
        return lower, upper

    def refuse_mover(self, verb: str) -> "Scenario":
        """``self``, or ConfigError (one line) when it has a [mover] and ``verb`` does not move agents."""
        if self.mover is not None:
            raise ConfigError(f"scenario '{self.name}' has a [mover]: 'svmpc {verb}' does not move agents; "
                              "'svmpc value', 'verify' and 'study' do")
        return self

    def _check_mover(self) -> None:
        """A mover's scenario: the failure set is the agent's disc alone and the disturbance covers its speed."""
        mover, planar = self.mover, self.planar_geometry
        assert mover is not None
        if (planar is None or planar is not self.failure or planar.arena is not None or len(planar.obstacles) != 1
                or planar.obstacles[0].kind != "disc" or tuple(planar.obstacles[0].center) != (0.0, 0.0)
                or planar.obstacles[0].radius != mover.radius):
            raise ConfigError(f"scenario '{self.name}': with a [mover] the failure set is the agent's disc at the "
                              "origin of the relative state, alone (no [arena], no [[obstacles]])")
        bounds = dict(zip(self.system.state_names, [0.0] * self.system.state_dim))
        if self.disturbance is not None:
            bounds.update(self.disturbance.describe(self.system.state_names))
        for axis in self.system.position_axes:
            if bounds[self.system.state_names[axis]] < mover.max_speed:
                raise ConfigError(f"scenario '{self.name}': the disturbance on {self.system.state_names[axis]} must "
                                  f"cover the mover's max_speed {mover.max_speed:g}")

    def _relative_box(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        assert self.mover is not None
        for axis in self.system.position_axes:
            lower[axis], upper[axis] = -self.mover.value_extent, self.mover.value_extent
        return lower, upper

    # ------------------------------------------------------------------ identity
    def failure_description(self) -> dict[str, Any]:
        """The failure margin as JSON: shapes as stored, user functions by name and fingerprint."""
        return self.failure.describe()

    @property
    def robust(self) -> bool:
        """Whether the value is solved against a (non-zero) disturbance."""
        return self.disturbance is not None and not self.disturbance.is_zero

    def disturbance_description(self) -> dict[str, float] | None:
        """{state axis: bound}, or None without a disturbance."""
        return self.disturbance.describe(self.system.state_names) if self.robust else None

    def nominal(self) -> "Scenario":
        """The same scenario without its disturbance (the nominal value's scenario)."""
        return replace(self, disturbance=None)

    def safety_dict(self) -> dict[str, Any]:
        """What the safety value depends on (the disturbance only when there is one: old hashes stay)."""
        record = {"system": self.system.describe(), "failure": self.failure_description(),
                  "value_grid": asdict(self.value_grid)}
        if self.robust:
            record["disturbance"] = self.disturbance_description()
        if self.mover is not None:
            record["mover"] = {"radius": self.mover.radius, "max_speed": self.mover.max_speed,
                               "value_extent": self.mover.value_extent}
        return record

    def safety_hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`safety_dict`."""
        return canonical_sha256(self.safety_dict())

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible record of the scenario (for results and artifacts)."""
        return {"name": self.name, "system": self.system.describe(),
                "system_table": dict(self.system_table) if self.system_table is not None else None,
                "failure": self.failure_description(), "task": asdict(self.task),
                "value_grid": asdict(self.value_grid), "mpc": asdict(self.mpc),
                "landmarks": [asdict(m) for m in self.landmarks],
                "custom_cost": None if self.cost is None else self.cost.name, "source": self.source,
                "disturbance": self.disturbance_description(), "study": asdict(self.study),
                **({"value": asdict(self.value_solve)} if self.value_solve != ValueSolveConfig() else {}),
                **({"mover": self.mover.describe()} if self.mover is not None else {})}

    def landmark_positions(self) -> dict[str, tuple[float, float]]:
        return {m.name: m.position for m in self.landmarks}

    def with_goal(self, goal: tuple[float, float]) -> "Scenario":
        """A copy with another goal (same safety hash)."""
        return replace(self, task=replace(self.task, goal=(float(goal[0]), float(goal[1]))))

    def check_state(self, state: Any) -> np.ndarray:
        """``state`` as a finite vector of the system's size, each saturated axis (a speed the plant clamps)
        within its range (StateError otherwise)."""
        x = self.system.check_state(state)
        names = getattr(self.system, "state_names", None) or ()
        for axis in getattr(self.system, "saturated_axes", ()):
            value = float(x[axis.state_index])
            if not axis.lower <= value <= axis.upper:
                name = names[axis.state_index] if axis.state_index < len(names) else f"x[{axis.state_index}]"
                raise StateError(f"state {name} = {value:g} is outside its range [{axis.lower:g}, {axis.upper:g}] "
                                 f"(the plant saturates it there)")
        return x


def _inside(arena: Arena, point: tuple[float, ...]) -> bool:
    return arena.x_min < point[0] < arena.x_max and arena.y_min < point[1] < arena.y_max
