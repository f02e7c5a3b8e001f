"""Finite-difference checks of analytic derivatives, shared by the tests.

Which one to use:

- ``numeric_jacobian(f, x)``: central differences of any function of one vector (scalar output: a
  gradient; array output of shape S: an array of shape S + (n,)). Use it directly when the test's
  assertion is special (a fraction of smooth rows, a kink to skip, a ``pytest.approx``).
- ``check_gradient(f, grad, x, rtol=, atol=)``: asserts that ``grad`` (the analytic gradient or
  Jacobian) matches ``numeric_jacobian(f, x)`` by ``np.testing.assert_allclose``; the usual case.
- ``numeric_pointwise_gradient(f, points)``: for a batched function of N points (``(N, d) -> (N, ...)``),
  the gradient at each point, ``(N, ..., d)``: d calls rather than N * d.
- ``numeric_residual_derivatives(residual, data, x, u)``: Rx, Ru of a Crocoddyl residual model from
  central differences of its ``calc``.
- ``check_action_model(model, x, u, rtol=, atol=)``: the Crocoddyl action model check (the idea of
  Crocoddyl's own ``ActionModelAbstractTestCase``): calcDiff's Fx, Fu, Lx, Lu, Gx, Gu against central
  differences of calc's xnext, cost and g, and its Lxx, Luu, Lxu against central differences of
  calcDiff's Lx, Lu. ``u=None`` is a terminal node: only Lx, Lxx, Gx.

All differences are taken on the model's own state: plain ``x + h e`` and ``a - b`` where the state is
Euclidean (``nx == ndx``: ``StateVector`` and the fixed-base arms with bounded revolute joints that svmpc
uses), ``state.integrate`` / ``state.diff`` otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

STEP = 1e-6
ACTION_FIELDS = ("Fx", "Fu", "Lx", "Lu", "Lxx", "Luu", "Lxu", "Gx", "Gu")
TERMINAL_FIELDS = ("Lx", "Lxx", "Gx")


def numeric_jacobian(f: Callable[[np.ndarray], Any], x: Any, step: float = STEP,
                     indices: Iterable[int] | None = None) -> np.ndarray:
    """Central differences ``(f(x + h e_i) - f(x - h e_i)) / 2h`` over the coordinates ``indices`` (all by
    default), stacked on a last axis: shape ``f(x).shape + (len(indices),)``."""
    x = np.asarray(x, dtype=float)
    columns = range(x.size) if indices is None else list(indices)
    out = []
    for i in columns:
        e = np.zeros(x.size)
        e[i] = 1.0
        e = e.reshape(x.shape)
        plus = np.array(f(x + step * e), dtype=float)  # a copy: f may hand back a buffer it reuses
        out.append((plus - np.array(f(x - step * e), dtype=float)) / (2 * step))
    return np.stack(out, axis=-1)


def check_gradient(f: Callable[[np.ndarray], Any], grad: Any, x: Any, *, rtol: float, atol: float,
                   step: float = STEP, err_msg: str = "") -> np.ndarray:
    """Assert ``grad`` (gradient or Jacobian of ``f`` at ``x``) equals its central differences within
    ``atol + rtol * |numeric|``; returns the numeric one."""
    numeric = numeric_jacobian(f, x, step)
    np.testing.assert_allclose(np.asarray(grad, dtype=float).reshape(numeric.shape), numeric, rtol=rtol, atol=atol,
                               err_msg=err_msg)
    return numeric


def numeric_pointwise_gradient(f: Callable[[np.ndarray], Any], points: Any, step: float = STEP) -> np.ndarray:
    """For ``f`` mapping N points ``(N, d)`` to ``(N, ...)`` row by row: each point's central-difference
    gradient, ``(N, ..., d)``."""
    points = np.asarray(points, dtype=float)
    out = []
    for e in np.eye(points.shape[-1]):
        plus = np.array(f(points + step * e), dtype=float)
        out.append((plus - np.array(f(points - step * e), dtype=float)) / (2 * step))
    return np.stack(out, axis=-1)


def _euclidean(state: Any) -> bool:
    return int(state.nx) == int(state.ndx)


def _perturbed(state: Any, x: np.ndarray, i: int, h: float) -> np.ndarray:
    """``x`` moved by ``h`` along tangent direction ``i``."""
    dx = np.zeros(int(state.ndx))
    dx[i] = h
    if _euclidean(state):
        return x + dx
    return np.asarray(state.integrate(x, dx), dtype=float)


def _central(state: Any, plus: np.ndarray, minus: np.ndarray, at: np.ndarray, h: float) -> np.ndarray:
    """Central difference of state-valued samples, in the tangent space at ``at``."""
    if _euclidean(state):
        return (plus - minus) / (2 * h)
    return (np.asarray(state.diff(at, plus)) - np.asarray(state.diff(at, minus))) / (2 * h)


def numeric_residual_derivatives(residual: Any, data: Any, x: Any, u: Any,
                                 step: float = STEP) -> tuple[np.ndarray, np.ndarray]:
    """(Rx, Ru) of a Crocoddyl residual model, ``(nr, ndx)`` and ``(nr, nu)``, from central differences of
    ``residual.calc(data, x, u)``'s ``data.r`` (``data`` is overwritten)."""
    state = residual.state
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)

    def r(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        residual.calc(data, xx, uu)
        return np.array(data.r, dtype=float).reshape(-1)

    rx = np.stack([(r(_perturbed(state, x, i, step), u) - r(_perturbed(state, x, i, -step), u)) / (2 * step)
                   for i in range(int(state.ndx))], axis=-1)
    ru = numeric_jacobian(lambda uu: r(x, uu), u, step)
    return rx, ru


def _array(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A Crocoddyl data field as an array of ``shape`` (one-row matrices come back 1-D)."""
    return np.array(value, dtype=float).reshape(shape)


def _calc(model: Any, x: np.ndarray, u: np.ndarray | None) -> tuple[np.ndarray, float, np.ndarray]:
    data = model.createData()
    model.calc(data, x, u)
    xnext = _array(data.xnext, (-1,)) if u is not None else np.zeros(model.state.nx)
    return xnext, float(data.cost), _array(data.g, (-1,))


def _gradients(model: Any, x: np.ndarray, u: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    return _array(data.Lx, (-1,)), _array(data.Lu, (-1,))


def analytic_action_derivatives(model: Any, x: Any, u: Any | None) -> dict[str, np.ndarray]:
    """calcDiff's fields after calc at ``(x, u)``, shaped ``(ndx, ndx)``, ``(ndx, nu)``, ``(ng, ndx)``..."""
    n, m, ng = int(model.state.ndx), int(model.nu), int(model.ng)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    shapes = dict(Fx=(n, n), Fu=(n, m), Lx=(n,), Lu=(m,), Lxx=(n, n), Luu=(m, m), Lxu=(n, m), Gx=(ng, n), Gu=(ng, m))
    return {label: _array(getattr(data, label), shape) for label, shape in shapes.items()}


def numeric_action_derivatives(model: Any, x: Any, u: Any | None, step: float = STEP,
                               fields: Sequence[str] = ACTION_FIELDS) -> dict[str, np.ndarray]:
    """Central differences of calc's xnext, cost and g (Fx, Fu, Lx, Lu, Gx, Gu) and of calcDiff's Lx, Lu
    (Lxx, Luu, Lxu), for the labels in ``fields``; the u-columns stay zero when ``u`` is None."""
    state = model.state
    n, m, ng = int(state.ndx), int(model.nu), int(model.ng)
    x = np.asarray(x, dtype=float)
    r = dict(Fx=np.zeros((n, n)), Fu=np.zeros((n, m)), Lx=np.zeros(n), Lu=np.zeros(m), Lxx=np.zeros((n, n)),
             Luu=np.zeros((m, m)), Lxu=np.zeros((n, m)), Gx=np.zeros((ng, n)), Gu=np.zeros((ng, m)))
    first, second = {"Fx", "Fu", "Lx", "Lu", "Gx", "Gu"} & set(fields), {"Lxx", "Luu", "Lxu"} & set(fields)
    xnext0 = _calc(model, x, u)[0] if {"Fx", "Fu"} & first and not _euclidean(state) else None
    for i in range(n):
        xp, xm = _perturbed(state, x, i, step), _perturbed(state, x, i, -step)
        if first & {"Fx", "Lx", "Gx"}:
            (a, ca, ga), (b, cb, gb) = _calc(model, xp, u), _calc(model, xm, u)
            if u is not None:
                r["Fx"][:, i] = _central(state, a, b, xnext0, step)
            r["Lx"][i], r["Gx"][:, i] = (ca - cb) / (2 * step), (ga - gb) / (2 * step)
        if "Lxx" in second:
            r["Lxx"][:, i] = (_gradients(model, xp, u)[0] - _gradients(model, xm, u)[0]) / (2 * step)
    if u is not None:
        u = np.asarray(u, dtype=float)
        for j in range(m):
            e = np.zeros(m)
            e[j] = step
            if first & {"Fu", "Lu", "Gu"}:
                (a, ca, ga), (b, cb, gb) = _calc(model, x, u + e), _calc(model, x, u - e)
                r["Fu"][:, j] = _central(state, a, b, xnext0, step)
                r["Lu"][j], r["Gu"][:, j] = (ca - cb) / (2 * step), (ga - gb) / (2 * step)
            if second & {"Luu", "Lxu"}:
                (lxa, lua), (lxb, lub) = _gradients(model, x, u + e), _gradients(model, x, u - e)
                r["Luu"][:, j] = (lua - lub) / (2 * step)
                r["Lxu"][:, j] = (lxa - lxb) / (2 * step)
    return {label: r[label] for label in fields}


def check_action_model(model: Any, x: Any, u: Any | None, *, rtol: float, atol: float, step: float = STEP,
                       fields: Sequence[str] | None = None, skip: Iterable[str] = (),
                       err_msg: str = "") -> dict[str, np.ndarray]:
    """Assert calcDiff's derivatives at ``(x, u)`` match central differences (``assert_allclose`` of the
    analytic against the numeric, ``atol + rtol * |numeric|``). ``fields`` defaults to every field of a
    running node, or Lx, Lxx, Gx for a terminal one (``u=None``); the Gx, Gu checks are empty when
    ``ng == 0``; ``skip`` drops labels. Returns the analytic fields (for the test's own extra checks)."""
    chosen = [f for f in (fields or (TERMINAL_FIELDS if u is None else ACTION_FIELDS)) if f not in set(skip)]
    analytic = analytic_action_derivatives(model, x, u)
    numeric = numeric_action_derivatives(model, x, u, step, chosen)
    for label in chosen:
        np.testing.assert_allclose(analytic[label], numeric[label], rtol=rtol, atol=atol,
                                   err_msg=f"{err_msg} {label}".strip())
    return analytic
