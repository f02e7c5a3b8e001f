"""The shared finite-difference checker checks: it passes on Crocoddyl's own model and catches wrong derivatives."""

import crocoddyl
import numpy as np
import pytest

from derivative_checks import check_action_model, check_gradient, numeric_jacobian


def test_numeric_jacobian_of_a_known_function():
    f = lambda x: np.array([x[0] ** 2, np.sin(x[1]) * x[0]])  # noqa: E731
    x = np.array([0.7, -0.3])
    expected = np.array([[2 * x[0], 0.0], [np.sin(x[1]), x[0] * np.cos(x[1])]])
    np.testing.assert_allclose(numeric_jacobian(f, x), expected, rtol=1e-7, atol=1e-8)


def test_a_wrong_gradient_is_caught():
    f = lambda x: float(x @ x)  # noqa: E731
    x = np.array([0.5, -1.0, 2.0])
    check_gradient(f, 2 * x, x, rtol=1e-6, atol=1e-8)
    with pytest.raises(AssertionError):
        check_gradient(f, 2 * x + np.array([0.0, 1e-3, 0.0]), x, rtol=1e-6, atol=1e-8)


def test_crocoddyls_own_model_passes():
    model = crocoddyl.ActionModelUnicycle()
    rng = np.random.default_rng(0)
    for _ in range(3):
        check_action_model(model, rng.normal(size=3), rng.normal(size=2), rtol=1e-5, atol=1e-6)
