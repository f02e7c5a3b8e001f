"""One shooting node of the MPC of any control-affine system, as a Crocoddyl action model.

x+ = x + dt (f(x) + G(x) u) (one Euler step; its Jacobians from JAX, compiled
to scalar code by :class:`~svmpc.control.node_functions.NodeFunctions`).

Cost: the goal cost :class:`~svmpc.control.task_cost.GoalDistanceCost` on the
system's position axes (and its heading axis, if the task asks for a heading
term), plus the scenario's :class:`~svmpc.scenarios.custom_cost.CustomCost`.

Inequality rows: :func:`svmpc.control.node_rows.node_rows` (their order and bounds).
The scalar parts use math only (a few microseconds per node).
"""

from __future__ import annotations

import math
from typing import Any

import crocoddyl
import numpy as np

from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.node_functions import NodeFunctions
from svmpc.control.node_rows import node_rows, terminal_level_bounds
from svmpc.control.problem_builder import TerminalValueRow
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.systems.jax_system import JaxControlAffineSystem


class SystemActionData(crocoddyl.ActionDataAbstract):
    """Action data with cached views (the Eigen buffers never move) and the last evaluations."""

    def __init__(self, model: "SystemActionModel"):
        crocoddyl.ActionDataAbstract.__init__(self, model)
        n, m = model.state.nx, model.nu
        self.xn = self.xnext
        self.gv = self.g
        # Eigen matrices with one row or column come back 1-D: keep 2-D views of the same buffers
        self.fx = _matrix_view(self.Fx, n, n)
        self.fu = _matrix_view(self.Fu, n, m)
        self.lx = self.Lx
        self.lu = self.Lu
        self.lxx = _matrix_view(self.Lxx, n, n)
        self.luu = _matrix_view(self.Luu, m, m)
        self.lxu = _matrix_view(self.Lxu, n, m)
        gx, gu = self.Gx, self.Gu
        self.gx = gx.reshape(model.ng, n) if gx.ndim == 1 else gx
        self.gu = gu.reshape(model.ng, m) if gu.ndim == 1 else gu
        self.state_key: bytes | None = None  # the state the rows were computed at
        self.calc_key: tuple | None = None  # (x, u, task) of the last complete calc: a repeat is skipped
        self.node_key: bytes | None = None  # the (x, u) the node buffers hold
        self.terminal_cost: tuple | None = None
        if not model.terminal:
            # xnext is written in place; Jacobians and user-cost terms go to scratch, copied in calcDiff
            self.buffers = model.functions.buffers(self.xn)
            self.a_matrix = self.buffers[1].reshape(n, n)
            self.b_matrix = self.buffers[2].reshape(n, m)
        self.obstacle_gradients = np.zeros((len(model.obstacles), 2))
        self.function_gradient = np.zeros(n)
        self.value_gradient = np.zeros(n)
        model.fill_constant_jacobians(self)


def _matrix_view(array: np.ndarray, rows: int, cols: int) -> np.ndarray:
    view = array.reshape(rows, cols)
    assert view.base is not None or view is array, "expected a view of the Eigen buffer"
    return view


class SystemActionModel(crocoddyl.ActionModelAbstract):
    """Node ``index`` of the MPC (the terminal node when ``index == horizon``)."""

    def __init__(
        self,
        system: JaxControlAffineSystem,
        functions: NodeFunctions,
        index: int,
        horizon: int,
        task: GoalDistanceCost,
        scaling: ConstraintScaling,
        *,
        arena: Any = None,
        obstacles: tuple = (),
        failure_function: Any = None,
        control_rows: bool,
        path_rows: bool,
        saturation_rows: bool,
        value_row: TerminalValueRow | None = None,
        path_margin: float = 0.0,
    ):
        n, m = system.state_dim, system.control_dim
        self.system = system
        self._task = task
        self.functions = functions
        self.index = index
        self.terminal = index == horizon
        self.dt = functions.dt
        self.scaling = scaling
        a0, a1 = system.position_axes
        self.axes = (a0, a1, system.heading_axis)
        self.velocity_axes = tuple(getattr(system, "velocity_axes", ()))
        rows = node_rows(system, scaling, terminal=self.terminal, arena=arena, obstacles=obstacles,
                         failure_function=failure_function, control_rows=control_rows, path_rows=path_rows,
                         saturation_rows=saturation_rows, value_row=value_row, path_margin=path_margin)
        names = rows.names
        self._control_rows = rows.control_rows
        self._saturation_row = rows.saturation_row
        self._saturated = rows.saturated
        self._wall_row = rows.wall_row
        self.obstacles = rows.obstacles
        self._obstacle_row = rows.obstacle_row
        self.failure_function = rows.failure_function
        self._function_row = rows.function_row
        self.value_constraint = value_row
        self._value_row = rows.value_row
        crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(n), m, 1, len(names), 0)
        self.node_rows = rows
        self.g_lb, self.g_ub = terminal_level_bounds(rows, value_row.margin) if value_row is not None else (
            rows.lower.copy(), rows.upper.copy())
        self.row_names = names
        self.row_scales = rows.scales.copy()

    def set_value_level(self, level: float) -> None:
        """Demand V_s(x_h) >= level and l(x_h) >= level on this terminal node (:func:`terminal_level_bounds`)."""
        self.g_lb, self.g_ub = terminal_level_bounds(self.node_rows, level)

    @property
    def task(self) -> GoalDistanceCost:
        return self._task

    @task.setter
    def task(self, task: GoalDistanceCost) -> None:
        self._task = task  # a cached calc of the old task no longer matches (calc_key holds the task)

    @property
    def value_row_index(self) -> int:
        """Index of the terminal value row in g, or -1 when there is none."""
        return self._value_row

    def createData(self) -> SystemActionData:
        return SystemActionData(self)

    def fill_constant_jacobians(self, data: SystemActionData) -> None:
        """Rows whose Jacobians never change: controls, saturated axes, walls."""
        if self._control_rows:
            for k in range(self.nu):
                data.gu[k, k] = self.scaling.control
        for k, axis in enumerate(self._saturated):
            data.gx[self._saturation_row + k, axis.state_index] = self.scaling.speed
        if self._wall_row >= 0:
            data.gx[self._wall_row, self.axes[0]] = self.scaling.wall
            data.gx[self._wall_row + 1, self.axes[1]] = self.scaling.wall

    # ------------------------------------------------------------------ scalar parts
    def _goal_cost(self, xl: list[float], running: bool) -> float:
        task = self.task
        a0, a1, ah = self.axes
        goal = task.goal
        ex, ey = xl[a0] - goal[0], xl[a1] - goal[1]
        eps = task.smoothing
        smooth = math.sqrt(ex * ex + ey * ey + eps * eps) - eps
        cost = (task.distance_weight if running else task.terminal_weight) * smooth
        if ah is not None and task.heading_weight > 0.0:
            th = xl[ah]
            cost += task.heading_weight * (smooth + eps + math.cos(th) * ex + math.sin(th) * ey)
        if self.velocity_axes and task.stop_weight > 0.0:
            speed = math.sqrt(sum(xl[a] * xl[a] for a in self.velocity_axes))
            r = task.stop_residual(ex, ey, speed)[0]
            if r > 0.0:
                cost += task.stop_weight * r * r
        return cost

    def _goal_derivatives(self, data: SystemActionData, xl: list[float], running: bool) -> None:
        task = self.task
        a0, a1, ah = self.axes
        ex, ey = xl[a0] - task.goal[0], xl[a1] - task.goal[1]
        eps = task.smoothing
        s = math.sqrt(ex * ex + ey * ey + eps * eps)
        w = task.distance_weight if running else task.terminal_weight
        inv = w / s
        inv3 = inv / (s * s)
        lx, lxx = data.lx, data.lxx
        lx[:] = 0.0
        lxx[:, :] = 0.0
        lx[a0] = ex * inv
        lx[a1] = ey * inv
        lxx[a0, a0] = inv - ex * ex * inv3
        lxx[a0, a1] = lxx[a1, a0] = -ex * ey * inv3
        lxx[a1, a1] = inv - ey * ey * inv3
        if ah is not None and task.heading_weight > 0.0:
            wh = task.heading_weight
            th = xl[ah]
            c, sn = math.cos(th), math.sin(th)
            lx[a0] += wh * (ex / s + c)
            lx[a1] += wh * (ey / s + sn)
            lx[ah] += wh * (-sn * ex + c * ey)
            s3 = s * s * s
            lxx[a0, a0] += wh * (1.0 / s - ex * ex / s3)
            lxx[a0, a1] += wh * (-ex * ey / s3)
            lxx[a1, a0] += wh * (-ex * ey / s3)
            lxx[a1, a1] += wh * (1.0 / s - ey * ey / s3)
            lxx[ah, ah] += wh * max(-(c * ex + sn * ey), 0.0)
        if self.velocity_axes and task.stop_weight > 0.0:
            self._add_stop_derivatives(data, xl, ex, ey)

    def _add_stop_derivatives(self, data: SystemActionData, xl: list[float], ex: float, ey: float) -> None:
        """Exact gradient and Gauss-Newton Hessian of w_s max(0, r)^2 (GoalDistanceCost.stop_residual)."""
        task = self.task
        speed = math.sqrt(sum(xl[a] * xl[a] for a in self.velocity_axes))
        r, r_ex, r_ey, _ = task.stop_residual(ex, ey, speed)
        if r <= 0.0:
            return
        a0, a1, _ = self.axes
        jacobian = {a0: r_ex, a1: r_ey}
        for a in self.velocity_axes:
            jacobian[a] = xl[a] / speed
        w2 = 2.0 * task.stop_weight
        lx, lxx = data.lx, data.lxx
        for i, gi in jacobian.items():
            lx[i] += w2 * r * gi
            for j, gj in jacobian.items():
                lxx[i, j] += w2 * gi * gj

    def _state_rows(self, data: SystemActionData, x: np.ndarray, xl: list[float]) -> None:
        g = data.gv
        row = self._saturation_row
        speed = self.scaling.speed
        for axis in self._saturated:
            g[row] = speed * xl[axis.state_index]
            row += 1
        a0, a1, _ = self.axes
        px, py = xl[a0], xl[a1]
        if self._wall_row >= 0:
            wall = self.scaling.wall
            g[self._wall_row] = wall * px
            g[self._wall_row + 1] = wall * py
        if self.obstacles:
            so = self.scaling.obstacle
            grads = data.obstacle_gradients
            row = self._obstacle_row
            for k, shape in enumerate(self.obstacles):
                d, gxk, gyk = shape.clearance_and_gradient(px, py)
                g[row + k] = so * d
                grads[k, 0] = gxk
                grads[k, 1] = gyk
        if self._function_row >= 0:
            out = self.failure_function(x)  # compiled (l, dl/dx)
            g[self._function_row] = self.scaling.obstacle * float(out[0])
            data.function_gradient[:] = out[1:]
        if self._value_row >= 0:
            value, gradient = self.value_constraint.value_function.value_and_gradient(x, extrapolate=True)
            g[self._value_row] = self.value_constraint.scale * float(value)
            data.value_gradient[:] = gradient

    def _state_row_jacobians(self, data: SystemActionData) -> None:
        gx = data.gx
        if self.obstacles:
            a0, a1, _ = self.axes
            so = self.scaling.obstacle
            grads = data.obstacle_gradients
            row = self._obstacle_row
            for k in range(len(self.obstacles)):
                gx[row + k, a0] = so * grads[k, 0]
                gx[row + k, a1] = so * grads[k, 1]
        if self._function_row >= 0:
            gx[self._function_row, :] = self.scaling.obstacle * data.function_gradient
        if self._value_row >= 0:
            gx[self._value_row, :] = self.value_constraint.scale * data.value_gradient

    # ------------------------------------------------------------------ crocoddyl interface
    def calc(self, data: SystemActionData, x: np.ndarray, u: np.ndarray | None = None) -> None:
        # CSQP evaluates the accepted line-search point again at the start of the next SQP iteration
        # (and the controller's plan check once more): a repeat of the last calc is skipped
        key = x.tobytes()
        calc_key = (key, None if u is None else u.tobytes(), self._task)
        if data.calc_key == calc_key:
            return
        data.calc_key = None
        xl = x.tolist()
        self._state_rows(data, x, xl)
        data.state_key = key
        if self.terminal or u is None:
            cost = self._goal_cost(xl, running=False)
            data.terminal_cost = self.functions.evaluate_terminal(x)
            if data.terminal_cost is not None:
                cost += data.terminal_cost[0]
            data.cost = cost
            data.calc_key = calc_key
            return
        functions = self.functions
        functions.write(x, u, data.buffers)
        data.node_key = key + u.tobytes()
        ul = u.tolist()
        square = 0.0
        for value in ul:
            square += value * value
        cost = self._goal_cost(xl, running=True) + 0.5 * self.task.control_weight * square
        if functions.with_running_cost:
            cost += float(data.buffers[3][0])
        data.cost = cost
        if self._control_rows:
            sc = self.scaling.control
            g = data.gv
            for k, value in enumerate(ul):
                g[k] = sc * value
        data.calc_key = calc_key

    def calcDiff(self, data: SystemActionData, x: np.ndarray, u: np.ndarray | None = None) -> None:
        xl = x.tolist()
        key = x.tobytes()
        if data.state_key != key:  # calcDiff at a point calc did not see: redo the rows
            self._state_rows(data, x, xl)
            data.state_key = key
            data.calc_key = None
        running = not (self.terminal or u is None)
        self._goal_derivatives(data, xl, running)
        if running:
            if data.node_key != key + u.tobytes():
                saved = data.xn.copy()  # keep xnext of the last calc; only the derivatives are needed
                self.functions.write(x, u, data.buffers)
                data.xn[:] = saved
                data.calc_key = None
                data.node_key = key + u.tobytes()
            data.fx[:, :] = data.a_matrix
            data.fu[:, :] = data.b_matrix
            w = self.task.control_weight
            lu, luu = data.lu, data.luu
            for k, value in enumerate(u.tolist()):
                lu[k] = w * value
                luu[k, k] = w
            if self.functions.with_running_cost:
                n, m = self.state.nx, self.nu
                buffers = data.buffers
                data.lx[:] += buffers[4]
                lu[:] += buffers[5]
                data.lxx[:, :] += buffers[6].reshape(n, n)
                luu[:, :] = buffers[7].reshape(m, m) + w * np.eye(m)
                data.lxu[:, :] = buffers[8].reshape(n, m)
        else:
            terminal = self.functions.evaluate_terminal(x)
            if terminal is not None:
                data.lx[:] += terminal[1]
                data.lxx[:, :] += terminal[2]
        self._state_row_jacobians(data)
