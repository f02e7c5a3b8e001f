"""Compile a small jax.numpy function into plain Python scalar code (for the MPC's hot path).

A jitted JAX call costs ~14 us from Python however small the function
(dispatch), while a hand-written MPC node costs ~4 us; CSQP calls every node
several times per step, so per-node JAX calls would triple the solve time.
This module traces the function once (``jax.make_jaxpr``, in float64),
folds every constant sub-expression with JAX itself, and emits straight-line
Python over scalars: one assignment per non-constant scalar operation, zeros
and ones simplified away (a Dubins step with its Jacobians becomes ~20 lines).
The result is exact to float64 round-off against JAX (checked at compile
time on probe points and in the tests).

Supported: elementwise arithmetic and the usual math functions, comparisons
and select (``jnp.where``), indexing by static slices, stack/concatenate/
reshape/broadcast/transpose, matrix products (``dot_general`` without batch
dimensions), sums, and nested jitted or custom-derivative functions.  Anything
else raises :class:`UnsupportedTrace`; callers then fall back to a jitted call.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


class UnsupportedTrace(Exception):
    """The traced function uses a primitive this compiler does not translate."""


def _nan_sqrt(a: float) -> float:
    return math.sqrt(a) if a >= 0.0 else math.nan


def _nan_log(a: float) -> float:
    return math.log(a) if a > 0.0 else (-math.inf if a == 0.0 else math.nan)


def _sign(a: float) -> float:
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


def _max(a: float, b: float) -> float:
    return a if a != a or a > b else b  # noqa: PLR0124 - NaN propagates, as in JAX


def _min(a: float, b: float) -> float:
    return a if a != a or a < b else b  # noqa: PLR0124


_NAMESPACE = {"math": math, "_sqrt": _nan_sqrt, "_log": _nan_log, "_sign": _sign, "_max": _max, "_min": _min,
              "nan": math.nan, "inf": math.inf}
# Python float arithmetic raises where IEEE arithmetic (JAX) returns inf or nan; such a call is redone by JAX.
_ARITHMETIC_ERRORS = (ArithmeticError, ValueError, TypeError)

_UNARY = {
    "sin": "math.sin({})", "cos": "math.cos({})", "tan": "math.tan({})", "tanh": "math.tanh({})",
    "exp": "math.exp({})", "log": "_log({})", "sqrt": "_sqrt({})", "neg": "(-{})", "abs": "abs({})",
    "sign": "_sign({})", "asin": "math.asin({})", "acos": "math.acos({})", "atan": "math.atan({})",
    "sinh": "math.sinh({})", "cosh": "math.cosh({})", "log1p": "math.log1p({})", "expm1": "math.expm1({})",
    "logistic": "(1.0 / (1.0 + math.exp(-{})))", "rsqrt": "(1.0 / _sqrt({}))", "square": "({0} * {0})",
    "not": "(not {})", "floor": "float(math.floor({}))", "ceil": "float(math.ceil({}))",
}
_BINARY = {
    "sub": "({} - {})", "div": "({} / {})", "pow": "math.pow({}, {})", "max": "_max({}, {})", "min": "_min({}, {})",
    "atan2": "math.atan2({}, {})", "lt": "({} < {})", "le": "({} <= {})", "gt": "({} > {})",
    "ge": "({} >= {})", "eq": "({} == {})", "ne": "({} != {})", "and": "({} and {})", "or": "({} or {})",
    "rem": "math.fmod({}, {})", "nextafter": "math.nextafter({}, {})",
}
_IDENTITY = {"copy", "copy_p", "stop_gradient", "optimization_barrier", "reduce_precision"}
_INLINE = {"pjit": "jaxpr", "jit": "jaxpr", "closed_call": "call_jaxpr", "core_call": "call_jaxpr",
           "custom_jvp_call": "call_jaxpr", "custom_vjp_call": "call_jaxpr", "remat": "jaxpr",
           "checkpoint": "jaxpr"}


class _Dialect:
    """How one target language writes the emitter's statements and expressions.

    ``templates`` maps an operation (a JAX primitive name, or ``select``, ``float``,
    ``integer_pow``) to a ``str.format`` template over the operand texts (``integer_pow``
    also gets ``y``); ``literal`` writes a constant operand; ``statement`` binds a temporary.
    """

    def __init__(self, templates: dict[str, str], literal: Callable[[Any], str], statement: str):
        self.templates, self.literal, self.statement = templates, literal, statement


_PYTHON_TEMPLATES = {**_UNARY, **_BINARY, "select": "({1} if {0} else {2})", "float": "float({})",
                     "integer_pow": "({} ** {y})"}


class _Emitter:
    """Straight-line code: one named temporary per scalar operation.

    Constant operands are folded with the Python templates (evaluated on numbers); the
    ``dialect`` only writes the symbolic expressions (Python unless told otherwise).
    """

    def __init__(self, dialect: _Dialect | None = None) -> None:
        self.dialect = dialect if dialect is not None else PYTHON
        self.lines: list[str] = []
        self._names = itertools.count()
        self._seen: dict[str, str] = {}  # expression -> name (common subexpressions are computed once)

    def text(self, value: Any) -> str:
        return value if isinstance(value, str) else self.dialect.literal(value)

    def emit(self, expression: str) -> str:
        if expression in self._seen:
            return self._seen[expression]
        name = f"t{next(self._names)}"
        self.lines.append(self.dialect.statement.format(name=name, expression=expression))
        self._seen[expression] = name
        return name

    # scalar operations with constant simplification (an element is a float/bool/int or a name)
    def add(self, a: Any, b: Any) -> Any:
        if not isinstance(a, str) and not isinstance(b, str):
            return a + b
        if not isinstance(a, str) and a == 0:
            return b
        if not isinstance(b, str) and b == 0:
            return a
        return self.emit(f"{self.text(a)} + {self.text(b)}")

    def mul(self, a: Any, b: Any) -> Any:
        if not isinstance(a, str) and not isinstance(b, str):
            return a * b
        for c, other in ((a, b), (b, a)):
            if not isinstance(c, str):
                if c == 0:
                    return 0.0
                if c == 1:
                    return other
        return self.emit(f"{self.text(a)} * {self.text(b)}")

    def apply(self, operation: str, *args: Any, **params: Any) -> Any:
        """``operation`` (a key of the dialect's templates) of ``args``, folded when all are constants."""
        if not any(isinstance(a, str) for a in args):  # a constant element of a partly symbolic array
            expression = _PYTHON_TEMPLATES[operation].format(*(_text(a) for a in args), **params)
            return eval(expression, dict(_NAMESPACE))
        return self.emit(self.dialect.templates[operation].format(*(self.text(a) for a in args), **params))


def _text(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return "True" if value else "False"
    value = float(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "(-inf)"
    return repr(value)


PYTHON = _Dialect(_PYTHON_TEMPLATES, _text, "    {name} = {expression}")


def _objects(array: Any) -> np.ndarray:
    """A numpy object array of Python scalars with the shape of ``array``."""
    values = np.asarray(array)
    out = np.empty(values.shape, dtype=object)
    flat = out.reshape(-1)
    for i, v in enumerate(values.reshape(-1).tolist()):
        flat[i] = v
    return out


def _scalar_array(value: Any) -> np.ndarray:
    out = np.empty((), dtype=object)
    out[()] = value
    return out


def _is_constant(array: np.ndarray) -> bool:
    return not any(isinstance(v, str) for v in array.reshape(-1))


def _elementwise(function: Callable, *arrays: np.ndarray) -> np.ndarray:
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    result = np.frompyfunc(function, len(arrays), 1)(*arrays)
    if not isinstance(result, np.ndarray):
        out = np.empty((), dtype=object)
        out[()] = result
        return out
    return result.astype(object).reshape(shape)


def _literal_type() -> type:
    from jax.extend import core as jax_core

    return jax_core.Literal


_LITERAL = _literal_type()


class _Translator:
    def __init__(self, emitter: _Emitter):
        self.e = emitter

    def run(self, jaxpr: Any, consts: Sequence[Any], inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        env: dict[Any, np.ndarray] = {}

        def read(var: Any) -> np.ndarray:
            if isinstance(var, _LITERAL):
                return _objects(var.val)
            return env[var]

        for var, value in zip(jaxpr.constvars, consts):
            env[var] = _objects(value)
        for var, value in zip(jaxpr.invars, inputs):
            env[var] = value
        for eqn in jaxpr.eqns:
            args = [read(v) for v in eqn.invars]
            outs = self.equation(eqn, args)
            for var, value in zip(eqn.outvars, outs):
                env[var] = value
        return [read(v) for v in jaxpr.outvars]

    def equation(self, eqn: Any, args: list[np.ndarray]) -> list[np.ndarray]:
        name, params = eqn.primitive.name, eqn.params
        if name in _INLINE and _INLINE[name] in params or (name in _INLINE and "jaxpr" in params):
            inner = params.get(_INLINE[name], params.get("jaxpr"))
            closed = getattr(inner, "jaxpr", inner)
            consts = getattr(inner, "consts", getattr(inner, "literals", ()))
            return self.run(closed, consts, args)
        if all(_is_constant(a) for a in args):
            return self.fold(eqn, args)
        e = self.e
        if name in ("add", "add_any"):
            return [_elementwise(e.add, *args)]
        if name == "mul":
            return [_elementwise(e.mul, *args)]
        if name in _UNARY:
            return [_elementwise(lambda a: e.apply(name, a), args[0])]
        if name in _BINARY:
            return [_elementwise(lambda a, b: e.apply(name, a, b), *args)]
        if name == "integer_pow":
            y = int(params["y"])
            return [_elementwise(lambda a: self.power(a, y), args[0])]
        if name == "select_n":
            return [_elementwise(lambda p, *cases: self.select(p, cases), *args)]
        if name in _IDENTITY or name == "convert_element_type":
            target = params.get("new_dtype")
            if target is not None and np.issubdtype(np.dtype(target), np.floating):
                return [_elementwise(lambda a: e.apply("float", a) if isinstance(a, str) else float(a), args[0])]
            return [args[0]]
        if name == "split":
            cuts = np.cumsum(params["sizes"])[:-1]
            return [part.copy() for part in np.split(args[0], cuts, axis=params["axis"])]
        if name == "unstack":  # x, y = points (the gradient of a shape's clearance)
            moved = np.moveaxis(args[0], params["axis"], 0)
            return [np.array(moved[i], dtype=object) if moved.ndim > 1 else _scalar_array(moved[i])
                    for i in range(moved.shape[0])]
        return [self.structural(name, params, args)]

    def power(self, a: Any, y: int) -> Any:
        if y == 0:
            return 1.0
        if y == 1:
            return a
        if y == 2:
            return self.e.mul(a, a)
        return self.e.apply("integer_pow", a, y=y)

    def select(self, predicate: Any, cases: tuple) -> Any:
        if len(cases) != 2:
            raise UnsupportedTrace("select_n with more than two cases")
        if not isinstance(predicate, str):
            return cases[int(predicate)]
        return self.e.apply("select", predicate, cases[1], cases[0])

    def structural(self, name: str, params: dict, args: list[np.ndarray]) -> np.ndarray:
        a = args[0]
        if name == "slice":
            strides = params.get("strides") or (1,) * a.ndim
            return a[tuple(slice(s, l, st) for s, l, st in zip(params["start_indices"], params["limit_indices"],
                                                               strides))].copy()
        if name == "squeeze":
            return np.squeeze(a, axis=tuple(params["dimensions"])).copy()
        if name == "reshape":
            if params.get("dimensions") is not None:
                raise UnsupportedTrace("reshape with dimensions")
            return a.reshape(tuple(params["new_sizes"])).copy()
        if name == "broadcast_in_dim":
            shape, dims = tuple(params["shape"]), tuple(params["broadcast_dimensions"])
            expanded = a.reshape([a.shape[dims.index(i)] if i in dims else 1 for i in range(len(shape))])
            return np.broadcast_to(expanded, shape).copy()
        if name == "concatenate":
            return np.concatenate(args, axis=params["dimension"])
        if name == "stack":
            return np.stack(args, axis=params["axis"])
        if name == "transpose":
            return a.transpose(tuple(params["permutation"])).copy()
        if name == "reduce_sum":
            axes = tuple(params["axes"])
            keep = [i for i in range(a.ndim) if i not in axes]
            moved = a.transpose(keep + list(axes)).reshape((-1, int(np.prod([a.shape[i] for i in axes]))))
            out = np.empty(moved.shape[0], dtype=object)
            for i in range(moved.shape[0]):
                out[i] = self.sum(list(moved[i]))
            return out.reshape([a.shape[i] for i in keep])
        if name == "dot_general":
            return self.dot_general(args[0], args[1], params["dimension_numbers"])
        if name == "pad":  # e.g. the Hessian of x[i]: the operand placed into zeros
            config = [tuple(int(v) for v in c) for c in params["padding_config"]]
            shape = [lo + hi + n + max(n - 1, 0) * inner for (lo, hi, inner), n in zip(config, a.shape)]
            out = np.empty(shape, dtype=object)
            out.fill(args[1][()])
            for index in np.ndindex(*a.shape):
                target = tuple(lo + i * (inner + 1) for i, (lo, _, inner) in zip(index, config))
                if all(0 <= t < m for t, m in zip(target, shape)):
                    out[target] = a[index]
            return out
        raise UnsupportedTrace(f"primitive '{name}'")

    def sum(self, values: list[Any]) -> Any:
        total: Any = 0.0
        for v in values:
            total = self.e.add(total, v)
        return total

    def dot_general(self, lhs: np.ndarray, rhs: np.ndarray, numbers: Any) -> np.ndarray:
        (lc, rc), (lb, rb) = numbers
        if lb or rb:
            raise UnsupportedTrace("dot_general with batch dimensions")
        lfree = [i for i in range(lhs.ndim) if i not in lc]
        rfree = [i for i in range(rhs.ndim) if i not in rc]
        left = lhs.transpose(lfree + list(lc))
        right = rhs.transpose(list(rc) + rfree)
        k = int(np.prod([lhs.shape[i] for i in lc])) if lc else 1
        lshape = [lhs.shape[i] for i in lfree]
        rshape = [rhs.shape[i] for i in rfree]
        left = left.reshape((-1, k))
        right = right.reshape((k, -1))
        out = np.empty((left.shape[0], right.shape[1]), dtype=object)
        for i in range(left.shape[0]):
            for j in range(right.shape[1]):
                out[i, j] = self.sum([self.e.mul(left[i, q], right[q, j]) for q in range(k)])
        return out.reshape(lshape + rshape)

    def fold(self, eqn: Any, args: list[np.ndarray]) -> list[np.ndarray]:
        values = [np.asarray(a.tolist(), dtype=v.aval.dtype).reshape(a.shape) if a.ndim
                  else np.asarray(a[()], dtype=v.aval.dtype) for a, v in zip(args, eqn.invars)]
        result = eqn.primitive.bind(*values, **eqn.params)
        results = result if eqn.primitive.multiple_results else [result]
        return [_objects(np.asarray(r)) for r in results]


class ScalarCode:
    """A compiled function: ``call`` returns every output flattened into one tuple; ``write`` fills
    preallocated flat arrays (one per output) with only the entries that vary; ``constants`` lists,
    per output, the (index, value) pairs that never change (fill them once)."""

    def __init__(self, call: Callable, write: Callable, constants: list[list[tuple[int, float]]],
                 sizes: list[int], backend: str, source: str = "", fallback: ScalarCode | None = None):
        self._call, self._write, self.constants, self.sizes = call, write, constants, sizes
        self.backend, self.source = backend, source
        self.fallback = fallback  # the jitted JAX function, for calls where Python arithmetic raises

    def call(self, *args: np.ndarray) -> tuple[float, ...]:
        """All outputs, flattened into one tuple."""
        try:
            return self._call(*args)
        except _ARITHMETIC_ERRORS:
            if self.fallback is None:
                raise
            return tuple(self.fallback.call(*args))

    def write(self, *args: Any) -> None:
        """Fill the varying entries of the output buffers that follow the inputs."""
        try:
            self._write(*args)
        except _ARITHMETIC_ERRORS:
            if self.fallback is None:
                raise
            self.fallback.write(*args)

    def __call__(self, *args: np.ndarray) -> tuple[float, ...]:
        return self.call(*args)

    def fill_constants(self, *targets: np.ndarray) -> None:
        """Write the constant entries into flat arrays ``targets`` (one per output)."""
        for target, entries in zip(targets, self.constants):
            for index, value in entries:
                target[index] = value


def compile_scalar_function(function: Callable, example_args: Sequence[np.ndarray],
                            name: str = "compiled") -> ScalarCode:
    """``function(*arrays) -> array or tuple of arrays`` as Python code over scalars.

    The result takes numpy arrays shaped like ``example_args``.  Raises
    :class:`UnsupportedTrace` when the function cannot be translated.
    """
    import re

    name = "_svmpc_" + re.sub(r"\W", "_", str(name))  # never shadows the helpers of the generated code
    examples = [np.asarray(a, dtype=np.float64) for a in example_args]
    emitter = _Emitter()
    inputs, header = [], []
    for k, example in enumerate(examples):
        names = [f"a{k}_{i}" for i in range(example.size)]
        array = np.empty(example.shape, dtype=object)
        array.reshape(-1)[:] = names
        inputs.append(array)
        header.append(f"    {', '.join(names)}{',' if len(names) == 1 else ''} = args[{k}].tolist()"
                      if example.ndim else f"    {names[0]} = float(args[{k}])")
    leaves = _translate(function, examples, inputs, emitter)
    flat = [value for leaf in leaves for value in leaf]
    ret = f"    return ({', '.join(_text(v) for v in flat)}{',' if len(flat) == 1 else ''})"
    source = f"def {name}(*args):\n" + "\n".join(header + emitter.lines + [ret]) + "\n"
    stores, constants = [], []
    for k, leaf in enumerate(leaves):
        constants.append([(i, float(v)) for i, v in enumerate(leaf) if not isinstance(v, str)])
        stores += [f"    args[{len(examples) + k}][{i}] = {v}" for i, v in enumerate(leaf) if isinstance(v, str)]
    writer = f"def {name}_write(*args):\n" + "\n".join(header + emitter.lines + stores + ["    return None"]) + "\n"
    namespace = dict(_NAMESPACE)
    exec(compile(source + "\n" + writer, f"<svmpc scalar code: {name}>", "exec"), namespace)  # noqa: S102
    code = ScalarCode(namespace[name], namespace[f"{name}_write"], constants, [len(leaf) for leaf in leaves],
                      "scalar code", source + "\n" + writer, fallback=_jitted(function, examples))
    _check_against_jax(function, code, examples)
    return code


def _translate(function: Callable, examples: list[np.ndarray], inputs: list[np.ndarray],
               emitter: _Emitter) -> list[list[Any]]:
    """Trace ``function`` at ``examples`` (float64) and emit its operations on the symbolic ``inputs``
    (object arrays of names shaped like the examples); returns each output leaf flattened (C order),
    its entries names or constants."""
    import jax

    with jax.enable_x64(True):  # trace and fold constants in float64
        closed = jax.make_jaxpr(function)(*examples)
        outputs = _Translator(emitter).run(closed.jaxpr, closed.consts, inputs)
    return [list(np.asarray(out, dtype=object).reshape(-1)) for out in outputs]


def _check_against_jax(function: Callable, compiled: ScalarCode, examples: list[np.ndarray]) -> None:
    """The compiled code must equal JAX on seeded probe points (else UnsupportedTrace)."""
    import jax

    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        reference = jax.jit(function)
        for _ in range(3):
            probe = [rng.uniform(-1.0, 1.0, size=e.shape) + e for e in examples]
            expected = np.concatenate([np.asarray(o, dtype=float).reshape(-1)
                                       for o in jax.tree_util.tree_leaves(reference(*probe))])
            got = np.asarray(compiled(*probe), dtype=float)
            targets = [np.zeros(size) for size in compiled.sizes]
            compiled.fill_constants(*targets)
            compiled.write(*probe, *targets)
            written = np.concatenate(targets) if targets else np.zeros(0)
            same = (np.isclose(got, expected, rtol=1e-9, atol=1e-12) | (np.isnan(got) & np.isnan(expected)))
            if got.shape != expected.shape or not np.all(same) or not np.array_equal(written, got, equal_nan=True):
                raise UnsupportedTrace("compiled scalar code disagrees with JAX on a probe point")


def fast_function(function: Callable, example_args: Sequence[np.ndarray], name: str = "compiled") -> ScalarCode:
    """The fastest exact way to call ``function`` from Python on small arrays.

    Scalar code when the trace translates (:func:`compile_scalar_function`), else a
    jitted float64 JAX call (~14 us per call) behind the same :class:`ScalarCode` face.
    """
    try:
        return compile_scalar_function(function, example_args, name)
    except UnsupportedTrace:
        pass
    return _jitted(function, [np.asarray(a, dtype=np.float64) for a in example_args])


def _jitted(function: Callable, examples: list[np.ndarray]) -> ScalarCode:
    """``function`` as a jitted float64 JAX call behind the :class:`ScalarCode` face."""
    import jax
    import jax.numpy as jnp

    with jax.enable_x64(True):
        shapes = [int(np.prod(leaf.shape)) for leaf in
                  jax.tree_util.tree_leaves(jax.eval_shape(function, *examples))]
    jitted = jax.jit(lambda *args: jnp.concatenate([jnp.ravel(leaf) for leaf in
                                                    jax.tree_util.tree_leaves(function(*args))]))

    def call(*args: np.ndarray) -> np.ndarray:
        with jax.enable_x64(True):
            return np.asarray(jitted(*(np.asarray(a, dtype=np.float64) for a in args)))

    def write(*args: np.ndarray) -> None:
        out = call(*args[:len(examples)])
        start = 0
        for target, size in zip(args[len(examples):], shapes):
            target[:] = out[start:start + size]
            start += size

    return ScalarCode(call, write, [[] for _ in shapes], shapes, "jax.jit")
