"""Interval arithmetic over a jax trace: every result contains the function's value at every point of its box."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from svmpc.systems import interval_code as ic
from svmpc.systems.builtin_systems import BUILTIN_SYSTEMS, builtin_system
from svmpc.systems.interval_code import Interval, compile_interval_function
from svmpc.systems.scalar_code import UnsupportedTrace


def _boxes(rng, count=4000, centre=0.0, spread=4.0, widest=3.0):
    lo = rng.uniform(centre - spread, centre + spread, count)
    return lo, lo + rng.uniform(0.0, widest, count) * rng.integers(0, 2, count) ** rng.integers(0, 2, count)


def _points(rng, lo, hi, per_box=16):
    t = rng.uniform(0.0, 1.0, (per_box, lo.size))
    t[0], t[1] = 0.0, 1.0  # the ends themselves
    return lo + t * (hi - lo)


UNARY = [("sin", ic.sin, np.sin), ("cos", ic.cos, np.cos), ("exp", ic.exp, np.exp),
         ("abs", ic.absolute, np.abs), ("cosh", ic.cosh, np.cosh), ("atan", ic._FUNCTIONS["atan"], np.arctan),
         ("tanh", ic._FUNCTIONS["tanh"], np.tanh), ("square", ic._FUNCTIONS["square"], np.square)]


@pytest.mark.parametrize("name, extension, function", UNARY, ids=[u[0] for u in UNARY])
def test_unary_functions_contain_every_value(name, extension, function):
    rng = np.random.default_rng(1)
    lo, hi = _boxes(rng)
    out = extension(Interval(lo, hi))
    values = function(_points(rng, lo, hi))
    assert np.all(out.contains(values)), name


def test_sin_and_cos_reach_their_crests_inside_the_box():
    out = ic.sin(Interval(np.array([1.0, -2.0, 0.1]), np.array([2.0, -1.0, 0.2])))
    assert out.hi[0] == 1.0 and out.lo[1] == -1.0 and out.hi[2] < 0.2
    assert ic.cos(Interval(-0.1, 0.1)).hi == 1.0
    assert np.all(ic.sin(Interval(0.0, 7.0)).lo == -1.0)


def test_tan_is_unbounded_across_a_pole_and_monotone_between():
    across = ic.tan(Interval(1.5, 1.7))
    assert across.lo == -math.inf and across.hi == math.inf
    between = ic.tan(Interval(-0.5, 0.5))
    assert between.lo < math.tan(-0.5) < math.tan(0.5) < between.hi < 0.55


def test_functions_outside_their_domain_claim_nothing():
    assert ic.sqrt(Interval(-1.0, 4.0)).lo == -math.inf
    assert ic.log(Interval(-1.0, 4.0)).hi == math.inf
    assert ic.sqrt(Interval(1.0, 4.0)).contains(np.array([1.0, 2.0])).all()


def test_binary_arithmetic_contains_every_value():
    rng = np.random.default_rng(2)
    a_lo, a_hi = _boxes(rng)
    b_lo, b_hi = _boxes(rng, centre=1.0)
    a, b = Interval(a_lo, a_hi), Interval(b_lo, b_hi)
    x, y = _points(rng, a_lo, a_hi), _points(rng, b_lo, b_hi)
    for out, value in ((a + b, x + y), (a - b, x - y), (a * b, x * y), (a / b, x / y), (2.0 - a, 2.0 - x),
                       (ic.maximum(a, b), np.maximum(x, y)), (ic.minimum(a, b), np.minimum(x, y)),
                       (ic.integer_power(a, 3), x ** 3), (ic.integer_power(a, 2), x ** 2)):
        assert np.all(out.contains(value))
    through_zero = Interval(1.0, 2.0) / Interval(-1.0, 1.0)
    assert through_zero.lo == -math.inf and through_zero.hi == math.inf


def test_results_are_rounded_outward():
    third = Interval(1.0) / Interval(3.0)
    assert third.lo < 1.0 / 3.0 < third.hi
    total = Interval(0.1) + Interval(0.2)
    assert total.lo < 0.30000000000000004 and total.hi > 0.3


def test_where_on_an_undecided_predicate_takes_both_branches():
    code = compile_interval_function(lambda x: jnp.where(x[0] > 0.0, x[1], -x[1]), [np.zeros(2)])
    out = code([Interval(np.array([-1.0, 1.0]), np.array([1.0, 2.0])),
                Interval(np.array([2.0, 2.0]), np.array([3.0, 3.0]))])[0][0]
    assert out.lo[0] <= -3.0 and out.hi[0] >= 3.0  # undecided: hull of both
    assert 2.0 - 1e-12 < out.lo[1] and out.hi[1] < 3.0 + 1e-12  # surely true: x1 only


@pytest.mark.parametrize("name", sorted(BUILTIN_SYSTEMS))
def test_builtin_dynamics_enclose_their_values_on_random_boxes(name):
    system = builtin_system(name)
    n = system.state_dim
    drift = compile_interval_function(lambda x: system.drift(x, jnp), [np.zeros(n)])
    matrix = compile_interval_function(lambda x: system.control_matrix(x, jnp), [np.zeros(n)])
    rng = np.random.default_rng(3)
    lo = rng.uniform(system.state_lower, system.state_upper, (500, n))
    hi = lo + rng.uniform(0.0, 0.3, (500, n))
    box = [Interval(lo[:, i], hi[:, i]) for i in range(n)]
    f, g = drift(box)[0], matrix(box)[0]
    states = lo + rng.uniform(0.0, 1.0, (500, n)) * (hi - lo)
    f_values = system.drift(states)
    g_values = system.control_matrix(states).reshape(500, -1)
    assert all(np.all(f[i].contains(f_values[:, i])) for i in range(n))
    assert all(np.all(g[k].contains(g_values[:, k])) for k in range(len(g)))


def test_a_primitive_without_an_interval_extension_is_refused():
    with pytest.raises(UnsupportedTrace):
        compile_interval_function(lambda x: jnp.fmod(x[0], 2.0), [np.zeros(1)])


def test_a_square_is_not_a_product_of_two_unknowns():
    code = compile_interval_function(lambda x: x[0] ** 2 - x[0] * x[0], [np.zeros(1)])
    out = code([Interval(-1.0, 1.0)])[0][0]
    assert out.lo >= -1.0 - 1e-12 and out.hi <= 1.0 + 1e-12  # each square is [0, 1]
