"""The C back end of the scalar-code translator: compiled, loaded with ctypes, checked against JAX."""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_generic_scalar_code import (
    FUNCTIONS,
    UNSUPPORTED,
    X0,
    _jax,
    _random_points,
    _variants,
)

from svmpc.systems.c_code import (
    CFunction,
    NativeBuildError,
    build_shared_library,
    compile_c_function,
)
from svmpc.systems.scalar_code import UnsupportedTrace

pytestmark = pytest.mark.skipif(shutil.which((os.environ.get("CC", "cc").split() or ["cc"])[0]) is None,
                                reason="no C compiler")

DT = 0.01


def _dubins_step(x, u):
    return x + DT * jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), u[0], u[1]])


def _dubins_node(x, u):
    """An MPC node: the Euler step, its Jacobians and a running cost."""
    return (_dubins_step(x, u), jax.jacfwd(_dubins_step, argnums=0)(x, u), jax.jacfwd(_dubins_step, argnums=1)(x, u),
            0.5 * jnp.dot(u, u) + 0.1 * jnp.sum(x[:2] ** 2))


def _cost(x):
    return (x[0] - 1.0) ** 2 + x[1] * x[2] + jnp.exp(0.3 * x[2]) * jnp.sin(x[0]) + jnp.sqrt(x @ x + 1.0)


EXTRA = {  # name -> (function, example args)
    "dubins-node": (_dubins_node, [np.array([0.0, 0.0, 0.0, 1.5]), np.zeros(2)]),
    "where-max-min-abs-sqrt": (lambda x, y: jnp.where(x > y[0], jnp.sqrt(jnp.abs(x)), jnp.maximum(x, y[1]))
                               - jnp.minimum(x * y[0], 0.3) + jnp.abs(x - y[1]), [X0, np.array([0.1, -0.2])]),
    "cost-hessian": (jax.hessian(_cost), [X0]),
    "cost-gradient": (jax.grad(_cost), [X0]),
    "integer-powers": (lambda x: jnp.stack([x[0] ** 3, x[1] ** 7, x[2] ** -3, x[0] ** 13, x[1] ** -1, x[2] ** 2]),
                       [X0]),
    "scalar-input": (lambda s, x: s * x + jnp.cos(s), [np.array(0.5), X0]),
    "matrix-input": (lambda m, x: (m @ x, m.T * 2.0), [np.arange(6.0).reshape(2, 3), X0]),
}
CATALOGUE = [(name, variant) for name in sorted(FUNCTIONS) for variant in ("f", "jacfwd")]
CATALOGUE += [(name, "hessian") for name in ("clip-abs", "matmul", "relu", "softplus-sigmoid")]  # a few: time


def _symbol(name: str, variant: str) -> str:
    return f"{name}_{variant}"


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """Every function of the catalogue and EXTRA in one shared library (one compiler run)."""
    functions: dict[str, CFunction] = {}
    for name, variant in CATALOGUE:
        functions[_symbol(name, variant)] = compile_c_function(_variants(name)[variant], [X0], _symbol(name, variant),
                                                               check=False)  # the test compares with JAX itself
    for name, (function, examples) in EXTRA.items():
        functions[name] = compile_c_function(function, examples, name)
    path = build_shared_library(list(functions.values()), tmp_path_factory.mktemp("c_code"))
    return ctypes.CDLL(str(path)), functions


def _call(lib: ctypes.CDLL, function: CFunction, *args: np.ndarray) -> np.ndarray:
    symbol = getattr(lib, function.name)
    symbol.restype = None
    pointer = ctypes.POINTER(ctypes.c_double)
    inputs = [np.ascontiguousarray(a, dtype=np.float64) for a in args]
    assert tuple(a.size for a in inputs) == function.input_sizes
    out = np.full(function.output_size, 12345.0)  # an entry the function does not write shows up
    symbol(*(a.ctypes.data_as(pointer) for a in inputs), out.ctypes.data_as(pointer))
    return out


@pytest.mark.parametrize(("name", "variant"), CATALOGUE)
def test_catalogue_matches_jax(library, name, variant):
    lib, functions = library
    function = _variants(name)[variant]
    for x in _random_points(8, seed=hash(name) % 1000):
        np.testing.assert_allclose(_call(lib, functions[_symbol(name, variant)], x), _jax(function, x),
                                   rtol=1e-12, atol=1e-12, err_msg=f"{name} {variant} at {x}")


@pytest.mark.parametrize("name", sorted(EXTRA))
def test_extra_functions_match_jax(library, name):
    lib, functions = library
    function, examples = EXTRA[name]
    rng = np.random.default_rng(7)
    for _ in range(10):
        args = [e + rng.uniform(-2.0, 2.0, size=e.shape) for e in examples]
        np.testing.assert_allclose(_call(lib, functions[name], *args), _jax(function, *args),
                                   rtol=1e-12, atol=1e-12, err_msg=f"{name} at {args}")


def test_dubins_node_layout(library):
    _, functions = library
    node = functions["dubins-node"]
    assert node.name == "svmpc_dubins_node"
    assert node.input_sizes == (4, 2) and node.output_sizes == (4, 16, 8, 1) and node.output_size == 29
    assert node.declaration == "void svmpc_dubins_node(const double* in0, const double* in1, double* out);"


NAN_CASES = {  # function of x (3,), point -> checked bit for bit (NaN positions included) against JAX
    "nan-max-min": lambda x: jnp.stack([jnp.maximum(x[0], 1.0), jnp.maximum(1.0, x[0]), jnp.minimum(x[0], 1.0),
                                        jnp.minimum(-1.0, x[0]), jnp.maximum(x[1], x[0]), jnp.minimum(x[1], x[2])]),
    "ieee": lambda x: jnp.stack([jnp.sqrt(x[1] - 2.0), jnp.log(x[2]), 1.0 / x[2], -1.0 / x[2], jnp.log(x[1] - 2.0),
                                 jnp.sign(x[0]), jnp.sign(x[2]), jnp.exp(800.0 * x[1])]),
    "nan-comparisons": lambda x: jnp.stack([jnp.where(x[0] > 0.0, 1.0, 2.0), jnp.where(x[0] <= 0.0, 1.0, 2.0),
                                            jnp.where(x[0] != x[0], 3.0, 4.0), jnp.abs(x[0]), jnp.floor(x[1]),
                                            jnp.ceil(x[1] + 0.5)]),
}


@pytest.fixture(scope="module")
def nan_library(tmp_path_factory):
    functions = {name: compile_c_function(f, [X0], name) for name, f in NAN_CASES.items()}
    path = build_shared_library(list(functions.values()), tmp_path_factory.mktemp("c_code_nan"))
    return ctypes.CDLL(str(path)), functions


@pytest.mark.parametrize("name", sorted(NAN_CASES))
def test_nan_and_inf_semantics_match_jax(nan_library, name):
    lib, functions = nan_library
    for x in (np.array([math.nan, 1.0, 0.0]), np.array([0.5, 1.0, -0.0]), np.array([-0.5, 1.5, 2.0])):
        got, expected = _call(lib, functions[name], x), _jax(NAN_CASES[name], x)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(expected), err_msg=f"{name} at {x}: {got} {expected}")
        np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0.0, err_msg=f"{name} at {x}")


def test_max_of_nan_is_nan(nan_library):
    lib, functions = nan_library
    got = _call(lib, functions["nan-max-min"], np.array([math.nan, 1.0, 0.0]))
    assert np.isnan(got[:4]).all()


def test_constant_outputs_round_trip_exactly(tmp_path):
    constants = np.array([0.1, 1.0 / 3.0, 1e-300, 5e-324, -0.0, -2.5, 1.7976931348623157e308, math.nan, math.inf,
                          -math.inf])
    function = compile_c_function(lambda x: (x * 2.0, jnp.asarray(constants), x[0] * (1.0 / 3.0)), [X0], "constants")
    assert function.output_sizes == (3, 10, 1)
    out = _call(ctypes.CDLL(str(build_shared_library([function], tmp_path))), function, X0)
    np.testing.assert_array_equal(out[3:13], constants)  # bit for bit, NaN and the sign of zero included
    assert math.copysign(1.0, out[7]) == -1.0
    assert out[13] == X0[0] * (1.0 / 3.0)


def test_names_are_sanitised_c_identifiers():
    function = compile_c_function(lambda x: x + 1.0, [X0], "my node/ä-1")
    assert function.name == "svmpc_my_node___1"
    assert f"void {function.name}(const double* in0, double* out)" in function.source


def test_second_build_reuses_the_library(tmp_path, monkeypatch):
    function = compile_c_function(lambda x: jnp.sin(x) * x[0], [X0], "reuse")
    first = build_shared_library([function], tmp_path)
    mtime = first.stat().st_mtime_ns
    monkeypatch.setenv("CC", "/nonexistent/cc")  # a compile would now fail
    second = build_shared_library([function], tmp_path)
    assert second == first and second.stat().st_mtime_ns == mtime
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_missing_compiler_raises_native_build_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    function = compile_c_function(lambda x: x * 3.0, [X0], "missing")
    with pytest.raises(NativeBuildError) as caught:
        build_shared_library([function], tmp_path)
    message = str(caught.value)
    assert "/nonexistent/cc" in message and "\n" not in message
    assert not [p for p in tmp_path.iterdir() if p.suffix in (".so", ".dylib")]


def test_failed_compile_raises_native_build_error_with_the_first_error(tmp_path):
    broken = CFunction("svmpc_broken", "void svmpc_broken(double* out) { out[0] = undefined_name; }\n", (), (1,))
    with pytest.raises(NativeBuildError) as caught:
        build_shared_library([broken], tmp_path)
    message = str(caught.value)
    assert os.environ.get("CC", "cc") in message and "undefined_name" in message and "\n" not in message
    assert not [p for p in tmp_path.iterdir() if p.suffix in (".so", ".dylib") or p.name.endswith(".tmp")]


def test_duplicate_names_are_refused(tmp_path):
    function = compile_c_function(lambda x: x * 3.0, [X0], "twice")
    with pytest.raises(ValueError, match="duplicate"):
        build_shared_library([function, function], tmp_path)


@pytest.mark.parametrize("name", sorted(UNSUPPORTED))
def test_unsupported_primitive_raises(name):
    with pytest.raises(UnsupportedTrace):
        compile_c_function(UNSUPPORTED[name], [X0], "u")


@pytest.mark.skipif(shutil.which("c++") is None, reason="no C++ compiler")
def test_source_compiles_as_cplusplus(library, tmp_path):
    """The model author may include the generated file in a C++ translation unit."""
    _, functions = library
    path = tmp_path / "node.cpp"
    path.write_text(functions["dubins-node"].source + functions["cost-hessian"].source)
    result = subprocess.run(["c++", "-fsyntax-only", "-Wall", "-Wextra", "-Werror", str(path)],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
