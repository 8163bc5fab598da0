"""The vectorised line fits against their references (scikit-learn, scipy, calculus)."""

from __future__ import annotations

import types

import numpy as np
import pytest
from scipy import stats
from sklearn.linear_model import HuberRegressor

from fosplan.perception import robust


def _problems(rng: np.random.Generator, sizes: list[int]) -> tuple[np.ndarray, ...]:
    """Strips of various lengths padded into (S, M): line + 1 mm noise + 10 % outliers."""
    m = max(sizes)
    x = rng.uniform(0.03, 0.2, (len(sizes), m))
    slope = rng.uniform(-0.5, 0.3, len(sizes))[:, None]
    y = 0.01 + slope * x + rng.normal(0.0, 1e-3, x.shape)
    bad = rng.random(x.shape) < 0.1
    y[bad] += rng.choice([-0.05, 0.05], int(bad.sum()))
    valid = np.arange(m)[None, :] < np.asarray(sizes)[:, None]
    x[~valid], y[~valid] = 123.0, -456.0  # padding must be ignored
    return x, y, valid


def _sklearn_huber(x: np.ndarray, y: np.ndarray, eps: float) -> tuple[float, float, float]:
    """HuberRegressor (alpha = 0) on standardised data, mapped back: b0, b1, sigma."""
    xm, xs = x.mean(), x.std()
    ym = float(np.median(y))
    ys = float(np.mean(np.abs(y - ym)))
    hr = HuberRegressor(epsilon=eps, alpha=0.0, max_iter=2000, tol=1e-10)
    hr.fit(((x - xm) / xs)[:, None], (y - ym) / ys)
    b1 = float(hr.coef_[0]) * ys / xs
    return ym + ys * float(hr.intercept_) - b1 * xm, b1, float(hr.scale_) * ys


@pytest.mark.parametrize("eps", [1.35, 2.0])
def test_irls_reaches_the_huber_regressor_minimum(eps: float) -> None:
    rng = np.random.default_rng(31)
    sizes = [5, 8, 12, 30, 100, 400, 400, 1000]
    x, y, valid = _problems(rng, sizes)
    fit = robust.huber_line_fit(x, y, valid, epsilon=eps)
    assert fit.converged.all()
    for s, n in enumerate(sizes):
        xs, ys = x[s, :n], y[s, :n]
        b0, b1, sig = _sklearn_huber(xs, ys, eps)
        ours = robust.huber_objective(xs, ys, fit.intercept[s], fit.slope[s], fit.scale[s], eps)
        ref = robust.huber_objective(xs, ys, b0, b1, sig, eps)
        # Our minimum is at least as low as L-BFGS-B's (which stops at its gradient
        # tolerance) and the parameters agree to that tolerance.
        assert ours <= ref + 1e-12 * abs(ref)
        assert fit.slope[s] == pytest.approx(b1, rel=1e-4, abs=1e-6)
        assert fit.scale[s] == pytest.approx(sig, rel=1e-4)


def test_solution_is_stationary() -> None:
    # Central finite differences of the objective vanish at the returned minimum.
    rng = np.random.default_rng(32)
    x, y, valid = _problems(rng, [200])
    fit = robust.huber_line_fit(x, y, valid)
    xs, ys = x[0], y[0]
    p = np.array([fit.intercept[0], fit.slope[0], fit.scale[0]])

    def loss(q: np.ndarray) -> float:
        return robust.huber_objective(xs, ys, q[0], q[1], q[2], 1.35)

    for i, h in enumerate((1e-7, 1e-6, 1e-8)):
        d = np.zeros(3)
        d[i] = h
        grad = (loss(p + d) - loss(p - d)) / (2 * h)
        # Against the objective's curvature scale n / sigma (~ 2e5 here): flat to 1e-6.
        assert abs(grad) < 1e-6 * len(xs) / fit.scale[0], (i, grad)


def test_padding_does_not_change_the_fit() -> None:
    rng = np.random.default_rng(33)
    sizes = [9, 50, 300]
    x, y, valid = _problems(rng, sizes)
    together = robust.huber_line_fit(x, y, valid)
    for s, n in enumerate(sizes):
        alone = robust.huber_line_fit(x[s : s + 1, :n], y[s : s + 1, :n], valid[s : s + 1, :n])
        assert alone.slope[0] == pytest.approx(together.slope[s], rel=1e-12, abs=1e-14)


def test_noise_free_line_is_exact() -> None:
    x = np.linspace(0.03, 0.2, 40)[None, :]
    y = 0.002 - 0.3 * x
    fit = robust.huber_line_fit(x, y, np.ones_like(x, dtype=bool))
    assert fit.converged[0]
    assert fit.slope[0] == pytest.approx(-0.3, abs=1e-12)


def test_consistency_factor() -> None:
    # t solves E[min(t^2 X^2, eps^2)] = 1: check by quadrature, then on data.
    t = robust.huber_consistency(1.35)
    z = np.linspace(-12, 12, 400_001)
    pdf = np.exp(-0.5 * z * z) / np.sqrt(2 * np.pi)
    integral = np.sum(np.minimum((t * z) ** 2, 1.35**2) * pdf) * (z[1] - z[0])
    assert integral == pytest.approx(1.0, abs=1e-9)
    rng = np.random.default_rng(34)
    x = rng.uniform(0, 1, (1, 20_000))
    y = 0.5 * x + rng.normal(0, 2e-3, x.shape)
    fit = robust.huber_line_fit(x, y, np.ones_like(x, dtype=bool))
    # t * sigma estimates the noise SD; its sampling error over 20 000 points is
    # ~0.6 %, so 3 % is generous but catches a missing factor (t = 1.47).
    assert t * fit.scale[0] == pytest.approx(2e-3, rel=0.03)


def test_consistency_factor_rejects_small_epsilon() -> None:
    from fosplan.errors import ValidationError

    with pytest.raises(ValidationError, match="epsilon = 1 must be > 1"):
        robust.huber_consistency(1.0)


def test_ols_matches_scipy_linregress() -> None:
    rng = np.random.default_rng(35)
    x, y, valid = _problems(rng, [6, 40, 200])
    fit = robust.ols_line_fit(x, y, valid)
    for s in range(3):
        ref = stats.linregress(x[s, valid[s]], y[s, valid[s]])
        assert fit.slope[s] == pytest.approx(ref.slope, rel=1e-12)
        assert fit.intercept[s] == pytest.approx(ref.intercept, rel=1e-10)
        assert fit.slope_stderr[s] == pytest.approx(ref.stderr, rel=1e-10)
        assert fit.n[s] == valid[s].sum()


def test_ols_undefined_cases_are_nan() -> None:
    x = np.array([[0.1, 0.2, 0.0], [0.1, 0.1, 0.1]])
    y = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 2.0]])
    valid = np.array([[True, True, False], [True, True, True]])  # 2 points; no x spread
    fit = robust.ols_line_fit(x, y, valid)
    assert np.isnan(fit.slope).all() and np.isnan(fit.slope_stderr).all()


def test_irls_and_sklearn_solvers_give_the_same_curvature(surf: types.ModuleType) -> None:
    from fosplan.perception import GraspFrame, RobustStripEstimator, StripGeometry

    rng = np.random.default_rng(36)
    clean = surf.package_cloud(rng, [surf.tilted(a) for a in (0.1, 0.3, -0.05, 0.2)])
    cloud, _ = surf.add_noise_outliers(rng, clean)
    args = (cloud, GraspFrame(center=np.zeros(3)), StripGeometry(d_c=0.03, d_f=0.2))
    ours = RobustStripEstimator().estimate(*args)
    ref = RobustStripEstimator(huber_solver="sklearn").estimate(*args)
    assert ours.all_ok and ref.all_ok
    np.testing.assert_array_equal(ours.n_points, ref.n_points)  # the same inliers ...
    np.testing.assert_allclose(ours.theta, ref.theta, rtol=0, atol=1e-12)  # ... same refit


def test_small_noise_free_and_tied_strips_converge() -> None:
    # 3 to 11 points, some noise-free (the scale collapses to 0: an exact line through
    # a subset, the least-absolute-deviations limit of the objective), some with tied
    # w or a gross outlier: every row converges and none does worse than sklearn.
    rng = np.random.default_rng(37)
    s_rows, m = 1500, 11
    sizes = rng.integers(3, m + 1, s_rows)
    x = rng.uniform(0.03, 0.2, (s_rows, m))
    x[::5, 1] = x[::5, 0]
    noise = rng.choice([0.0, 1e-4, 1e-2], s_rows)[:, None]
    y = -0.1 * x + rng.normal(0.0, 1.0, x.shape) * noise
    y[::7] = 0.0
    y[::11, 0] += 0.1
    valid = np.arange(m)[None, :] < sizes[:, None]
    fit = robust.huber_line_fit(x, y, valid)
    assert fit.converged.all()
    for s in range(0, s_rows, 50):
        n = sizes[s]
        if fit.scale[s] < 1e-9:
            continue  # collapsed: L-BFGS-B cannot follow sigma to its bound
        ours = robust.huber_objective(
            x[s, :n], y[s, :n], fit.intercept[s], fit.slope[s], fit.scale[s], 1.35
        )
        b0, b1, sig = _sklearn_huber(x[s, :n], y[s, :n], 1.35)
        assert ours <= robust.huber_objective(x[s, :n], y[s, :n], b0, b1, sig, 1.35) * (1 + 1e-9)


def test_marker_sized_frames_never_fail() -> None:
    from fosplan.perception import EdgeStatus, GraspFrame, RobustStripEstimator, StripGeometry

    rng = np.random.default_rng(38)
    frames = []
    for k in range(300):
        n = int(rng.integers(8, 38))
        pts = np.c_[rng.uniform(-0.2, 0.2, (n, 2)), rng.normal(0.0, 3e-4 * (k % 2), n)]
        pts[:, 2] -= 0.1 * np.abs(pts[:, :2]).max(axis=1)
        frames.append(pts)
    est = RobustStripEstimator(min_points=3)
    res = est.estimate_many(
        frames, GraspFrame(center=np.zeros(3)), StripGeometry(d_c=0.03, d_f=0.2, half_width=0.05)
    )
    statuses = {s for r in res for s in r.status}
    assert EdgeStatus.FIT_FAILED not in statuses and EdgeStatus.OK in statuses
