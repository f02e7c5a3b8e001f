"""Compile a small jax.numpy function into a C function (the C back end of :mod:`scalar_code`).

The same translator as :func:`svmpc.systems.scalar_code.compile_scalar_function`
(a float64 ``jax.make_jaxpr`` trace, constants folded, one temporary per
scalar operation) writes the function in C instead of Python, for native
callers such as a C++ Crocoddyl action model::

    void svmpc_NAME(const double* in0, const double* in1, ..., double* out);

Every output leaf (in ``jax.tree_util.tree_leaves`` order) is flattened in C
(row-major) order and the leaves are concatenated into ``out``; every entry is
written, constants too.  The generated code keeps the IEEE semantics of JAX
(NaN propagates through max/min, sqrt of a negative is NaN, log(0) is -inf,
1/0 is inf), so it must be compiled without ``-ffast-math``.
:func:`build_shared_library` compiles functions into a shared library.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from svmpc.atomic_files import write_atomically, write_text_atomic
from svmpc.systems.scalar_code import (
    _PYTHON_TEMPLATES,
    UnsupportedTrace,
    _Dialect,
    _Emitter,
    _translate,
    compile_scalar_function,
)

__all__ = ["CFunction", "NativeBuildError", "UnsupportedTrace", "build_shared_library", "compile_c_function"]

# -fno-math-errno lets sqrt/log compile to instructions; -ffp-contract=off forbids fused multiply-adds
# (gcc's default on FMA targets), which would round differently from JAX.  Never -ffast-math: it
# assumes no NaN/inf, and max/min, comparisons and isnan would stop propagating NaN.
CFLAGS = ("-O2", "-shared", "-fPIC", "-fno-math-errno", "-ffp-contract=off")
LIBS = ("-lm",)


class NativeBuildError(Exception):
    """The C compiler is missing or failed to build the shared library (a one-line message)."""


# The helpers' prefix "svmpcx_" never collides with a compiled function ("svmpc_..."); guarded so
# that several translation units can be concatenated into one file.
_HELPERS = """#ifndef SVMPC_C_CODE_HELPERS
#define SVMPC_C_CODE_HELPERS
/* NaN propagates through max/min as in JAX (either operand NaN gives NaN). */
static inline double svmpcx_max(double a, double b) { return (a != a || a > b) ? a : b; }
static inline double svmpcx_min(double a, double b) { return (a != a || a < b) ? a : b; }
/* sign as jnp.sign: -1, 1, or the operand itself for +-0 and NaN. */
static inline double svmpcx_sign(double a) { return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : a); }
/* x ** n by the square-and-multiply of jax.lax.integer_pow (the same roundings as JAX). */
static inline double svmpcx_ipow(double x, int n) {
    int reciprocal = n < 0;
    unsigned int m = reciprocal ? -(unsigned int)n : (unsigned int)n;
    double acc = 1.0;
    int first = 1;
    if (m == 0) return 1.0;
    while (m > 0) {
        if (m & 1u) { acc = first ? x : acc * x; first = 0; }
        m >>= 1;
        if (m > 0) x = x * x;
    }
    return reciprocal ? 1.0 / acc : acc;
}
#endif
"""

_C_TEMPLATES = {
    "sin": "sin({})", "cos": "cos({})", "tan": "tan({})", "tanh": "tanh({})",
    "exp": "exp({})", "log": "log({})", "sqrt": "sqrt({})", "neg": "(-{})", "abs": "fabs({})",
    "sign": "svmpcx_sign({})", "asin": "asin({})", "acos": "acos({})", "atan": "atan({})",
    "sinh": "sinh({})", "cosh": "cosh({})", "log1p": "log1p({})", "expm1": "expm1({})",
    "logistic": "(1.0 / (1.0 + exp(-{})))", "rsqrt": "(1.0 / sqrt({}))", "square": "({0} * {0})",
    "not": "(!{})", "floor": "floor({})", "ceil": "ceil({})",
    "sub": "({} - {})", "div": "({} / {})", "pow": "pow({}, {})", "max": "svmpcx_max({}, {})",
    "min": "svmpcx_min({}, {})", "atan2": "atan2({}, {})", "lt": "({} < {})", "le": "({} <= {})",
    "gt": "({} > {})", "ge": "({} >= {})", "eq": "({} == {})", "ne": "({} != {})",
    "and": "({} && {})", "or": "({} || {})", "rem": "fmod({}, {})", "nextafter": "nextafter({}, {})",
    "select": "({0} ? {1} : {2})", "float": "((double)({}))", "integer_pow": "svmpcx_ipow({}, {y})",
}

assert set(_C_TEMPLATES) == set(_PYTHON_TEMPLATES), "the C dialect must write every operation the translator emits"


def _c_literal(value: Any) -> str:
    """A C double literal that round-trips exactly (negative ones parenthesised: no ``--``)."""
    if isinstance(value, (bool, np.bool_)):
        return "1.0" if value else "0.0"
    value = float(value)
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    text = repr(value)
    return f"({text})" if text.startswith("-") else text


C = _Dialect(_C_TEMPLATES, _c_literal, "    const double {name} = {expression};")


@dataclass(frozen=True)
class CFunction:
    """A compiled C function ``void name(const double* in0, ..., double* out)``."""

    name: str  # the C symbol
    source: str  # a complete C translation unit (includes <math.h>, static inline helpers, the function)
    input_sizes: tuple[int, ...]  # flat size of each input array
    output_sizes: tuple[int, ...]  # flat size of each output leaf, in the order of jax.tree_util.tree_leaves

    @property
    def output_size(self) -> int:
        """The length of ``out``: all output leaves flattened and concatenated."""
        return int(sum(self.output_sizes))

    @property
    def declaration(self) -> str:
        """The C prototype, e.g. for a header of the native caller."""
        params = [f"const double* in{k}" for k in range(len(self.input_sizes))] + ["double* out"]
        return f"void {self.name}({', '.join(params)});"


def _c_name(name: str) -> str:
    return "svmpc_" + re.sub(r"[^0-9A-Za-z_]", "_", str(name))


def compile_c_function(function: Callable, example_args: Sequence[np.ndarray], name: str = "compiled", *,
                       check: bool = True) -> CFunction:
    """``function(*arrays) -> array or pytree of arrays`` as a C function over doubles.

    The C function takes one flat ``const double*`` per array of ``example_args`` (C order)
    and writes all outputs into ``out`` (see the module docstring).  Raises
    :class:`~svmpc.systems.scalar_code.UnsupportedTrace` exactly where
    :func:`~svmpc.systems.scalar_code.compile_scalar_function` does: with ``check`` (the
    default) the translation is first checked against JAX on probe points through the Python
    back end, which shares the translator (~0.1 s, a jit compile); without it only an
    untranslatable primitive raises.
    """
    symbol = _c_name(name)
    examples = [np.asarray(a, dtype=np.float64) for a in example_args]
    if check:
        compile_scalar_function(function, examples, name)  # raises UnsupportedTrace (untranslatable, or not JAX's)
    emitter = _Emitter(C)
    inputs = []
    for k, example in enumerate(examples):
        array = np.empty(example.shape, dtype=object)
        array.reshape(-1)[:] = [f"in{k}[{i}]" for i in range(example.size)]
        inputs.append(array)
    leaves = _translate(function, examples, inputs, emitter)
    flat = [value for leaf in leaves for value in leaf]
    params = [f"const double* in{k}" for k in range(len(examples))] + ["double* out"]
    stores = [f"    out[{i}] = {emitter.text(v)};" for i, v in enumerate(flat)]
    lines = _live(emitter.lines, stores)
    unused = [f"    (void)in{k};" for k in range(len(examples))
              if not any(f"in{k}[" in line for line in lines + stores)]
    body = unused + lines + stores
    source = ("/* Generated by svmpc.systems.c_code from a JAX trace; do not edit. */\n"
              "#include <math.h>\n\n" + _HELPERS + "\n"
              "#ifdef __cplusplus\nextern \"C\" {\n#endif\n"
              f"void {symbol}({', '.join(params)});\n"
              f"void {symbol}({', '.join(params)}) {{\n" + "\n".join(body) + ("\n" if body else "") + "}\n"
              "#ifdef __cplusplus\n}\n#endif\n")
    return CFunction(symbol, source, tuple(int(e.size) for e in examples), tuple(len(leaf) for leaf in leaves))


_TEMPORARY = re.compile(r"\bt\d+\b")


def _live(lines: list[str], stores: list[str]) -> list[str]:
    """``lines`` without the temporaries no store needs (forward-mode traces leave some; C warns)."""
    needed = {name for store in stores for name in _TEMPORARY.findall(store)}
    kept = []
    for line in reversed(lines):
        name, expression = line.split("=", 1)
        if name.split()[-1] in needed:
            kept.append(line)
            needed.update(_TEMPORARY.findall(expression))
    return kept[::-1]


def _library_suffix() -> str:
    return ".dylib" if sys.platform == "darwin" else ".so"


def build_shared_library(functions: Sequence[CFunction], directory: Path) -> Path:
    """Compile ``functions`` into one shared library in ``directory`` and return its path.

    The library (and its ``.c`` source beside it) is named by a hash of the source and the
    flags, so a second call with the same functions reuses it without compiling; it is
    compiled under a temporary name and moved into place atomically.  The compiler is
    ``$CC`` (default ``cc``).  Raises :class:`NativeBuildError` when the compiler is missing
    or fails (the message names the compiler and its first error line).
    """
    names = [f.name for f in functions]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate C function names: {sorted(n for n in set(names) if names.count(n) > 1)}")
    source = "\n".join(f.source for f in functions)
    digest = hashlib.sha256("\0".join([source, *CFLAGS, *LIBS]).encode()).hexdigest()[:16]
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    library = directory / f"svmpc_{digest}{_library_suffix()}"
    if library.exists():
        return library
    c_path = directory / f"svmpc_{digest}.c"
    write_text_atomic(c_path, source)
    compiler = os.environ.get("CC", "cc")
    command = shlex.split(compiler) or ["cc"]
    if shutil.which(command[0]) is None:
        raise NativeBuildError(f"C compiler '{compiler}' not found (set CC to a C compiler)")

    def compile_into(temporary: str) -> None:
        try:
            result = subprocess.run([*command, *CFLAGS, "-o", temporary, str(c_path), *LIBS],
                                    capture_output=True, text=True, check=False)
        except OSError as error:
            raise NativeBuildError(f"C compiler '{compiler}' could not run: {error}") from None
        if result.returncode != 0:
            raise NativeBuildError(f"C compiler '{compiler}' failed on {c_path.name} "
                                   f"(exit {result.returncode}): {_first_error(result.stderr + result.stdout)}")

    return write_atomically(library, compile_into)


def _first_error(output: str) -> str:
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for line in lines:
        if "error" in line.lower():
            return line
    return lines[0] if lines else "no diagnostic"
