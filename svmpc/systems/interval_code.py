"""Interval arithmetic over a traced jax.numpy function: sound bounds of f over boxes, for batches of boxes.

:mod:`svmpc.systems.scalar_code` traces a function once (``jax.make_jaxpr``, float64), folds its
constants and writes it as straight-line code over scalars.  This module runs the same translation
with an *interval dialect*: every scalar becomes an :class:`Interval` whose ends are numpy arrays
(one entry per box of a batch), and every operation returns an interval that contains the
operation's value at every point of its operands' intervals.

Soundness rules:

* ``+ - * /`` take the hull of the end-point results; a divisor whose interval holds 0 gives
  (-inf, inf).  ``sin``/``cos`` include +-1 where the interval holds a crest, ``tan`` is unbounded
  across a pole, the monotone functions (exp, log, sqrt, tanh, atan, ...) map the ends, ``abs``,
  ``cosh`` and even powers include their minimum.  A function outside its real domain (sqrt or log
  of a negative number, asin beyond +-1) gives (-inf, inf): no finite bound is claimed.
* Round-off: every result is widened outward by 2^-50 of its magnitude (4 units in the last place)
  plus 1e-300.  IEEE arithmetic rounds each of + - * / to within half an ulp and the C library's
  sin, cos, exp, log... are within one ulp, so the widened interval contains the real-number
  result of each operation on the float constants of the trace.
* Comparisons give a three-valued answer (surely true, surely false, either); ``jnp.where`` on an
  undecided predicate takes the hull of both branches.

Anything the translation does not know raises :class:`~svmpc.systems.scalar_code.UnsupportedTrace`
(``rem``, ``nextafter``, loops, gathers...): no bound is better than a wrong one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from svmpc.systems.scalar_code import UnsupportedTrace, _Dialect, _Emitter, _text, _translate

_RELATIVE = 2.0 ** -50  # outward widening of every result: 4 ulp of its magnitude
_ABSOLUTE = 1e-300
_ANGLE_SLACK = 1e-12  # a crest of sin/cos this close to an interval's end counts as inside (only widens)
_INF = math.inf


def _down(x: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        out = x - (np.abs(x) * _RELATIVE + _ABSOLUTE)
    return np.where(np.isnan(out), -_INF, out)


def _up(x: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        out = x + (np.abs(x) * _RELATIVE + _ABSOLUTE)
    return np.where(np.isnan(out), _INF, out)


class Interval:
    """[lo, hi] elementwise: ``lo`` and ``hi`` are float arrays of one shape (a batch of intervals)."""

    __slots__ = ("lo", "hi")
    __array_ufunc__ = None  # numpy scalars and arrays defer to Interval's reflected operators

    def __init__(self, lo: Any, hi: Any = None):
        lo = np.asarray(lo, dtype=float)
        hi = lo if hi is None else np.asarray(hi, dtype=float)
        self.lo, self.hi = np.broadcast_arrays(lo, hi)

    @staticmethod
    def widened(lo: np.ndarray, hi: np.ndarray) -> "Interval":
        """[lo, hi] rounded outward (the result of an operation)."""
        return Interval(_down(np.asarray(lo, dtype=float)), _up(np.asarray(hi, dtype=float)))

    @property
    def width(self) -> np.ndarray:
        return self.hi - self.lo

    def contains(self, x: Any) -> np.ndarray:
        """Whether each entry of ``x`` lies in its interval."""
        x = np.asarray(x, dtype=float)
        return (self.lo <= x) & (x <= self.hi)

    def hull(self, other: "Interval | float") -> "Interval":
        other = _as_interval(other)
        return Interval(np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi))

    def __repr__(self) -> str:
        return f"Interval({self.lo!r}, {self.hi!r})"

    # arithmetic ---------------------------------------------------------------------------------
    def __add__(self, other: Any) -> "Interval":
        other = _as_interval(other)
        return Interval.widened(self.lo + other.lo, self.hi + other.hi)

    __radd__ = __add__

    def __neg__(self) -> "Interval":
        return Interval(-self.hi, -self.lo)

    def __sub__(self, other: Any) -> "Interval":
        other = _as_interval(other)
        return Interval.widened(self.lo - other.hi, self.hi - other.lo)

    def __rsub__(self, other: Any) -> "Interval":
        return _as_interval(other) - self

    def __mul__(self, other: Any) -> "Interval":
        other = _as_interval(other)
        with np.errstate(invalid="ignore"):
            products = [self.lo * other.lo, self.lo * other.hi, self.hi * other.lo, self.hi * other.hi]
        lo = np.minimum.reduce(products)
        hi = np.maximum.reduce(products)
        unknown = np.isnan(lo) | np.isnan(hi)  # 0 * inf: no claim
        return Interval.widened(np.where(unknown, -_INF, lo), np.where(unknown, _INF, hi))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> "Interval":
        other = _as_interval(other)
        through_zero = (other.lo <= 0.0) & (other.hi >= 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            inverse = Interval.widened(np.where(through_zero, -_INF, 1.0 / other.hi),
                                       np.where(through_zero, _INF, 1.0 / other.lo))
        out = self * inverse
        return Interval(np.where(through_zero, -_INF, out.lo), np.where(through_zero, _INF, out.hi))

    def __rtruediv__(self, other: Any) -> "Interval":
        return _as_interval(other) / self

    def __pow__(self, y: int) -> "Interval":
        return integer_power(self, int(y))


class Truth:
    """A three-valued comparison: each entry may be true, may be false, or both."""

    __slots__ = ("may_true", "may_false")

    def __init__(self, may_true: Any, may_false: Any):
        self.may_true, self.may_false = np.broadcast_arrays(np.asarray(may_true, bool), np.asarray(may_false, bool))


def _as_interval(value: Any) -> Interval:
    if isinstance(value, Interval):
        return value
    if isinstance(value, Truth):
        raise UnsupportedTrace("arithmetic on a comparison")
    return Interval(float(value))


def _as_truth(value: Any) -> Truth:
    if isinstance(value, Truth):
        return value
    if isinstance(value, Interval):  # a boolean array cast to float and back: 0 is false
        return Truth(~((value.lo == 0.0) & (value.hi == 0.0)), (value.lo <= 0.0) & (value.hi >= 0.0))
    flag = bool(value)
    return Truth(flag, not flag)


def _monotone(function: Callable[[np.ndarray], np.ndarray], increasing: bool = True,
              domain: tuple[float, float] = (-_INF, _INF)) -> Callable[[Interval], Interval]:
    """The interval extension of a function monotone on ``domain`` (unbounded outside it)."""

    def extension(x: Interval) -> Interval:
        x = _as_interval(x)
        outside = (x.lo < domain[0]) | (x.hi > domain[1]) | np.isnan(x.lo) | np.isnan(x.hi)
        lo_arg = np.clip(x.lo, domain[0], domain[1])
        hi_arg = np.clip(x.hi, domain[0], domain[1])
        with np.errstate(all="ignore"):
            a, b = function(lo_arg), function(hi_arg)
        lo, hi = (a, b) if increasing else (b, a)
        out = Interval.widened(lo, hi)
        return Interval(np.where(outside, -_INF, out.lo), np.where(outside, _INF, out.hi))

    return extension


def _crest_inside(x: Interval, crest: float, period: float = 2.0 * math.pi) -> np.ndarray:
    """Whether some crest + k period may lie in [lo, hi] (a near miss, within round-off, counts as inside)."""
    with np.errstate(invalid="ignore"):
        slack = _ANGLE_SLACK * (1.0 + np.abs(x.lo) + np.abs(x.hi))
        k = np.ceil((x.lo - slack - crest) / period)
        inside = crest + k * period <= x.hi + slack
        return inside | (x.hi - x.lo >= period) | ~np.isfinite(x.lo) | ~np.isfinite(x.hi)


def _trig(function: Callable[[np.ndarray], np.ndarray], maximum_at: float) -> Callable[[Interval], Interval]:
    def extension(x: Interval) -> Interval:
        x = _as_interval(x)
        with np.errstate(invalid="ignore"):
            a, b = function(x.lo), function(x.hi)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        lo = np.where(_crest_inside(x, maximum_at + math.pi), -1.0, _down(lo))
        hi = np.where(_crest_inside(x, maximum_at), 1.0, _up(hi))
        return Interval(np.maximum(lo, -1.0), np.minimum(hi, 1.0))

    return extension


sin = _trig(np.sin, math.pi / 2)
cos = _trig(np.cos, 0.0)


def tan(x: Interval) -> Interval:
    """tan over an interval: unbounded when it holds a pole pi/2 + k pi."""
    x = _as_interval(x)
    pole = _crest_inside(x, math.pi / 2, math.pi)
    with np.errstate(invalid="ignore"):
        out = Interval.widened(np.tan(x.lo), np.tan(x.hi))
    return Interval(np.where(pole, -_INF, out.lo), np.where(pole, _INF, out.hi))


def _even_minimum(function: Callable[[np.ndarray], np.ndarray], bottom: float) -> Callable[[Interval], Interval]:
    """A function decreasing on (-inf, 0] and increasing on [0, inf), ``bottom`` at 0 (abs, cosh, x^2)."""

    def extension(x: Interval) -> Interval:
        x = _as_interval(x)
        with np.errstate(all="ignore"):
            a, b = function(x.lo), function(x.hi)
        inside = (x.lo <= 0.0) & (x.hi >= 0.0)
        return Interval(np.where(inside, bottom, _down(np.minimum(a, b))), _up(np.maximum(a, b)))

    return extension


absolute = _even_minimum(np.abs, 0.0)
cosh = _even_minimum(np.cosh, 1.0)
_square = _even_minimum(np.square, 0.0)


def integer_power(x: Interval, y: int) -> Interval:
    """x ** y for an integer y (even powers include 0 where the interval holds it)."""
    x = _as_interval(x)
    if y == 0:
        return Interval(np.ones_like(x.lo))
    if y < 0:
        return 1.0 / integer_power(x, -y)
    if y % 2 == 0:
        return _even_minimum(lambda a: np.power(a, y), 0.0)(x)
    return _monotone(lambda a: np.power(a, y))(x)


def sign(x: Interval) -> Interval:
    x = _as_interval(x)
    return Interval(np.sign(x.lo), np.sign(x.hi))


def maximum(a: Any, b: Any) -> Interval:
    a, b = _as_interval(a), _as_interval(b)
    return Interval(np.maximum(a.lo, b.lo), np.maximum(a.hi, b.hi))


def minimum(a: Any, b: Any) -> Interval:
    a, b = _as_interval(a), _as_interval(b)
    return Interval(np.minimum(a.lo, b.lo), np.minimum(a.hi, b.hi))


def power(a: Any, b: Any) -> Interval:
    """a ** b for a > 0 (exp(b log a)); unbounded where a may be <= 0."""
    a, b = _as_interval(a), _as_interval(b)
    out = exp(b * log(a))
    positive = a.lo > 0.0
    return Interval(np.where(positive, out.lo, -_INF), np.where(positive, out.hi, _INF))


def atan2(y: Any, x: Any) -> Interval:
    """atan2 over boxes: [-pi, pi] (no tighter claim)."""
    shape = np.broadcast(_as_interval(y).lo, _as_interval(x).lo).shape
    return Interval(np.full(shape, _down(np.asarray(-math.pi))), _up(np.asarray(math.pi)))


def select(predicate: Any, if_true: Any, if_false: Any) -> Interval:
    """``if_true`` where the predicate surely holds, ``if_false`` where it surely fails, else the hull."""
    p = _as_truth(predicate)
    a, b = _as_interval(if_true), _as_interval(if_false)
    lo = np.where(p.may_true & p.may_false, np.minimum(a.lo, b.lo), np.where(p.may_true, a.lo, b.lo))
    hi = np.where(p.may_true & p.may_false, np.maximum(a.hi, b.hi), np.where(p.may_true, a.hi, b.hi))
    return Interval(lo, hi)


def _compare(kind: str) -> Callable[[Any, Any], Truth]:
    def compare(a: Any, b: Any) -> Truth:
        a, b = _as_interval(a), _as_interval(b)
        if kind == "lt":
            return Truth(a.lo < b.hi, a.hi >= b.lo)
        if kind == "le":
            return Truth(a.lo <= b.hi, a.hi > b.lo)
        if kind == "gt":
            return Truth(a.hi > b.lo, a.lo <= b.hi)
        if kind == "ge":
            return Truth(a.hi >= b.lo, a.lo < b.hi)
        point = (a.lo == a.hi) & (b.lo == b.hi) & (a.lo == b.lo)
        overlap = (a.lo <= b.hi) & (b.lo <= a.hi)
        equal = Truth(overlap, ~point)
        return equal if kind == "eq" else Truth(equal.may_false, equal.may_true)

    return compare


def _logical_and(a: Any, b: Any) -> Truth:
    a, b = _as_truth(a), _as_truth(b)
    return Truth(a.may_true & b.may_true, a.may_false | b.may_false)


def _logical_or(a: Any, b: Any) -> Truth:
    a, b = _as_truth(a), _as_truth(b)
    return Truth(a.may_true | b.may_true, a.may_false & b.may_false)


def _logical_not(a: Any) -> Truth:
    a = _as_truth(a)
    return Truth(a.may_false, a.may_true)


def _as_float(a: Any) -> Interval:
    if isinstance(a, Truth):
        return Interval(np.where(a.may_false, 0.0, 1.0), np.where(a.may_true, 1.0, 0.0))
    return _as_interval(a)


exp = _monotone(np.exp)
log = _monotone(np.log, domain=(0.0, _INF))
sqrt = _monotone(np.sqrt, domain=(0.0, _INF))
_FUNCTIONS: dict[str, Callable[..., Any]] = {
    "sin": sin, "cos": cos, "tan": tan, "tanh": _monotone(np.tanh), "exp": exp, "log": log, "sqrt": sqrt,
    "abs": absolute, "sign": sign, "asin": _monotone(np.arcsin, domain=(-1.0, 1.0)),
    "acos": _monotone(np.arccos, increasing=False, domain=(-1.0, 1.0)), "atan": _monotone(np.arctan),
    "sinh": _monotone(np.sinh), "cosh": cosh, "log1p": _monotone(np.log1p, domain=(-1.0, _INF)),
    "expm1": _monotone(np.expm1), "logistic": _monotone(lambda a: 1.0 / (1.0 + np.exp(-a))),
    "rsqrt": _monotone(lambda a: 1.0 / np.sqrt(a), increasing=False, domain=(0.0, _INF)), "square": _square,
    "floor": _monotone(np.floor), "ceil": _monotone(np.ceil), "pow": power, "max": maximum, "min": minimum,
    "atan2": atan2, "lt": _compare("lt"), "le": _compare("le"), "gt": _compare("gt"), "ge": _compare("ge"),
    "eq": _compare("eq"), "ne": _compare("ne"), "and": _logical_and, "or": _logical_or, "not": _logical_not,
    "select": select, "float": _as_float, "integer_pow": integer_power,
}
_TEMPLATES = {name: f"_i_{name}({{}})" for name in ("sin", "cos", "tan", "tanh", "exp", "log", "sqrt", "abs",
                                                    "sign", "asin", "acos", "atan", "sinh", "cosh", "log1p",
                                                    "expm1", "logistic", "rsqrt", "square", "floor", "ceil",
                                                    "not", "float")}
_TEMPLATES.update({name: f"_i_{name}({{}}, {{}})" for name in ("pow", "max", "min", "atan2", "lt", "le", "gt",
                                                              "ge", "eq", "ne", "and", "or")})
_TEMPLATES.update({"neg": "(-{})", "sub": "({} - {})", "div": "({} / {})", "select": "_i_select({0}, {1}, {2})",
                   "integer_pow": "_i_integer_pow({}, {y})", "rem": "_i_unsupported('rem')",
                   "nextafter": "_i_unsupported('nextafter')"})
INTERVAL = _Dialect(_TEMPLATES, _text, "    {name} = {expression}")


class _IntervalEmitter(_Emitter):
    """The scalar-code emitter, with x * x written as a square (an interval product of x with itself
    would forget that both factors are one number: [-1, 1] * [-1, 1] is [-1, 1], x^2 is [0, 1])."""

    def mul(self, a: Any, b: Any) -> Any:
        if isinstance(a, str) and a == b:
            return self.emit(f"_i_square({a})")
        return super().mul(a, b)


def _unsupported(name: str) -> None:
    raise UnsupportedTrace(f"primitive '{name}' has no interval extension")


_NAMESPACE: dict[str, Any] = {f"_i_{name}": function for name, function in _FUNCTIONS.items()}
_NAMESPACE.update({"_i_unsupported": _unsupported, "nan": math.nan, "inf": math.inf, "math": math})


class IntervalFunction:
    """A function of arrays evaluated on boxes: ``__call__(*boxes)`` maps one list of Intervals per
    argument (its entries flattened, C order) to one list of Intervals per output (flattened)."""

    def __init__(self, call: Callable[..., tuple], shapes: list[tuple[int, ...]], source: str,
                 constants: dict[int, float] | None = None):
        self._call, self.shapes, self.source = call, shapes, source
        self.constants = dict(constants or {})  # flat output index -> value, for outputs the trace folded

    def __call__(self, *boxes: Sequence[Interval]) -> list[list[Interval]]:
        flat = self._call(*boxes)
        reference = next(b for box in boxes for b in box)
        batch = np.broadcast(reference.lo).shape
        out, start = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape))
            entries = [entry if isinstance(entry, Interval) else Interval(np.full(batch, float(entry)))
                       for entry in flat[start:start + size]]
            out.append([e if e.lo.shape == batch else Interval(np.broadcast_to(e.lo, batch),
                                                               np.broadcast_to(e.hi, batch)) for e in entries])
            start += size
        return out


def compile_interval_function(function: Callable, example_args: Sequence[np.ndarray],
                              name: str = "interval") -> IntervalFunction:
    """``function(*arrays)`` (jax.numpy) as interval code; raises UnsupportedTrace if it cannot be translated.

    The result is checked against JAX at seeded probe points (degenerate boxes must contain JAX's
    value up to float round-off).
    """
    import re

    name = "_svmpc_interval_" + re.sub(r"\W", "_", str(name))
    examples = [np.asarray(a, dtype=np.float64) for a in example_args]
    emitter = _IntervalEmitter(INTERVAL)
    inputs, header = [], []
    for k, example in enumerate(examples):
        names = [f"a{k}_{i}" for i in range(example.size)]
        array = np.empty(example.shape, dtype=object)
        array.reshape(-1)[:] = names
        inputs.append(array)
        header.append(f"    {', '.join(names)}{',' if len(names) == 1 else ''} = args[{k}]")
    leaves = _translate(function, examples, inputs, emitter)
    flat = [value for leaf in leaves for value in leaf]
    source = (f"def {name}(*args):\n" + "\n".join(header + emitter.lines) +
              f"\n    return ({', '.join(_text(v) for v in flat)}{',' if len(flat) == 1 else ''})\n")
    namespace = dict(_NAMESPACE)
    exec(compile(source, f"<svmpc interval code: {name}>", "exec"), namespace)  # noqa: S102
    import jax

    with jax.enable_x64(True):
        shapes = [tuple(leaf.shape) for leaf in jax.tree_util.tree_leaves(jax.eval_shape(function, *examples))]
    constants = {k: float(v) for k, v in enumerate(flat) if not isinstance(v, str)}
    compiled = IntervalFunction(namespace[name], shapes, source, constants)
    _check_against_jax(function, compiled, examples)
    return compiled


def _check_against_jax(function: Callable, compiled: IntervalFunction, examples: list[np.ndarray]) -> None:
    import jax

    rng = np.random.default_rng(0)
    probes = [rng.uniform(-1.0, 1.0, size=(3,) + e.shape) + e for e in examples]
    with jax.enable_x64(True):
        expected = [np.concatenate([np.asarray(leaf, dtype=float).reshape(3, -1) for leaf in
                                    jax.tree_util.tree_leaves(jax.vmap(function)(*probes))], axis=1)]
    boxes = [[Interval(p.reshape(3, -1)[:, i]) for i in range(p[0].size)] for p in probes]
    got = [entry for leaf in compiled(*boxes) for entry in leaf]
    for i, entry in enumerate(got):
        value = expected[0][:, i]
        tolerance = 1e-9 * (1.0 + np.abs(value))
        finite = np.isfinite(value)
        if not np.all((entry.lo[finite] <= value[finite] + tolerance[finite])
                      & (value[finite] - tolerance[finite] <= entry.hi[finite])):
            raise UnsupportedTrace("interval code does not contain JAX's value on a probe point")
