"""Forward differences from one batched call: against an analytic Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core.numerics import ForwardDifferences


def _batch_of(calls: list[int]):
    def batch(X: np.ndarray) -> np.ndarray:
        calls.append(X.shape[0])
        x, y = X[:, 0], X[:, 1]
        return np.stack([x ** 2 * y, np.sin(x) + 3.0 * y, np.exp(y)], axis=1)
    return batch


def test_jacobian_matches_the_analytic_one_with_one_call_per_point() -> None:
    calls: list[int] = []
    fd = ForwardDifferences(_batch_of(calls), np.array([10.0, 10.0]), min_step=1e-6)
    x = np.array([0.7, -1.3])
    exact = np.array([[2 * x[0] * x[1], x[0] ** 2],
                      [np.cos(x[0]), 3.0],
                      [0.0, np.exp(x[1])]])
    np.testing.assert_allclose(fd.residuals(x), [x[0] ** 2 * x[1], np.sin(x[0]) + 3 * x[1],
                                                 np.exp(x[1])], rtol=1e-15)
    # forward differences: error of order h * f'' with h = 1e-3 |x|
    np.testing.assert_allclose(fd.jacobian(x), exact, atol=3e-3)
    assert calls == [3] and fd.n_evaluations == 1       # residual and Jacobian: one call
    fd.jacobian(x + 0.1)
    assert fd.n_evaluations == 2


def test_a_step_that_crosses_the_upper_bound_is_taken_backwards() -> None:
    seen: list[np.ndarray] = []

    def batch(X: np.ndarray) -> np.ndarray:
        seen.append(X.copy())
        return X ** 2

    x = np.array([1.0, 2.0])
    fd = ForwardDifferences(batch, np.array([1.0005, 5.0]), min_step=1e-4)
    jac = fd.jacobian(x)
    steps = np.diag(seen[0][1:] - x)
    assert steps[0] == pytest.approx(-1e-3) and steps[1] == pytest.approx(2e-3)
    assert np.all(seen[0][1:] <= fd.upper)
    np.testing.assert_allclose(np.diag(jac), 2 * x, atol=3e-3)
    np.testing.assert_array_equal(jac[0, 1], 0.0)
