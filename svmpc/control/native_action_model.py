"""Shooting nodes of a scenario's MPC as compiled Crocoddyl models: no Python per node call.

The same node as :class:`~svmpc.control.system_action_model.SystemActionModel`
(the Euler step of x' = f(x) + G(x) u, the task cost
:class:`~svmpc.control.task_cost.GoalDistanceCost` plus the scenario's custom
cost, the rows of :func:`~svmpc.control.node_rows.node_rows`), written once in
jax.numpy here, traced, translated to C (:mod:`svmpc.systems.c_code`) and run
by the generic C++ model of ``native/native_nodes.cpp``
(:mod:`svmpc.control.native_build`).  The terminal value row is the C++
multilinear interpolation of a :class:`~svmpc.safety.grid_value_function.GridValueFunction`
(the same interpolant as its Python query).  The task's goal and weights are a
parameter vector of the compiled code, so a new task needs no new code.

Derivatives: the dynamics, rows and custom cost use JAX's exact derivatives;
the goal cost passes the same positive semi-definite Hessian approximations as
the Python model (the heading curvature clipped at 0, the stop term in
Gauss-Newton form).
"""

from __future__ import annotations

import functools
import hashlib
import json
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.atomic_files import write_text_atomic
from svmpc.control.constraint_scaling import ConstraintScaling
from svmpc.control.native_build import cache_directory, native_module
from svmpc.control.node_rows import NodeRows, node_rows, terminal_level_bounds
from svmpc.control.problem_builder import NodeModels, TerminalValueRow
from svmpc.control.task_cost import GoalDistanceCost
from svmpc.errors import ConfigError
from svmpc.systems.c_code import build_shared_library, compile_c_function

TASK_PARAMETER_NAMES = ("goal_x", "goal_y", "smoothing", "distance_weight", "terminal_weight", "control_weight",
                        "heading_weight", "stop_weight", "stop_deceleration", "stop_blend_speed")


def task_parameters(task: GoalDistanceCost) -> np.ndarray:
    """The compiled code's parameter vector of a task (order: :data:`TASK_PARAMETER_NAMES`)."""
    return np.array([task.goal[0], task.goal[1], task.smoothing, task.distance_weight, task.terminal_weight,
                     task.control_weight, task.heading_weight, task.stop_weight, task.stop_deceleration,
                     task.stop_blend_speed], dtype=float)


def goal_cost_terms(x: Any, p: Any, *, running: bool, axes: tuple, velocity_axes: tuple) -> tuple[Any, Any, Any]:
    """(cost, d cost/dx, PSD Hessian) of the goal cost at x in jax.numpy (see GoalDistanceCost)."""
    import jax.numpy as jnp

    n = x.shape[0]
    a0, a1, ah = axes
    ex, ey, eps = x[a0] - p[0], x[a1] - p[1], p[2]
    s = jnp.sqrt(ex * ex + ey * ey + eps * eps)
    weight = p[3] if running else p[4]
    cost = weight * (s - eps)
    inv = weight / s
    inv3 = inv / (s * s)
    lx: list[Any] = [0.0] * n
    lxx: list[list[Any]] = [[0.0] * n for _ in range(n)]
    lx[a0], lx[a1] = ex * inv, ey * inv
    lxx[a0][a0] = inv - ex * ex * inv3
    lxx[a0][a1] = lxx[a1][a0] = -ex * ey * inv3
    lxx[a1][a1] = inv - ey * ey * inv3
    if ah is not None:
        wh, th = p[6], x[ah]
        c, sn = jnp.cos(th), jnp.sin(th)
        cost = cost + wh * (s + c * ex + sn * ey)
        lx[a0] = lx[a0] + wh * (ex / s + c)
        lx[a1] = lx[a1] + wh * (ey / s + sn)
        lx[ah] = lx[ah] + wh * (-sn * ex + c * ey)
        s3 = s * s * s
        lxx[a0][a0] = lxx[a0][a0] + wh * (1.0 / s - ex * ex / s3)
        lxx[a0][a1] = lxx[a0][a1] + wh * (-ex * ey / s3)
        lxx[a1][a0] = lxx[a1][a0] + wh * (-ex * ey / s3)
        lxx[a1][a1] = lxx[a1][a1] + wh * (1.0 / s - ey * ey / s3)
        lxx[ah][ah] = lxx[ah][ah] + wh * jnp.maximum(-(c * ex + sn * ey), 0.0)
    if velocity_axes:
        ws, decel, blend = p[7], p[8], p[9]
        speed = jnp.sqrt(sum(x[a] * x[a] for a in velocity_axes))
        inner = jnp.sqrt(2.0 * decel * (s - eps) + blend * blend)
        slope = decel / (inner * s)
        r = speed - (inner - blend)
        active = r > 0.0
        jacobian = {a0: -slope * ex, a1: -slope * ey}
        for a in velocity_axes:
            jacobian[a] = x[a] / speed
        cost = cost + jnp.where(active, ws * r * r, 0.0)
        w2 = 2.0 * ws
        for i, gi in jacobian.items():
            lx[i] = lx[i] + jnp.where(active, w2 * r * gi, 0.0)
            for j, gj in jacobian.items():
                lxx[i][j] = lxx[i][j] + jnp.where(active, w2 * gi * gj, 0.0)
    gradient = jnp.stack([jnp.asarray(v, dtype=x.dtype) for v in lx])
    hessian = jnp.stack([jnp.stack([jnp.asarray(v, dtype=x.dtype) for v in row]) for row in lxx])
    return cost, gradient, hessian


@dataclass(frozen=True, eq=False)
class NodeSpec:
    """What a compiled node computes (one C function per distinct :attr:`key` of a problem)."""

    terminal: bool
    rows: NodeRows

    @property
    def key(self) -> tuple:
        return (self.terminal, self.rows.names)


def node_rows_function(system: Any, scaling: ConstraintScaling, rows: NodeRows, failure_jax: Any) -> Any:
    """(x, u) -> the node's rows before the value row, in jax.numpy (u unused on the terminal node)."""
    import jax.numpy as jnp

    a0, a1 = system.position_axes

    def evaluate(x, u):
        parts = []
        if rows.control_rows:
            parts.append(scaling.control * u)
        for axis in rows.saturated:
            parts.append(scaling.speed * x[axis.state_index][None])
        if rows.wall_row >= 0:
            parts.append(scaling.wall * jnp.stack([x[a0], x[a1]]))
        for shape in rows.obstacles:
            parts.append(scaling.obstacle * jnp.reshape(shape.clearance(jnp.stack([x[a0], x[a1]]), xp=jnp), (1,)))
        if rows.failure_function is not None:
            parts.append(scaling.obstacle * jnp.reshape(failure_jax(x), (1,)))
        return jnp.concatenate(parts) if parts else jnp.zeros(0, dtype=x.dtype)

    return evaluate


def node_function(system: Any, time_step: float, cost: Any, scaling: ConstraintScaling, spec: NodeSpec,
                  failure_jax: Any) -> tuple[Any, list[np.ndarray]]:
    """The node's numbers as one jax.numpy function and its example inputs (layout: ``native/native_nodes.cpp``)."""
    import jax
    import jax.numpy as jnp

    n, m = system.state_dim, system.control_dim
    a0, a1 = system.position_axes
    axes = (a0, a1, system.heading_axis)
    velocity_axes = tuple(getattr(system, "velocity_axes", ()))
    rows_of = node_rows_function(system, scaling, spec.rows, failure_jax)
    x0 = (system.state_lower + system.state_upper) / 2.0
    u0 = (system.control_lower + system.control_upper) / 2.0
    p0 = task_parameters(GoalDistanceCost(goal=(0.3, -0.2)))
    if spec.terminal:
        terminal = cost.terminal if cost is not None else None

        def terminal_node(x, p):
            c, lx, lxx = goal_cost_terms(x, p, running=False, axes=axes, velocity_axes=velocity_axes)
            if terminal is not None:
                c = c + terminal(x)
                lx = lx + jax.grad(terminal)(x)
                lxx = lxx + jax.hessian(terminal)(x)
            u = jnp.zeros(m, dtype=x.dtype)
            g = rows_of(x, u)
            gx = jax.jacfwd(rows_of, argnums=0)(x, u).reshape(g.shape[0], n)
            return jnp.reshape(c, (1,)), lx, lxx.reshape(-1), g, gx.reshape(-1)

        return terminal_node, [x0, p0]
    single, _ = system.euler_functions()
    running = cost.running if cost is not None else None
    dt = float(time_step)

    def running_node(x, u, p):
        xnext, a, b = single(x, u, dt)
        c, lx, lxx = goal_cost_terms(x, p, running=True, axes=axes, velocity_axes=velocity_axes)
        wu = p[5]
        c = c + 0.5 * wu * jnp.dot(u, u)
        lu = wu * u
        luu = wu * jnp.eye(m, dtype=x.dtype)
        lxu = jnp.zeros((n, m), dtype=x.dtype)
        if running is not None:
            c = c + running(x, u)
            cx, cu = jax.grad(running, argnums=(0, 1))(x, u)
            (hxx, hxu), (_, huu) = jax.hessian(running, argnums=(0, 1))(x, u)
            lx, lu, lxx, luu, lxu = lx + cx, lu + cu, lxx + hxx, luu + huu, lxu + hxu
        g = rows_of(x, u)
        gx = jax.jacfwd(rows_of, argnums=0)(x, u).reshape(g.shape[0], n)
        gu = jax.jacfwd(rows_of, argnums=1)(x, u).reshape(g.shape[0], m)
        return (xnext, a.reshape(-1), b.reshape(-1), jnp.reshape(c, (1,)), lx, lu, lxx.reshape(-1),
                luu.reshape(-1), lxu.reshape(-1), g, gx.reshape(-1), gu.reshape(-1))

    return running_node, [x0, u0, p0]


class NativeNodes:
    """Compiled node functions of one problem: one shared library, one C function per node spec.

    The translation to C (a few seconds in a fresh process) is cached on disk by a hash of the
    traced functions (their jaxprs and captured constants) and of the translator's source, so a
    later process with the same problem only traces (milliseconds) and loads the library.
    """

    def __init__(self, system: Any, time_step: float, cost: Any, scaling: ConstraintScaling,
                 specs: list[NodeSpec], failure_jax: Any = None):
        self.module = native_module()
        unique: dict[tuple, NodeSpec] = {}
        for spec in specs:
            unique.setdefault(spec.key, spec)
        functions = {key: node_function(system, time_step, cost, scaling, spec, failure_jax)
                     for key, spec in unique.items()}
        directory = cache_directory() / "nodes"
        index = directory / f"problem-{_trace_digest(list(functions.values()))}.json"
        cached = _cached_library(index)
        if cached is not None and len(cached[1]) == len(functions):
            path, names = cached
        else:
            compiled = [compile_c_function(function, examples, f"node{k}", check=False)
                        for k, (function, examples) in enumerate(functions.values())]
            path = build_shared_library(compiled, directory)
            names = [c.name for c in compiled]
            write_text_atomic(index, json.dumps({"library": path.name, "symbols": names}))
        self.symbols = dict(zip(functions, names))
        self.library = self.module.NodeLibrary(str(path))

    def symbol(self, spec: NodeSpec) -> str:
        return self.symbols[spec.key]


@functools.lru_cache(maxsize=1)
def _translator_sources() -> str:
    from svmpc.systems import c_code, scalar_code

    return "".join(Path(module.__file__).read_text() for module in (c_code, scalar_code))


def _trace_digest(functions: list[tuple[Any, list[np.ndarray]]]) -> str:
    """A hash of what the generated C computes: every function's jaxpr and constants, the translator."""
    import jax

    digest = hashlib.sha256(_translator_sources().encode())
    digest.update(jax.__version__.encode())
    with jax.enable_x64(True):
        for function, examples in functions:
            closed = jax.make_jaxpr(function)(*examples)
            digest.update(str(closed.jaxpr).encode())
            for const in closed.consts:
                digest.update(np.asarray(const).tobytes())
            digest.update(repr([e.shape for e in examples]).encode())
    return digest.hexdigest()[:20]


def _cached_library(index: Path) -> tuple[Path, list[str]] | None:
    """(library path, symbols) of a cached problem library, or None when absent or unreadable."""
    try:
        record = json.loads(index.read_text())
        library = index.parent / record["library"]
        if not library.exists():
            return None
        return library, [str(name) for name in record["symbols"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None


_GRID_VALUES: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()


def native_grid_value(value_function: Any) -> Any:
    """The C++ interpolant of a grid value function (built once per value function object)."""
    from svmpc.safety.grid_value_function import GridValueFunction

    if not isinstance(value_function, GridValueFunction):
        raise ConfigError(f"the native node backend needs a grid value function, got {type(value_function).__name__}")
    grid = _GRID_VALUES.get(value_function)
    if grid is None:
        spec = value_function.spec
        grid = native_module().GridValue(
            np.ascontiguousarray(value_function.values, dtype=float).reshape(-1), [int(s) for s in spec.shape],
            [float(v) for v in spec.lower], [float(h) for h in spec.spacings], [bool(p) for p in spec.periodic])
        _GRID_VALUES[value_function] = grid
    return grid


_MODEL_CLASS: Any = None


def native_model_class() -> type:
    """The Python face of the compiled node (row names and scales, the swappable task)."""
    global _MODEL_CLASS
    if _MODEL_CLASS is not None:
        return _MODEL_CLASS
    base = native_module().NativeNodeModel

    class NativeActionModel(base):  # type: ignore[misc, valid-type]
        """One compiled shooting node (``index == horizon``: the terminal node)."""

        def __init__(self, nodes: NativeNodes, spec: NodeSpec, system: Any, task: GoalDistanceCost,
                     value_row: TerminalValueRow | None):
            grid = native_grid_value(value_row.value_function) if value_row is not None else None
            scale = value_row.scale if value_row is not None else 1.0
            code_rows = len(spec.rows.names) - (1 if value_row is not None else 0)
            base.__init__(self, nodes.library, nodes.symbol(spec), system.state_dim, system.control_dim,
                          spec.terminal, code_rows, task_parameters(task), grid, scale)
            self.node_rows = spec.rows
            self.g_lb, self.g_ub = (terminal_level_bounds(spec.rows, value_row.margin) if value_row is not None
                                    else (spec.rows.lower, spec.rows.upper))
            self.row_names = spec.rows.names
            self.row_scales = spec.rows.scales.copy()
            self.terminal = spec.terminal
            self.value_constraint = value_row
            self._task = task

        def set_value_level(self, level: float) -> None:
            """Demand V_s(x_h) >= level and l(x_h) >= level on this terminal node (terminal_level_bounds)."""
            self.g_lb, self.g_ub = terminal_level_bounds(self.node_rows, level)

        def calc(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:
            """Python-side calls (the solvers call the C++ model directly); u = None: terminal-style."""
            if u is None:
                base.calc(self, data, x)
            else:
                base.calc(self, data, x, u)

        def calcDiff(self, data: Any, x: np.ndarray, u: np.ndarray | None = None) -> None:  # noqa: N802
            if u is None:
                base.calcDiff(self, data, x)
            else:
                base.calcDiff(self, data, x, u)

        @property
        def task(self) -> GoalDistanceCost:
            return self._task

        @task.setter
        def task(self, task: GoalDistanceCost) -> None:
            self.set_parameters(task_parameters(task))
            self._task = task

        @property
        def value_row_index(self) -> int:
            """Index of the terminal value row in g, or -1 when there is none."""
            return len(self.row_names) - 1 if self.value_constraint is not None else -1

    _MODEL_CLASS = NativeActionModel
    return NativeActionModel


_NODES: dict[tuple, tuple[NativeNodes, Any]] = {}


def build_native_models(system: Any, time_step: float, cost: Any, scaling: ConstraintScaling,
                        task: GoalDistanceCost, horizon: int, value_row: TerminalValueRow | None, *,
                        arena: Any, obstacles: tuple, failure_jax: Any, path_rows: bool,
                        path_margin: float) -> NodeModels:
    """The compiled nodes 0..h of one MPC (node layout: :mod:`svmpc.control.problem_builder`).

    Raises :class:`~svmpc.systems.c_code.NativeBuildError` (no compiler, missing headers),
    :class:`~svmpc.systems.scalar_code.UnsupportedTrace` (a function the C translator cannot
    write) or :class:`~svmpc.errors.ConfigError` (a value function that is not a grid).
    """
    native_module()  # NativeBuildError here, before any tracing, where the extension cannot be built
    if value_row is not None:
        native_grid_value(value_row.value_function)  # a non-grid value is refused before any compiling

    def spec(index: int, path: bool, value: TerminalValueRow | None = None) -> NodeSpec:
        rows = node_rows(system, scaling, terminal=index == horizon, arena=arena, obstacles=obstacles,
                         failure_function=failure_jax, control_rows=index < horizon, path_rows=path,
                         saturation_rows=index > 0, value_row=value, path_margin=path_margin)
        return NodeSpec(index == horizon, rows)

    specs = [spec(k, path_rows and k > 0) for k in range(horizon)]
    specs.append(spec(horizon, path_rows, value_row))  # SV-MPC's terminal: l rows beside V (node_rows)
    key = (system.dynamics_fingerprint(), system.name, float(time_step), id(cost), repr(scaling), repr(arena),
           repr(obstacles), id(failure_jax), float(path_margin), tuple(sorted({s.key for s in specs})))
    if key not in _NODES:
        _NODES[key] = (NativeNodes(system, time_step, cost, scaling, specs, failure_jax), (cost, failure_jax))
    nodes = _NODES[key][0]
    model = native_model_class()
    running = tuple(model(nodes, s, system, task, None) for s in specs[:-1])
    terminal = model(nodes, specs[-1], system, task, value_row)
    scales = tuple(m.row_scales for m in running) + (terminal.row_scales,)
    return NodeModels(running=running, terminal=terminal, row_scales=scales)


def native_rollout(models: NodeModels, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """The compiled model's states from x0 under ``controls`` (its Euler steps)."""
    states = [np.asarray(x0, dtype=float)]
    for model, u in zip(models.running, controls):
        data = model.createData()
        model.calc(data, states[-1], np.asarray(u, dtype=float))
        states.append(np.array(data.xnext))
    return np.array(states)
