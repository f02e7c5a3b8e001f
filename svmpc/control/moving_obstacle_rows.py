"""The arm MPC's rows against moving obstacles, refreshed from the movers' observations every control period.

A :class:`MoverRowSet` is handed to :class:`~svmpc.control.arm_problem.ArmProblemBuilder` (``movers=``);
the builder then adds, beside the static rows (which stay exactly as they are):

* ``c_collision_movers`` on nodes 1..h-1 (and the baseline's terminal node): the ``collision_rows``
  smallest sphere-mover clearances >= the collision margin, node k against every mover grown by
  max_speed * k dt (``grow``; the state-constrained baseline, ``grow=False``, sees each mover at its
  observed position on every node);
* ``e_value_movers`` on SV-MPC's terminal node: the braking certificate against the movers from the
  terminal node, W(x_h; h dt) >= margin (:class:`~svmpc.safety.mover_braking.MoverBrakingTerm`),
  beside the static braking value's row: together they demand min(V_b, W) >= margin.

Node k of a plan made at time t is reached at t + k dt; a mover observed at t is then within its shape
grown by max_speed * k dt, so a plan whose rows hold keeps clear of it at its nodes whatever it does.
The previous plan, shifted by one step, stays feasible against the next observation (the new grown sets
lie inside the old ones), which is what the controller's fallback (its tail, then braking) relies on.

The rows read :class:`~svmpc.geometry.moving_obstacles.MoverObservations`: update it (``observe``)
before each control step.  With the compiled rows (:mod:`svmpc.control.native_arm_rows`) each node has
its own compiled obstacles, moved in place after every observation; the Python rows read the
observations directly.  The braking row is written in Python (one row, the terminal node).
"""

from __future__ import annotations

from typing import Any

import crocoddyl
import numpy as np

from svmpc.control.mpc_controller import MpcController
from svmpc.control.pair_distance_rows import CollisionResidual, ScalarResidual
from svmpc.errors import SvmpcError
from svmpc.geometry.arm_collision import SolidFamily
from svmpc.geometry.arm_mover_clearance import ArmMoverClearance
from svmpc.geometry.arm_spheres import SphereModel
from svmpc.geometry.moving_obstacles import MoverObservations
from svmpc.safety.braking_value import BrakingValueFunction
from svmpc.safety.mover_braking import MoverBrakingTerm

# The rows' value at a solver iterate they cannot evaluate (not finite): far infeasible.  A Python exception
# raised inside CSQP's line search ends the process (std::terminate), so the rows never raise.
UNUSABLE = -1e3


class MoverRowSet:
    """The movers' rows of one MPC problem (see the module docstring)."""

    def __init__(self, observations: MoverObservations, spheres: SphereModel, grow: bool = True,
                 braking: BrakingValueFunction | None = None) -> None:
        self.observations = observations
        self.clearance = ArmMoverClearance(spheres, observations)
        self.grow = bool(grow)
        self.term = MoverBrakingTerm(braking, self.clearance) if braking is not None and grow else None
        self._compiled: list[tuple[Any, float]] = []  # (compiled obstacles of a node, its growth time)
        self._frames: np.ndarray | None = None
        observations.subscribe(self.refresh)

    def growth_time(self, node_time: float) -> float:
        """The time the movers are grown by at a node ``node_time`` s ahead (0 without growth)."""
        return float(node_time) if self.grow else 0.0

    def path_residual(self, state: Any, nu: int, node_time: float, rows: int, scale: float,
                      compiled: Any = None) -> Any:
        """r = scale * the ``rows`` smallest sphere-mover clearances at the node (compiled when ``compiled``,
        an :class:`~svmpc.control.native_arm_rows.ArmRowFactory`, is given)."""
        growth = self.growth_time(node_time)
        if compiled is None:
            return MoverCollisionResidual(state, nu, self.clearance, growth, scale, rows)
        family = SolidFamily([m.shape_at(f.position, m.max_speed * growth)
                              for m, f in zip(self.observations.movers, self.observations.feeds)])
        arrays = family.arrays()
        self._frames = arrays["frames"].reshape(-1, 3, 3)
        obstacles = compiled.module.SolidObstacles(**arrays)
        self._compiled.append((obstacles, growth))
        return compiled.module.SphereObstacleResidual(state, nu, compiled.spheres, obstacles, int(rows), float(scale))

    def value_residual(self, state: Any, nu: int, node_time: float, scale: float) -> Any | None:
        """r = scale * W(x; node_time) (SV-MPC's terminal node), or None without a braking term."""
        if self.term is None:
            return None
        return MoverValueResidual(state, nu, self.term, float(node_time), scale)

    def hold_clear(self, q: np.ndarray, horizon_time: float, margin: float) -> bool:
        """Whether the arm holding still at q keeps the movers' rows over a plan of ``horizon_time`` s (their
        growth up to the terminal node and, with the braking term, its half sample step)."""
        growth = self.growth_time(horizon_time)
        if self.term is not None:
            growth += 0.5 * self.term.braking.sample_dt
        return bool(self.clearance.pair_distances(q, growth).min() >= margin)

    def refresh(self) -> None:
        """Move every compiled node's movers to their observed positions, grown for that node."""
        if not self._compiled or self._frames is None:
            return
        movers, positions = self.observations.movers, self.observations.positions()
        origins = np.einsum("oji,oj->oi", self._frames, positions)  # R_o^T p_o
        for obstacles, growth in self._compiled:
            for o, mover in enumerate(movers):
                obstacles.move(o, origins[o], mover.radius + mover.max_speed * growth)


class MoverCollisionResidual(CollisionResidual):
    """r(x) = scale * the ``rows`` smallest sphere-mover clearances after ``growth_time`` s, ascending."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, clearance: ArmMoverClearance, growth_time: float,
                 scale: float = 1.0, rows: int = 8) -> None:
        super().__init__(state, nu, clearance, scale, rows)
        self.clearance, self.growth_time = clearance, float(growth_time)

    def _version(self) -> int:
        return self.clearance.observations.version

    def _pairs(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not np.all(np.isfinite(q)):  # a diverged iterate: infeasible, and no exception into the solver
            return np.full(self.pairs, UNUSABLE), np.zeros((self.pairs, self.nq))
        return self.clearance.pair_distances_and_jacobians(q, self.growth_time)


class MoverValueResidual(ScalarResidual):
    """r(x) = scale * W(x; start_time) (1 row): the braking certificate against the movers from this node."""

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, term: MoverBrakingTerm, start_time: float,
                 scale: float = 1.0) -> None:
        super().__init__(state, nu, scale)
        self.term, self.start_time = term, float(start_time)

    def _version(self) -> int:
        return self.term.clearance.observations.version

    def value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            return self.term.value_and_gradient(x, self.start_time)
        except SvmpcError:  # a diverged iterate (not finite): infeasible, and no exception into the solver
            return UNUSABLE, np.zeros(x.size)


class MoverMpcController(MpcController):
    """The arm MPC among movers: while a mover is within reach of the arm holding still, a rejected plan is
    not the next warm start; holding still is.

    With a person at the arm no plan exists for many steps (the fallback holds the arm on the braking
    policy).  Each rejected plan warm starts the next solve (``restart_after_rejection`` off, the arm's
    default: CSQP refines it over the next steps); on the Panda among people those plans, refined solve
    after solve against rows no plan can meet, drifted to joint speeds of thousands of rad/s until CSQP's
    step held a NaN, which ends the process from inside its OpenMP loop.  So once the tail is used up, a
    rejected plan is replaced by the plan of holding still where the arm is (gravity torques, the state
    repeated) while that plan itself would break a mover's rows, or when the rejected plan's speeds exceed
    ``DRIFT_FACTOR`` times the limits.
    """

    def step(self, state: Any) -> tuple[np.ndarray, Any]:
        control, record = super().step(state)
        if record.used_fallback and self.fallback.tail_left == 0:
            x = np.asarray(state, dtype=float)
            robot = self.builder.robot
            h, n = self.settings.horizon, robot.nq
            margin = self.builder.margins.collision
            drifted = self._xs is not None and bool(np.any(np.abs(self._xs[:, n:]) > DRIFT_FACTOR * robot.v_max))
            if drifted or not self.builder.movers.hold_clear(x[:n], h * self.settings.time_step, margin):
                self._xs = np.tile(x, (h + 1, 1))
                self._us = np.tile(robot.gravity(x[:n]), (h, 1))
        return control, record


DRIFT_FACTOR = 2.0
