"""Scalar code compiled from JAX traces against JAX itself, and the jax.jit fallback."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.systems.scalar_code import ScalarCode, UnsupportedTrace, compile_scalar_function, fast_function

M = np.array([[1.0, 2.0, -0.5], [0.3, -1.0, 2.0]])
X0 = np.array([0.3, -0.2, 0.7])


@jax.jit
def _inner(x):
    return jnp.sin(x) * x[0]


@jax.custom_jvp
def _smooth_abs(x):
    return jnp.sqrt(x * x + 0.01)


@_smooth_abs.defjvp
def _smooth_abs_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    return _smooth_abs(x), x / _smooth_abs(x) * t


# name -> (function of one vector of 3, whether it indexes / slices its input)
FUNCTIONS = {
    "trig": (lambda x: jnp.stack([jnp.sin(x[0]) * jnp.cos(x[1]), jnp.tan(0.3 * x[2]),
                                  jnp.arctan2(x[0], x[1] + 3.0), jnp.arctan(x[2])]), True),
    "exp-log-sqrt": (lambda x: jnp.stack([jnp.exp(x[0]), jnp.log(x[1] ** 2 + 1.0), jnp.sqrt(x[2] ** 2 + 0.5),
                                          jnp.log1p(x[0] ** 2), jnp.expm1(0.5 * x[1])]), True),
    "tanh": (lambda x: 2.0 * jnp.tanh(x) + jnp.cosh(0.5 * x) - jnp.sinh(0.2 * x), False),
    "integer-pow": (lambda x: x ** 3 + x ** 2 - 0.1 * x ** 5 + x ** 1 + x ** 0, False),
    "where": (lambda x: jnp.where(x > 0.1, x ** 2, -x) + jnp.where(x < -0.5, 1.0, 0.0), False),
    "matvec": (lambda x: M @ x + 1.0, False),
    "matmul": (lambda x: (M.T @ M) @ x - jnp.dot(x, x) * x, False),
    "outer": (lambda x: jnp.outer(x, jnp.sin(x)), False),
    "stack-concatenate": (lambda x: jnp.concatenate([x, jnp.stack([x.sum(), x[0] * x[1]])]), True),
    "sums": (lambda x: jnp.sum(x ** 2) + jnp.sum(M * x[None, :]) + jnp.sum(jnp.outer(x, x), axis=0), False),
    "nested-jit": (lambda x: _inner(x) + 1.0, True),
    "custom-jvp": (lambda x: _smooth_abs(x) * 2.0, False),
    "relu": (lambda x: jax.nn.relu(x) + jnp.maximum(x, 0.2) + jnp.minimum(x, -0.1), False),
    "softplus-sigmoid": (lambda x: jax.nn.softplus(x) + jax.nn.sigmoid(2.0 * x), False),
    "norm": (lambda x: jnp.linalg.norm(x + 2.0), False),
    "clip-abs": (lambda x: jnp.clip(x, -0.5, 0.5) + jnp.abs(x) * jnp.sign(x), False),
    "reshape-transpose": (lambda x: jnp.reshape(jnp.outer(x, x), (9,))[::2] + jnp.outer(x, jnp.cos(x)).T.reshape(-1)[0:9:2],
                          True),
}


def _jax(function, *args):
    with jax.enable_x64(True):
        leaves = jax.tree_util.tree_leaves(jax.jit(function)(*args))
        return np.concatenate([np.asarray(leaf, dtype=float).reshape(-1) for leaf in leaves])


def _written(code: ScalarCode, *args) -> np.ndarray:
    targets = [np.full(size, np.nan) for size in code.sizes]  # NaN: an entry nobody writes shows up
    code.fill_constants(*targets)
    code.write(*args, *targets)
    return np.concatenate(targets)


def _random_points(count, seed, scale=2.0, dim=3):
    return np.random.default_rng(seed).uniform(-scale, scale, size=(count, dim))


def _variants(name):
    function, _ = FUNCTIONS[name]
    return {
        "f": function,
        "jacfwd": jax.jacfwd(function),
        "hessian": jax.hessian(lambda x: jnp.sum(function(x))),
        "value-and-jacobian": lambda x: (function(x), jax.jacfwd(function)(x)),
    }


@pytest.mark.parametrize("variant", ["f", "jacfwd", "value-and-jacobian"])
@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_scalar_code_matches_jax(name, variant):
    function = _variants(name)[variant]
    code = compile_scalar_function(function, [X0], "fn")
    assert code.backend == "scalar code"
    for x in _random_points(25, seed=hash(name) % 1000):
        expected = _jax(function, x)
        got = np.asarray(code(x), dtype=float)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12, err_msg=f"{name} {variant} at {x}")
        np.testing.assert_array_equal(_written(code, x), got)


@pytest.mark.parametrize("name", sorted(name for name, (_, indexes) in FUNCTIONS.items() if not indexes))
def test_scalar_code_hessian_matches_jax(name):
    function = _variants(name)["hessian"]
    code = compile_scalar_function(function, [X0], "hess")
    for x in _random_points(15, seed=3):
        got = np.asarray(code(x), dtype=float)
        np.testing.assert_allclose(got, _jax(function, x), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(_written(code, x), got)


@pytest.mark.parametrize("name", sorted(name for name, (_, indexes) in FUNCTIONS.items() if indexes))
def test_fast_function_hessian_of_indexing_functions_is_exact(name):
    """Whatever backend it picks (see the xfail below), fast_function's Hessian equals JAX's."""
    function = _variants(name)["hessian"]
    code = fast_function(function, [X0], "hess")
    for x in _random_points(10, seed=4):
        got = np.asarray(code(x), dtype=float)
        np.testing.assert_allclose(got, _jax(function, x), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(_written(code, x), got)


def test_hessian_of_an_indexing_cost_compiles_to_scalar_code():
    code = compile_scalar_function(jax.hessian(lambda x: (x[0] - 1.0) ** 2 + x[1] * x[2]), [X0], "hess")
    assert code.backend == "scalar code"


def test_two_arguments_multiple_outputs_and_constants():
    """An MPC-node-like function: Euler step with its Jacobians (constant entries filled once)."""
    dt = 0.01

    def node(x, u):
        xnext = x + dt * jnp.stack([x[3] * jnp.cos(x[2]), x[3] * jnp.sin(x[2]), u[0], u[1]])
        a = jax.jacfwd(lambda y: y + dt * jnp.stack([y[3] * jnp.cos(y[2]), y[3] * jnp.sin(y[2]), u[0], u[1]]))(x)
        b = jnp.array([[0.0, 0.0], [0.0, 0.0], [dt, 0.0], [0.0, dt]]) + 0.0 * u[0]
        return xnext, a.reshape(-1), b.reshape(-1), jnp.reshape(0.5 * jnp.dot(u, u), (1,))

    x0, u0 = np.array([0.0, 0.0, 0.0, 1.5]), np.array([0.0, 0.0])
    code = compile_scalar_function(node, [x0, u0], "node")
    assert code.sizes == [4, 16, 8, 1]
    constants = dict(code.constants[1])
    assert constants[0] == 1.0 and constants[1] == 0.0  # A's diagonal and zeros never change
    assert len(code.constants[2]) >= 6  # B's zeros (its dt entries too, unless 0 * u keeps them symbolic)
    rng = np.random.default_rng(0)
    buffers = [np.full(size, np.nan) for size in code.sizes]
    code.fill_constants(*buffers)  # once
    for _ in range(20):
        x = rng.uniform([-5, -5, -math.pi, 0], [5, 5, math.pi, 3])
        u = rng.uniform(-2, 2, 2)
        code.write(x, u, *buffers)  # only varying entries are written
        expected = _jax(node, x, u)
        np.testing.assert_allclose(np.concatenate(buffers), expected, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(np.concatenate(buffers), np.asarray(code(x, u), dtype=float))


def test_scalar_outputs_and_nan_semantics():
    code = compile_scalar_function(lambda x: jnp.sqrt(x[0]) + jnp.log(x[1]), [np.array([1.0, 1.0])], "s")
    assert code.sizes == [1]
    assert np.isnan(code(np.array([-1.0, 1.0]))[0])
    assert np.isnan(code(np.array([1.0, -1.0]))[0])
    assert code(np.array([1.0, 0.0]))[0] == -math.inf


def test_constant_function_is_all_constants():
    code = compile_scalar_function(lambda x: jnp.array([1.0, 2.0]) + 0.0 * jnp.sum(x) * 0.0, [X0], "c")
    out = np.zeros(2)
    code.fill_constants(out)
    code.write(X0, out)
    np.testing.assert_array_equal(out, [1.0, 2.0])


UNSUPPORTED = {
    "sort": lambda x: jnp.sort(x),
    "cumsum": lambda x: jnp.cumsum(x),
    "fori_loop": lambda x: jax.lax.fori_loop(0, 3, lambda i, c: c * x[0] + 1.0, x),
    "argmax": lambda x: x * jnp.argmax(x),
    "logsumexp": lambda x: jax.nn.logsumexp(x) * x,
}


@pytest.mark.parametrize("name", sorted(UNSUPPORTED))
def test_unsupported_primitive_raises_and_fast_function_falls_back(name):
    function = UNSUPPORTED[name]
    with pytest.raises(UnsupportedTrace):
        compile_scalar_function(function, [X0], "u")
    code = fast_function(function, [X0], "u")
    assert code.backend == "jax.jit"
    for x in _random_points(5, seed=9):
        expected = _jax(function, x)
        np.testing.assert_allclose(np.asarray(code(x), dtype=float), expected, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(_written(code, x), expected, rtol=1e-13, atol=1e-13)


def test_fast_function_prefers_scalar_code():
    assert fast_function(FUNCTIONS["trig"][0], [X0], "t").backend == "scalar code"


def test_fast_function_fallback_with_two_arguments_and_tuple_outputs():
    function = lambda x, u: (jnp.sort(x) * u[0], jnp.cumsum(u))  # noqa: E731
    code = fast_function(function, [X0, np.array([1.0, 2.0])], "two")
    assert code.backend == "jax.jit" and code.sizes == [3, 2]
    x, u = np.array([0.5, -1.0, 2.0]), np.array([3.0, -1.0])
    targets = [np.zeros(3), np.zeros(2)]
    code.write(x, u, *targets)
    np.testing.assert_allclose(targets[0], [-3.0, 1.5, 6.0])
    np.testing.assert_allclose(targets[1], [3.0, 2.0])


# ------------------------------------------------------------------ exceptions where JAX returns inf / nan
OVERFLOWS = {
    "exp": (lambda x: jnp.exp(x), np.array([800.0, 1.0])),
    "sigmoid": (lambda x: jax.nn.sigmoid(x), np.array([-800.0, 1.0])),
    "cosh": (lambda x: jnp.cosh(x), np.array([1000.0, 1.0])),
    "divide-by-zero": (lambda x: 1.0 / x, np.array([0.0, 1.0])),
    "negative-power-of-zero": (lambda x: x ** -1, np.array([0.0, 1.0])),
    "fractional-power-of-negative": (lambda x: x ** 2.5, np.array([-1.0, 1.0])),
    "integer-power-overflow": (lambda x: x ** 3, np.array([1e200, 1.0])),
}


@pytest.mark.parametrize("name", sorted(OVERFLOWS))
def test_scalar_code_returns_inf_or_nan_like_jax(name):
    function, x = OVERFLOWS[name]
    code = compile_scalar_function(function, [np.array([2.0, 3.0])], "o")
    np.testing.assert_array_equal(np.asarray(code(x), dtype=float), _jax(function, x))


def test_fast_function_of_arcsin_near_the_domain_edge():
    function = lambda x: jnp.arcsin(x / 3.0)  # noqa: E731  (defined on |x| <= 3)
    code = fast_function(function, [np.array([2.5, 0.0])], "a")
    x = np.array([2.9, -1.0])
    np.testing.assert_allclose(np.asarray(code(x), dtype=float), _jax(function, x), rtol=1e-13)


@pytest.mark.parametrize("name", ["abs", "max", "math"])
def test_compiled_name_does_not_shadow_helpers(name):
    function = lambda x: jnp.abs(x) + jnp.maximum(x, 0.1) + jnp.sin(x)  # noqa: E731
    code = fast_function(function, [X0], name)
    np.testing.assert_allclose(np.asarray(code(X0), dtype=float), _jax(function, X0), rtol=1e-13)


# ------------------------------------------------------------------ property-based (where hypothesis is installed)
def test_property_random_polynomial_trig_expressions():
    """Random coefficients of a fixed expression tree; scalar code equals JAX (hypothesis when available)."""
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    coefficient = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
    point = st.lists(st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False), min_size=3, max_size=3)

    @hypothesis.settings(max_examples=25, deadline=None, derandomize=True, database=None)
    @hypothesis.given(a=coefficient, b=coefficient, c=coefficient, x=point)
    def check(a, b, c, x):
        def function(y):
            return jnp.stack([a * jnp.sin(b * y[0]) + c * y[1] ** 2, jnp.tanh(a * y[2] - b) * y[0],
                              jnp.where(y[1] > c, jnp.exp(0.3 * y[1]), y[2] * b)])

        for f in (function, jax.jacfwd(function)):
            code = compile_scalar_function(f, [X0], "p")
            xs = np.asarray(x)
            np.testing.assert_allclose(np.asarray(code(xs), dtype=float), _jax(f, xs), rtol=1e-12, atol=1e-12)

    check()
