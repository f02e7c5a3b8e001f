"""The :class:`~svmpc.control.problem_builder.ProblemBuilder` of any fixed-base arm.

Every node is Crocoddyl's C++ ``DifferentialActionModelFreeFwdDynamics``
(pinocchio ABA, full actuation) integrated by ``IntegratedActionModelEuler``.
Costs: r = phi = ||FK(q) - x_g|| (``ActivationModelSmooth2Norm``, i.e.
sqrt(eps + ||.||^2)) plus small regularisers that keep the QP well posed.
Constraint rows (CSQP inequality rows, ordered by name as Crocoddyl does):

* ``a_acceleration``: a_lo <= ddq <= a_hi (the coffee) at the step's start, nodes 0..h-1;
* ``a_acceleration_end``: the same box on the acceleration at the step's end under the same
  held torque (the plant holds u for the whole step while q and v move), node 0 (the only
  torque the plant applies; later nodes are replanned);
* ``b_torque``: |tau| <= tau_max (CSQP ignores u bounds), nodes 0..h-1;
* ``c_collision``: the K smallest sphere-obstacle signed distances >= 0 (all
  pairs from one vectorised call, then the K closest; K = ``collision_rows``,
  8 by default, or every pair when there are fewer), nodes 1..h-1 and the
  baseline's terminal node (scaled x10).  Every pair >= 0 exactly when the K
  smallest are; the QP sees the K nearest pairs' linearisations;
* ``c_self`` (``[collision] self = true`` only): the same for the arm's own sphere pairs
  (svmpc.geometry.self_collision), the ``self_rows`` nearest (4 by default), on the same nodes;
* ``d_limits``: joint ranges and speed limits, nodes 1..h-1 and the baseline's
  terminal node;
* ``e_value``: V_s(x_h) >= margin on the SV-MPC terminal node (scaled x100).

With moving obstacles (``movers``, a :class:`~svmpc.control.moving_obstacle_rows.MoverRowSet`) the
path nodes also get ``c_collision_movers`` (the nearest sphere-mover clearances, node k against
each mover grown by its speed bound times k dt) and SV-MPC's terminal node ``e_value_movers`` (the
braking certificate against the movers); without them the nodes are exactly as above.

Node 0 has no state rows (CSQP drops their Jacobian there); its acceleration
rows depend on u_0, so they stay.

The rows written in Python here (collision, step-end acceleration, row scaling) have compiled twins
(:mod:`svmpc.control.native_arm_rows`), chosen by ``backend`` as for the planar systems
(:mod:`svmpc.control.node_backend`); the value row stays the value function's own code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import crocoddyl
import numpy as np
import pinocchio as pin

from svmpc.control.node_backend import build_with_backend, check_backend, resolved_backend
from svmpc.control.problem_builder import NodeModels, TerminalValueRow
from svmpc.control.pair_distance_rows import CollisionResidual, ScalarResidual
from svmpc.control.self_collision_rows import DEFAULT_SELF_ROWS, SelfCollisionResidual
from svmpc.errors import ConfigError, StateError
from svmpc.geometry.arm_collision import ArmCollision
from svmpc.safety.value_function import SafetyValueFunction
from svmpc.scenarios.arm_scenario import ArmScenario
from svmpc.scenarios.arm_setup import arm_collision, build_arm
from svmpc.systems.fixed_base_arm import FixedBaseArm


@dataclass(frozen=True)
class ArmGoalTask:
    """r = phi = ||FK(q) - goal|| (smoothed by ``smoothing`` m) plus regularisers, and optionally a pull
    towards a configuration, ``posture_weight`` ||q - posture||^2 (a joint route's carrot; weight 0: none)."""

    goal: tuple[float, float, float]
    smoothing: float = 0.01
    terminal_weight: float = 1.0
    torque_weight: float = 1e-5
    velocity_weight: float = 1e-3
    acceleration_weight: float = 1e-2
    posture: tuple[float, ...] | None = None
    posture_weight: float = 0.0

    def __post_init__(self) -> None:
        if len(self.goal) != 3 or not np.all(np.isfinite(self.goal)):
            raise ConfigError(f"ArmGoalTask.goal: expected 3 finite numbers, got {self.goal!r}")
        if not self.smoothing > 0.0:
            raise ConfigError(f"ArmGoalTask.smoothing must be > 0, got {self.smoothing}")
        if not (np.isfinite(self.posture_weight) and self.posture_weight >= 0.0):
            raise ConfigError(f"ArmGoalTask.posture_weight must be finite and >= 0, got {self.posture_weight}")
        if self.posture is not None and not np.all(np.isfinite(self.posture)):
            raise ConfigError(f"ArmGoalTask.posture: expected finite numbers, got {self.posture!r}")


@dataclass(frozen=True)
class ArmRowScaling:
    """Row multipliers for CSQP conditioning (violations are reported unscaled)."""

    # ~ diag M(q) at the nominal posture: makes the rows' Jacobian in u near identity (the iiwa's figures;
    # other arms take diag M at their scenario's posture, see ArmProblemBuilder.from_scenario)
    acceleration: tuple[float, ...] | float = (1.765, 2.587, 0.494, 0.537, 0.013, 0.009)
    torque: float = 0.1
    collision: float = 10.0
    limits: float = 1.0


@dataclass(frozen=True)
class ArmMargins:
    """Back-offs of the MPC's rows from the true limits (the plant is finer than the Euler model).

    Collision rows require d >= ``collision`` m on the
    ``collision_rows`` closest sphere-obstacle pairs; speed rows |v| <= ``speed_fraction`` v_max;
    acceleration rows use ``acceleration_fraction`` of the box.  Success in the study
    is judged against the true limits.
    """

    collision: float = 0.01
    speed_fraction: float = 0.98
    acceleration_fraction: float = 0.97
    collision_rows: int = 8
    self_rows: int = DEFAULT_SELF_ROWS  # the nearest self pairs per node ([collision] self = true only)
    step_end_nodes: int = 1  # nodes 0..N-1 also bound the acceleration at the step's end (the plant holds u;
    # it applies node 0's torque only, the rest is replanned: on the iiwa, 8 trials, 1 node gave a lower
    # mean cost than all 15, 1.27 against 1.44, both with 0 steps over the box)


class StepEndAcceleration(crocoddyl.ResidualModelAbstract):
    """r(x, u) = ABA(q1, v1, u): the acceleration at the end of the step under the held torque u.

    (q1, v1) is the Euler step of the node (v1 = v + dt a0, q1 = q + dt v1 with a0 = ABA(q, v, u)); its
    derivatives chain pinocchio's ABA derivatives at both ends.
    """

    def __init__(self, state: crocoddyl.StateMultibody, nu: int, robot: FixedBaseArm, dt: float, scale: Any = 1.0):
        n = robot.nq
        crocoddyl.ResidualModelAbstract.__init__(self, state, n, nu, True, True, True)
        self.robot = robot.fresh_copy()
        self.dt = float(dt)
        self.n = n
        self.scale = np.broadcast_to(np.asarray(scale, dtype=float), (n,)).copy()
        self._end = robot.model.createData()

    def calc(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        model, n, dt = self.robot.model, self.n, self.dt
        q, v = x[:n], x[n:]
        a0 = pin.aba(model, self.robot.data, q, v, u)
        v1 = v + dt * a0
        data.r[:] = self.scale * pin.aba(model, self._end, q + dt * v1, v1, u)

    def calcDiff(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        model, n, dt = self.robot.model, self.n, self.dt
        q, v = x[:n], x[n:]
        start, end = self.robot.data, self._end
        pin.computeABADerivatives(model, start, q, v, u)
        a0 = start.ddq.copy()
        a0_q, a0_v, m0_inv = start.ddq_dq.copy(), start.ddq_dv.copy(), _symmetric(start.Minv)
        v1 = v + dt * a0
        q1 = q + dt * v1
        pin.computeABADerivatives(model, end, q1, v1, u)
        a1_q, a1_v, m1_inv = end.ddq_dq, end.ddq_dv, _symmetric(end.Minv)
        eye = np.eye(n)
        v1_q, v1_v, v1_u = dt * a0_q, eye + dt * a0_v, dt * m0_inv
        q1_q, q1_v, q1_u = eye + dt * v1_q, dt * v1_v, dt * v1_u
        rx = np.hstack([a1_q @ q1_q + a1_v @ v1_q, a1_q @ q1_v + a1_v @ v1_v])
        ru = a1_q @ q1_u + a1_v @ v1_u + m1_inv
        data.Rx = self.scale[:, None] * rx
        data.Ru = self.scale[:, None] * ru

    def createData(self, collector: Any) -> Any:
        return crocoddyl.ResidualDataAbstract(self, collector)


def _symmetric(upper: np.ndarray) -> np.ndarray:
    """pinocchio fills only the upper triangle of Minv."""
    return np.triu(upper) + np.triu(upper, 1).T


class ValueResidual(ScalarResidual):
    """r(x) = V_s(x) for any SafetyValueFunction (1 row)."""

    def __init__(
        self, state: crocoddyl.StateMultibody, nu: int, value_function: SafetyValueFunction, scale: float = 1.0
    ):
        super().__init__(state, nu, scale)
        self.value_function = value_function

    def value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        return self.value_function.value_and_gradient(x, extrapolate=True)


class ArmProblemBuilder:
    """Builds an arm's shooting nodes for the baseline MPC and SV-MPC."""

    def __init__(
        self,
        robot: FixedBaseArm,
        collision: ArmCollision,
        acceleration_lower: np.ndarray,
        acceleration_upper: np.ndarray,
        torque_limits: np.ndarray,
        scaling: ArmRowScaling | None = None,
        margins: ArmMargins | None = None,
        plant_substeps: int = 10,
        braking_fraction: float = 1.0,
        backend: str = "auto",
        movers: Any = None,
    ) -> None:
        self.margins = margins or ArmMargins()
        self.movers = movers  # a MoverRowSet (svmpc.control.moving_obstacle_rows): rows against moving obstacles
        self.backend = check_backend(backend)
        self._compiled: Any = None  # the compiled row factory of the last build
        self.plant_substeps = int(plant_substeps)
        self.robot = robot
        self.collision = collision
        self.n = robot.nq
        self.state_dim = 2 * self.n
        self.control_dim = self.n
        self.a_lo = np.asarray(acceleration_lower, dtype=float)
        self.a_hi = np.asarray(acceleration_upper, dtype=float)
        self.tau_max = np.asarray(torque_limits, dtype=float)
        self.braking_fraction = float(braking_fraction)
        self.scaling = scaling or ArmRowScaling()
        self.state = crocoddyl.StateMultibody(robot.model)
        self.actuation = crocoddyl.ActuationModelFull(self.state)

    @classmethod
    def from_scenario(cls, scenario: ArmScenario,
                      robot: FixedBaseArm | None = None, backend: str | None = None,
                      movers: Any = None) -> "ArmProblemBuilder":
        """The builder of an arm scenario (its spheres, obstacles, box and torque limits; its ``[mpc]
        node_backend`` unless ``backend`` is given; ``movers``: a MoverRowSet for its moving obstacles)."""
        from svmpc.safety.model_error import certified_decel_error

        robot = robot or build_arm(scenario)
        # under a stated model error the plant's acceleration may differ from the plan's by the certified
        # error: the rows keep the plan that far inside the box, so the plant's stays in it
        error = certified_decel_error(scenario, robot)
        error = np.zeros(robot.nq) if error is None else error
        return cls(
            robot,
            arm_collision(scenario, robot),
            np.array(scenario.acceleration_lower) + error,
            np.array(scenario.acceleration_upper) - error,
            robot.torque_limits,
            scaling=ArmRowScaling(acceleration=acceleration_row_scale(scenario, robot)),
            plant_substeps=scenario.task.plant_substeps,
            braking_fraction=scenario.braking_fraction,
            backend=backend or scenario.node_backend,
            movers=movers,
        )

    def check_state(self, state: Any) -> np.ndarray:
        return self.robot.check_state(state)

    def tail_control(self, state: np.ndarray, planned: np.ndarray, planned_next: np.ndarray,
                     planned_control: np.ndarray, time_step: float, as_planned: bool = False) -> np.ndarray:
        """A fallback tail step: the zero-order-hold torque realising the plan's mean acceleration of this step
        ((v_next - v) / dt on the Euler model, within the braking share of the box) from the actual state,
        clipped to the torque box.  When the held torque's drift would still leave the acceleration box during
        the step (checked on the model's substeps), the target shrinks towards 0 (x0.75, up to 4 times).

        ``as_planned`` (the state is outside the braking set, where braking is not certified and the plan
        is): the plan's acceleration within the whole box, not cut to the braking share, and shrunk only
        when a shrink keeps the box; when none does (the drift comes from the state, which no target
        undoes), the plan's.  On ``panda_people`` at +/-10 % (trial 267) the shrink that could not keep the
        box cut the target to a third for 14 steps; the arm ended 0.058 m outside the set and braked into a
        static obstacle."""
        n = self.n
        a = (planned_next[n:] - planned[n:]) / time_step
        share = 1.0 if as_planned else self.braking_fraction
        if share < 1.0:
            a = np.clip(a, share * self.a_lo, share * self.a_hi)
        elif as_planned:
            a = np.clip(a, self.a_lo, self.a_hi)
        q, v = state[:n], state[n:]
        first = None
        for _ in range(5):
            tau = np.clip(self.robot.zoh_torque(q, v, a, time_step, self.plant_substeps), -self.tau_max, self.tau_max)
            first = tau if first is None else first
            if self._box_excess(q, v, tau, time_step) <= 0.0:
                return tau
            a = 0.75 * a
        return first if as_planned else tau

    def _box_excess(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, time_step: float) -> float:
        """How far the held torque's acceleration leaves the box over one step of the model's substeps."""
        h = time_step / self.plant_substeps
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        worst = -np.inf
        for _ in range(self.plant_substeps):
            acc = self.robot.forward_dynamics(q, v, tau)
            worst = max(worst, float(np.max(np.maximum(self.a_lo - acc, acc - self.a_hi))))
            v = v + h * acc
            q = q + h * v
        return worst

    def control_lower(self) -> np.ndarray:
        return -self.tau_max

    def control_upper(self) -> np.ndarray:
        return self.tau_max.copy()

    # -- nodes ----------------------------------------------------------------------
    def _costs(self, task: ArmGoalTask, terminal: bool) -> crocoddyl.CostModelSum:
        nu = self.actuation.nu
        costs = crocoddyl.CostModelSum(self.state, nu)
        goal = crocoddyl.ResidualModelFrameTranslation(
            self.state, self.robot.ee_frame_id, np.array(task.goal), nu
        )
        activation = crocoddyl.ActivationModelSmooth2Norm(3, task.smoothing**2)
        weight = task.terminal_weight if terminal else 1.0
        costs.addCost("goal", crocoddyl.CostModelResidual(self.state, activation, goal), weight)
        if not terminal:
            costs.addCost(
                "torque", crocoddyl.CostModelResidual(self.state, crocoddyl.ResidualModelControlGrav(self.state, nu)),
                task.torque_weight,
            )
            costs.addCost(
                "acceleration",
                crocoddyl.CostModelResidual(self.state, crocoddyl.ResidualModelJointAcceleration(self.state, nu)),
                task.acceleration_weight,
            )
        vel_weights = np.concatenate([np.zeros(self.n), np.ones(self.n)])
        costs.addCost(
            "velocity",
            crocoddyl.CostModelResidual(
                self.state,
                crocoddyl.ActivationModelWeightedQuad(vel_weights),
                crocoddyl.ResidualModelState(self.state, np.zeros(self.state_dim), nu),
            ),
            task.velocity_weight,
        )
        costs.addCost("posture", crocoddyl.CostModelResidual(
            self.state, crocoddyl.ActivationModelWeightedQuad(np.concatenate([np.ones(self.n), np.zeros(self.n)])),
            crocoddyl.ResidualModelState(self.state, self._posture_reference(task), nu)), task.posture_weight)
        return costs

    def _posture_reference(self, task: ArmGoalTask) -> np.ndarray:
        """(posture, 0): the state the posture cost pulls q towards (zeros without a posture)."""
        reference = np.zeros(self.state_dim)
        if task.posture is not None:
            if len(task.posture) != self.n:
                raise ConfigError(f"ArmGoalTask.posture: expected {self.n} joint positions, got {len(task.posture)}")
            reference[: self.n] = task.posture
        return reference

    def _scaled(self, inner: Any, scale: Any, nr: int) -> Any:
        """The residual itself when scale == 1 (stays in C++), else scaled (compiled or Python)."""
        if np.all(np.asarray(scale) == 1.0):
            return inner
        if self._compiled is not None:
            return self._compiled.scaled(inner, scale)
        return _Scaled(inner, scale, self.state, self.actuation.nu, nr)

    def _constraints(
        self, control_rows: bool, path_rows: bool, value_row: TerminalValueRow | None, step_end: bool = False,
        node_time: float = 0.0,
    ) -> tuple[crocoddyl.ConstraintModelManager, np.ndarray, np.ndarray]:
        """The node's rows, their scales and their plan-check tolerances (0: the controller's own)."""
        nu = self.actuation.nu
        s = self.scaling
        compiled = self._compiled
        manager = crocoddyl.ConstraintModelManager(self.state, nu)
        scales: list[np.ndarray] = []
        tolerances: list[np.ndarray] = []
        if control_rows:
            acc = crocoddyl.ResidualModelJointAcceleration(self.state, nu)
            manager.addConstraint(
                "a_acceleration",
                crocoddyl.ConstraintModelResidual(
                    self.state, self._scaled(acc, s.acceleration, self.n),
                    np.asarray(s.acceleration) * self.a_lo * self.margins.acceleration_fraction,
                    np.asarray(s.acceleration) * self.a_hi * self.margins.acceleration_fraction,
                ),
            )
            scales.append(self._acceleration_scale())
            tolerances.append(self._acceleration_tolerance())
            if step_end:
                end = (compiled.step_end_acceleration(self.state, nu, self.time_step, self._acceleration_scale())
                       if compiled is not None
                       else StepEndAcceleration(self.state, nu, self.robot, self.time_step, s.acceleration))
                manager.addConstraint(
                    "a_acceleration_end",
                    crocoddyl.ConstraintModelResidual(
                        self.state, end,
                        np.asarray(s.acceleration) * self.a_lo * self.margins.acceleration_fraction,
                        np.asarray(s.acceleration) * self.a_hi * self.margins.acceleration_fraction,
                    ),
                )
                scales.append(self._acceleration_scale())
                tolerances.append(self._acceleration_tolerance())
            tau = crocoddyl.ResidualModelControl(self.state, nu)
            manager.addConstraint(
                "b_torque",
                crocoddyl.ConstraintModelResidual(
                    self.state, self._scaled(tau, s.torque, self.n), -s.torque * self.tau_max,
                    s.torque * self.tau_max,
                ),
            )
            scales.append(np.full(self.n, s.torque))
        if path_rows:
            rows = (compiled.collision(self.state, nu, self.margins.collision_rows, s.collision)
                    if compiled is not None
                    else CollisionResidual(self.state, nu, self.collision, s.collision, self.margins.collision_rows))
            manager.addConstraint(
                "c_collision",
                crocoddyl.ConstraintModelResidual(
                    self.state, rows, np.full(rows.nr, s.collision * self.margins.collision),
                    np.full(rows.nr, np.inf)
                ),
            )
            scales.append(np.full(rows.nr, s.collision))
            if self.movers is not None:  # (rows are ordered by name: c_collision_movers follows c_collision)
                moving = self.movers.path_residual(self.state, nu, node_time, self.margins.collision_rows,
                                                   s.collision, compiled)
                manager.addConstraint("c_collision_movers", crocoddyl.ConstraintModelResidual(
                    self.state, moving, np.full(moving.nr, s.collision * self.margins.collision),
                    np.full(moving.nr, np.inf)))
                scales.append(np.full(moving.nr, s.collision))
            if self.collision.self_collision is not None:
                scales.append(self._self_rows(manager, nu))
            limits = crocoddyl.ResidualModelState(self.state, np.zeros(self.state_dim), nu)
            v_max = self.margins.speed_fraction * self.robot.v_max
            lo = np.concatenate([self.robot.q_lower, -v_max])
            hi = np.concatenate([self.robot.q_upper, v_max])
            manager.addConstraint(
                "d_limits",
                crocoddyl.ConstraintModelResidual(
                    self.state, self._scaled(limits, s.limits, self.state_dim), s.limits * lo,
                    s.limits * hi
                ),
            )
            scales.append(np.full(self.state_dim, s.limits))
        if value_row is not None:
            res = compiled.value_row(self.state, nu, value_row.value_function, value_row.scale) if compiled else None
            if res is None:
                res = ValueResidual(self.state, nu, value_row.value_function, value_row.scale)
            manager.addConstraint(
                "e_value",
                crocoddyl.ConstraintModelResidual(
                    self.state, res,
                    np.full(1, value_row.scale * value_row.margin), np.full(1, np.inf),
                ),
            )
            scales.append(np.full(1, value_row.scale))
            moving = None if self.movers is None else self.movers.value_residual(self.state, nu, node_time,
                                                                                 value_row.scale)
            if moving is not None:  # W(x_h; h dt) >= margin beside V_b(x_h) >= margin (e_value_movers follows)
                manager.addConstraint("e_value_movers", crocoddyl.ConstraintModelResidual(
                    self.state, moving, np.full(1, value_row.scale * value_row.margin), np.full(1, np.inf)))
                scales.append(np.full(1, value_row.scale))
        scale = np.concatenate(scales) if scales else np.zeros(0)
        # the acceleration rows, the only ones with a tolerance of their own, come first (rows are ordered by
        # name); every row after them keeps the controller's (0)
        tolerance = np.concatenate(tolerances) if tolerances else np.zeros(0)
        return manager, scale, np.concatenate([tolerance, np.zeros(scale.size - tolerance.size)])

    def _self_rows(self, manager: crocoddyl.ConstraintModelManager, nu: int) -> np.ndarray:
        """Add ``c_self``: the ``self_rows`` nearest sphere pairs of the arm >= the collision margin (scaled as
        the collision rows); returns the rows' scales."""
        scale, count = self.scaling.collision, self.margins.self_rows
        pairs = self.collision.self_collision
        rows = (self._compiled.self_collision(self.state, nu, count, scale) if self._compiled is not None
                else SelfCollisionResidual(self.state, nu, pairs, scale, count))
        manager.addConstraint("c_self", crocoddyl.ConstraintModelResidual(
            self.state, rows, np.full(rows.nr, scale * self.margins.collision), np.full(rows.nr, np.inf)))
        return np.full(rows.nr, scale)

    def _node(
        self, task: ArmGoalTask, dt: float, terminal: bool, control_rows: bool, path_rows: bool,
        value_row: TerminalValueRow | None, step_end: bool = False, node_time: float = 0.0,
    ) -> tuple[crocoddyl.IntegratedActionModelEuler, np.ndarray, np.ndarray]:
        constraints, scales, tolerances = self._constraints(control_rows, path_rows, value_row, step_end,
                                                            node_time)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            self.state, self.actuation, self._costs(task, terminal), constraints
        )
        model = crocoddyl.IntegratedActionModelEuler(dam, 0.0 if terminal else dt)
        # Constraint bounds are uninitialised until the first calc (stack-facts).
        data = model.createData()
        x = np.zeros(self.state_dim)
        if terminal:
            model.calc(data, x)
        else:
            model.calc(data, x, np.zeros(self.n))
        return model, scales, tolerances

    def build(
        self, task: ArmGoalTask, horizon: int, time_step: float, value_row: TerminalValueRow | None
    ) -> NodeModels:
        """Nodes 0..h-1 and the terminal node (value row for SV-MPC, path rows for the baseline)."""
        if not isinstance(task, ArmGoalTask):
            raise ConfigError(f"the arm MPC needs an ArmGoalTask, got {type(task).__name__}")
        if value_row is not None and value_row.value_function.state_dim != self.state_dim:
            raise StateError(f"value function has state_dim {value_row.value_function.state_dim}, "
                             f"the arm has {self.state_dim}")
        self.time_step = float(time_step)
        self._compiled = self._compiled_rows()
        end = self.margins.step_end_nodes
        nodes = [self._node(task, time_step, False, True, False, None, step_end=end > 0)]
        nodes += [self._node(task, time_step, False, True, True, None, step_end=k < end, node_time=k * time_step)
                  for k in range(1, horizon)]
        terminal = self._node(task, time_step, True, False, value_row is None, value_row,
                              node_time=horizon * time_step)
        return NodeModels(
            running=tuple(m for m, _, _ in nodes),
            terminal=terminal[0],
            row_scales=tuple(s for _, s, _ in nodes) + (terminal[1],),
            row_tolerances=tuple(t for _, _, t in nodes) + (terminal[2],),
        )

    def _compiled_rows(self) -> Any:
        """The compiled row factory (svmpc.control.native_arm_rows), or None for the Python rows."""
        backend = resolved_backend(self.backend)
        if backend == "python":
            return None
        from svmpc.control.native_arm_rows import ArmRowFactory

        return build_with_backend(backend, lambda: ArmRowFactory(self.collision))

    def _acceleration_tolerance(self) -> np.ndarray:
        """The plan check's tolerance on the acceleration rows (rad/s^2, one per joint): half of the rows'
        back-off from the box, so that an accepted plan stays inside the true box with half the back-off
        left for the plant.  The rows are scaled by ~diag M(q), which is ~0.01 on a wrist joint: CSQP's
        few ADMM iterations leave a scaled residual of ~1e-4 there, i.e. 0.01-0.02 rad/s^2, above the
        controller's 5e-3, and a plan that brakes or accelerates on the box was rejected at every step
        (docs/arms.md, "Plans on the acceleration box")."""
        box = np.maximum(np.abs(self.a_lo), np.abs(self.a_hi))
        return 0.5 * (1.0 - self.margins.acceleration_fraction) * box

    def _acceleration_scale(self) -> np.ndarray:
        """The acceleration rows' multipliers, one per joint."""
        return np.broadcast_to(np.asarray(self.scaling.acceleration, dtype=float), (self.n,)).copy()

    @property
    def compiled_rows(self) -> bool:
        """Whether the last :meth:`build` used the compiled rows."""
        return self._compiled is not None

    def set_task(self, models: NodeModels, task: ArmGoalTask) -> None:
        """Move the goal on every node; set the joint-velocity weight, the posture pull and the terminal goal
        weight (the other weights stay as built)."""
        for model in (*models.running, models.terminal):
            costs = model.differential.costs.costs
            costs["goal"].cost.residual.reference = np.array(task.goal)
            costs["velocity"].weight = task.velocity_weight
            costs["posture"].cost.residual.reference = self._posture_reference(task)
            costs["posture"].weight = task.posture_weight
        models.terminal.differential.costs.costs["goal"].weight = task.terminal_weight


class _Scaled(crocoddyl.ResidualModelAbstract):
    """s * r(x, u) for a wrapped residual (row scaling for CSQP)."""

    def __init__(self, inner: Any, scale: Any, state: Any, nu: int, nr: int):
        crocoddyl.ResidualModelAbstract.__init__(self, state, nr, nu, True, True, True)
        self.inner = inner
        self.scale = np.broadcast_to(np.asarray(scale, dtype=float), (nr,)).copy()

    def calc(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:
            self.inner.calc(data.inner, x)
        else:
            self.inner.calc(data.inner, x, u)
        data.r[:] = self.scale * np.asarray(data.inner.r)

    def calcDiff(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
        if u is None:
            self.inner.calcDiff(data.inner, x)
        else:
            self.inner.calcDiff(data.inner, x, u)
        data.Rx = self.scale[:, None] * np.asarray(data.inner.Rx).reshape(self.nr, -1)
        data.Ru = self.scale[:, None] * np.asarray(data.inner.Ru).reshape(self.nr, -1)

    def createData(self, collector: Any) -> Any:
        return _ScaledData(self, collector)


class _ScaledData(crocoddyl.ResidualDataAbstract):
    def __init__(self, model: _Scaled, collector: Any):
        crocoddyl.ResidualDataAbstract.__init__(self, model, collector)
        self.inner = model.inner.createData(collector)


def acceleration_row_scale(scenario: ArmScenario, robot: FixedBaseArm) -> tuple[float, ...]:
    """Row multipliers of the acceleration box: the scenario's ``[mpc] acceleration_row_scale``, else
    diag M(q) at the scenario's posture (so the rows' Jacobian in u is near identity)."""
    if scenario.acceleration_row_scale is not None:
        return tuple(scenario.acceleration_row_scale)
    diag = np.diag(robot.mass_matrix(np.asarray(scenario.initial_states.posture, dtype=float)))
    return tuple(float(d) for d in np.maximum(diag, 1e-3))

