"""The Dubins car as a discrete-time Crocoddyl action model with analytic derivatives.

x = (px, py, theta, v), u = (turn rate, acceleration).  One explicit Euler step
of length dt:

    px+ = px + dt v cos(theta),  py+ = py + dt v sin(theta),
    theta+ = theta + dt u1,      v+ = v + dt u2.

Cost: :class:`svmpc.control.task_cost.GoalDistanceCost` (read at every call,
so the task can be swapped).  Inequality rows g(x, u) in [g_lb, g_ub], each
multiplied by its scale (see :mod:`svmpc.control.constraint_scaling`), in the
order: controls (2) | speed (1) | walls x, y (2) | obstacles (n) | value (1),
each family present or not depending on the node.  Everything is written with
scalar math and cached numpy views of the data (about 5-10 us per call).
"""

from __future__ import annotations

import math
import crocoddyl
import numpy as np

from svmpc.config.dubins_scenario import CircleObstacle, VehicleConfig, ArenaConfig
from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.task_cost import GoalDistanceCost

_TWO_PI = 2.0 * math.pi


class DubinsActionData(crocoddyl.ActionDataAbstract):
    """Action data with cached views (the Eigen buffers never move) and the last value query."""

    def __init__(self, model: "DubinsActionModel"):
        crocoddyl.ActionDataAbstract.__init__(self, model)
        self.fx = self.Fx
        self.lx = self.Lx
        self.lxx = self.Lxx
        self.lu = self.Lu
        self.luu = self.Luu
        self.xn = self.xnext
        self.gv = self.g
        gx, gu = self.Gx, self.Gu
        self.gx = gx.reshape(model.ng, model.state.nx) if gx.ndim == 1 else gx
        self.gu = gu.reshape(model.ng, model.nu) if gu.ndim == 1 else gu
        self.value_at: tuple[float, float, float, float] | None = None
        self.value_gradient = np.zeros(4)
        self.value = 0.0
        for i in range(4):
            self.fx[i, i] = 1.0
        model.fill_constant_jacobians(self)


class DubinsActionModel(crocoddyl.ActionModelAbstract):
    """One shooting node of the Dubins MPC (running when ``terminal`` is False)."""

    def __init__(
        self,
        vehicle: VehicleConfig,
        arena: ArenaConfig,
        obstacles: tuple[CircleObstacle, ...],
        task: GoalDistanceCost,
        time_step: float,
        scaling: ConstraintScaling,
        *,
        terminal: bool,
        control_rows: bool,
        path_rows: bool,
        speed_rows: bool,
        value_row: TerminalValueRow | None = None,
        path_margin: float = 0.0,
    ):
        names: list[str] = []
        scales: list[float] = []
        lower: list[float] = []
        upper: list[float] = []
        if control_rows:
            for name, bound in (("turn_rate", vehicle.max_turn_rate), ("acceleration", vehicle.max_acceleration)):
                names.append(name)
                scales.append(scaling.control)
                lower.append(-bound * scaling.control)
                upper.append(bound * scaling.control)
        self._speed_row = len(names) if speed_rows else -1
        if speed_rows:
            names.append("speed")
            scales.append(scaling.speed)
            lower.append(vehicle.min_speed * scaling.speed)
            upper.append(vehicle.max_speed * scaling.speed)
        self._wall_row = len(names) if path_rows else -1
        self._obstacle_row = -1
        if path_rows:
            names += ["wall_x", "wall_y"]
            scales += [scaling.wall, scaling.wall]
            m = path_margin
            lower += [(arena.x_min + m) * scaling.wall, (arena.y_min + m) * scaling.wall]
            upper += [(arena.x_max - m) * scaling.wall, (arena.y_max - m) * scaling.wall]
            self._obstacle_row = len(names)
            for index, _ in enumerate(obstacles):
                names.append(f"obstacle_{index}")
                scales.append(scaling.obstacle)
                lower.append(path_margin * scaling.obstacle)
                upper.append(math.inf)
        self._value_row = len(names) if value_row is not None else -1
        if value_row is not None:
            names.append("value")
            scales.append(value_row.scale)
            lower.append(value_row.margin * value_row.scale)
            upper.append(math.inf)
        crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(4), 2, 1, len(names), 0)
        self.g_lb = np.array(lower, dtype=float)
        self.g_ub = np.array(upper, dtype=float)
        self.row_names = tuple(names)
        self.row_scales = np.array(scales, dtype=float)
        self.task = task
        self.dt = float(time_step)
        self.terminal = terminal
        self.value_constraint = value_row
        self._obstacles = tuple((o.center[0], o.center[1], o.radius) for o in obstacles) if path_rows else ()
        self._scaling = scaling
        self._control_rows = control_rows

    @property
    def value_row_index(self) -> int:
        """Index of the terminal value row in g, or -1 when there is none."""
        return self._value_row

    def createData(self) -> DubinsActionData:
        return DubinsActionData(self)

    def fill_constant_jacobians(self, data: DubinsActionData) -> None:
        """Rows whose Jacobians never change (controls, speed, walls) and Fu."""
        dt = self.dt
        data.Fu[2, 0] = dt
        data.Fu[3, 1] = dt
        if self._control_rows:
            data.gu[0, 0] = self._scaling.control
            data.gu[1, 1] = self._scaling.control
        if self._speed_row >= 0:
            data.gx[self._speed_row, 3] = self._scaling.speed
        if self._wall_row >= 0:
            data.gx[self._wall_row, 0] = self._scaling.wall
            data.gx[self._wall_row + 1, 1] = self._scaling.wall

    # -- helpers -------------------------------------------------------------------------
    def _query_value(self, data: DubinsActionData, px: float, py: float, th: float, v: float) -> None:
        key = (px, py, th, v)
        if data.value_at == key:
            return
        wrapped = (th + math.pi) % _TWO_PI - math.pi
        value, gradient = self.value_constraint.value_function.value_and_gradient(
            np.array((px, py, wrapped, v)), extrapolate=True
        )
        data.value = float(value)
        data.value_gradient[:] = gradient
        data.value_at = key

    @staticmethod
    def _add_heading_derivatives(
        data: DubinsActionData, ex: float, ey: float, th: float, s: float, weight: float
    ) -> None:
        """Gradient and PSD Hessian approximation of w (s + cos(th) ex + sin(th) ey)."""
        c, sn = math.cos(th), math.sin(th)
        lx, lxx = data.lx, data.lxx
        lx[0] += weight * (ex / s + c)
        lx[1] += weight * (ey / s + sn)
        lx[2] += weight * (-sn * ex + c * ey)
        s3 = s * s * s
        lxx[0, 0] += weight * (1.0 / s - ex * ex / s3)
        lxx[0, 1] += weight * (-ex * ey / s3)
        lxx[1, 0] += weight * (-ex * ey / s3)
        lxx[1, 1] += weight * (1.0 / s - ey * ey / s3)
        lxx[2, 2] += weight * max(-(c * ex + sn * ey), 0.0)

    @staticmethod
    def _add_stop_derivatives(data: DubinsActionData, task, ex: float, ey: float, v: float) -> None:
        """Gradient and Gauss-Newton Hessian of w_s max(0, r)^2 (GoalDistanceCost.stop_residual)."""
        r, r_ex, r_ey, _ = task.stop_residual(ex, ey, abs(v))
        if r <= 0.0:
            return
        jacobian = ((0, r_ex), (1, r_ey), (3, 1.0 if v >= 0.0 else -1.0))
        w2 = 2.0 * task.stop_weight
        lx, lxx = data.lx, data.lxx
        for i, gi in jacobian:
            lx[i] += w2 * r * gi
            for j, gj in jacobian:
                lxx[i, j] += w2 * gi * gj

    # -- crocoddyl interface -------------------------------------------------------------
    def calc(self, data: DubinsActionData, x: np.ndarray, u: np.ndarray | None = None) -> None:
        px, py, th, v = x[0], x[1], x[2], x[3]
        task = self.task
        ex, ey = px - task.goal[0], py - task.goal[1]
        eps = task.smoothing
        smooth = math.sqrt(ex * ex + ey * ey + eps * eps) - eps
        heading = 0.0
        if task.heading_weight > 0.0:
            heading = task.heading_weight * (smooth + eps + math.cos(th) * ex + math.sin(th) * ey)
        if task.stop_weight > 0.0:
            r = task.stop_residual(ex, ey, abs(v))[0]
            heading += task.stop_weight * r * r if r > 0.0 else 0.0  # arrive at rest (GoalDistanceCost)
        g = data.gv
        if self.terminal or u is None:
            data.cost = task.terminal_weight * smooth + heading
        else:
            u1, u2 = u[0], u[1]
            dt = self.dt
            xn = data.xn
            xn[0] = px + dt * v * math.cos(th)
            xn[1] = py + dt * v * math.sin(th)
            xn[2] = th + dt * u1
            xn[3] = v + dt * u2
            data.cost = (task.distance_weight * smooth + heading
                         + 0.5 * task.control_weight * (u1 * u1 + u2 * u2))
            if self._control_rows:
                sc = self._scaling.control
                g[0] = sc * u1
                g[1] = sc * u2
        if self._speed_row >= 0:
            g[self._speed_row] = self._scaling.speed * v
        if self._wall_row >= 0:
            g[self._wall_row] = self._scaling.wall * px
            g[self._wall_row + 1] = self._scaling.wall * py
            so = self._scaling.obstacle
            row = self._obstacle_row
            for cx, cy, radius in self._obstacles:
                g[row] = so * (math.hypot(px - cx, py - cy) - radius)
                row += 1
        if self._value_row >= 0:
            self._query_value(data, px, py, th, v)
            g[self._value_row] = self.value_constraint.scale * data.value

    def calcDiff(self, data: DubinsActionData, x: np.ndarray, u: np.ndarray | None = None) -> None:
        px, py, th, v = x[0], x[1], x[2], x[3]
        task = self.task
        ex, ey = px - task.goal[0], py - task.goal[1]
        eps = task.smoothing
        s = math.sqrt(ex * ex + ey * ey + eps * eps)
        running = not (self.terminal or u is None)
        w = task.distance_weight if running else task.terminal_weight
        inv = w / s
        inv3 = inv / (s * s)
        lx, lxx = data.lx, data.lxx
        lx[0] = ex * inv
        lx[1] = ey * inv
        lxx[0, 0] = inv - ex * ex * inv3
        lxx[0, 1] = lxx[1, 0] = -ex * ey * inv3
        lxx[1, 1] = inv - ey * ey * inv3
        lx[2] = 0.0
        lxx[2, 2] = 0.0
        lx[3] = 0.0
        lxx[3, 3] = lxx[0, 3] = lxx[3, 0] = lxx[1, 3] = lxx[3, 1] = 0.0
        if task.heading_weight > 0.0:
            self._add_heading_derivatives(data, ex, ey, th, s, task.heading_weight)
        if task.stop_weight > 0.0:
            self._add_stop_derivatives(data, task, ex, ey, v)
        if running:
            dt = self.dt
            c, sn = math.cos(th), math.sin(th)
            fx = data.fx
            fx[0, 2] = -dt * v * sn
            fx[0, 3] = dt * c
            fx[1, 2] = dt * v * c
            fx[1, 3] = dt * sn
            wu = task.control_weight
            data.lu[0] = wu * u[0]
            data.lu[1] = wu * u[1]
            data.luu[0, 0] = wu
            data.luu[1, 1] = wu
        gx = data.gx
        if self._obstacle_row >= 0:
            so = self._scaling.obstacle
            row = self._obstacle_row
            for cx, cy, _ in self._obstacles:
                dx, dy = px - cx, py - cy
                dist = math.hypot(dx, dy)
                if dist > 1e-12:
                    gx[row, 0] = so * dx / dist
                    gx[row, 1] = so * dy / dist
                row += 1
        if self._value_row >= 0:
            self._query_value(data, px, py, th, v)
            sv = self.value_constraint.scale
            grad = data.value_gradient
            row = self._value_row
            gx[row, 0] = sv * grad[0]
            gx[row, 1] = sv * grad[1]
            gx[row, 2] = sv * grad[2]
            gx[row, 3] = sv * grad[3]

