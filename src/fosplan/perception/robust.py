"""Vectorised straight-line fits for many short point strips at once (internal).

Every function works on *padded* arrays of shape (S, M): row ``s`` holds one strip
of ``n_s <= M`` samples in its first columns, ``valid[s]`` marks them. Padding
values are ignored (they are replaced by zeros before any arithmetic).

:func:`huber_line_fit` minimises the objective of scikit-learn's
:class:`~sklearn.linear_model.HuberRegressor` with ``alpha = 0`` -- Huber's loss
with a concomitant scale (Owen 2007, "A robust hybrid of lasso and ridge regression",
Eq. 6; Huber 1981, Sec. 7.7):

    L(b0, b1, sigma) = sum_i [ sigma + sigma * H_eps((y_i - b0 - b1 x_i) / sigma) ],
    H_eps(z) = z^2 if |z| <= eps else 2 eps |z| - eps^2.

L is jointly convex in (b0, b1, sigma > 0). We minimise it by block descent: an
exact minimisation over sigma (closed form on sorted residuals) alternates with one
iteratively-reweighted least-squares step over (b0, b1), which is a
majorise-minimise step for the Huber loss; both steps decrease L, so the iteration
converges to the global minimum. Its rate is only linear, so after every step the
exact minimiser for the current inlier/outlier partition is computed in closed form
(:func:`_partition_solution`); once the partition is right -- typically after 1 to
5 steps -- that point satisfies the optimality conditions and the row is done. On
noise-free data, or on 4 points or fewer, the minimum lies on the boundary
sigma = 0 (a line through a subset of the points); this is detected too.
scikit-learn's estimator stays the reference implementation: the tests check that
ours reaches the same minimum or a lower one.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from fosplan.errors import ValidationError

__all__ = [
    "HuberLineFit",
    "OlsLineFit",
    "huber_consistency",
    "huber_line_fit",
    "huber_objective",
    "ols_line_fit",
]

# Floor of the scale in standardised units: keeps weights finite on noise-free data.
_SIGMA_FLOOR = 1e-12
# Scale below which (standardised units) the fit counts as exact.
_COLLAPSED = 1e-9


class HuberLineFit(NamedTuple):
    """Huber fits of S strips; every array has shape (S,)."""

    intercept: np.ndarray
    """``b0``, units of y."""
    slope: np.ndarray
    """``b1``, units of y per unit of x."""
    scale: np.ndarray
    """Concomitant scale ``sigma`` of the objective, units of y (not a consistent SD)."""
    converged: np.ndarray
    """Bool: parameter change fell below the tolerance within ``max_iter`` steps."""
    n_iter: int
    """Iterations run (the same for all rows)."""


class OlsLineFit(NamedTuple):
    """Ordinary least-squares fits of S strips; every array has shape (S,)."""

    intercept: np.ndarray
    slope: np.ndarray
    slope_stderr: np.ndarray
    """Classical standard error of the slope, ``sqrt(s^2 / Sxx)``, ``s^2 = RSS / (n - 2)``."""
    n: np.ndarray
    """Samples used (int)."""


@functools.lru_cache(maxsize=32)
def huber_consistency(epsilon: float) -> float:
    """Factor turning the concomitant Huber scale into a Gaussian standard deviation.

    At the minimum of ``L`` the scale solves ``mean(min(r^2 / sigma^2, eps^2)) = 1``.
    For residuals ``r ~ N(0, s^2)`` that gives ``sigma = s / t`` with ``t`` the root of
    ``E[min(t^2 X^2, eps^2)] = 1``, ``X ~ N(0, 1)``; this returns ``t``
    (``t = 1.49`` for ``eps = 1.35``).

    Parameters
    ----------
    epsilon : float
        Huber threshold, > 1 (in units of the scale).

    Returns
    -------
    float
        ``t > 1``; ``t * sigma`` estimates the standard deviation of Gaussian residuals.
    """
    eps = float(epsilon)
    if not eps > 1.0:
        raise ValidationError(f"epsilon = {eps:g} must be > 1")

    def excess(t: float) -> float:
        a = eps / t
        tail = 0.5 * math.erfc(a / math.sqrt(2.0))  # P(X > a)
        inner = (1.0 - 2.0 * tail) - 2.0 * a * math.exp(-0.5 * a * a) / math.sqrt(2.0 * math.pi)
        return t * t * inner + 2.0 * eps * eps * tail - 1.0

    from scipy import optimize  # lazy: only needed once per epsilon

    # excess(1) = E[min(X^2, eps^2)] - 1 < 0 and excess(t) -> eps^2 - 1 > 0 as t grows.
    hi = 2.0
    while excess(hi) <= 0.0:
        hi *= 2.0
    return float(optimize.brentq(excess, 1.0, hi, xtol=1e-14, rtol=1e-14))


def _zeroed(a: np.ndarray, valid: np.ndarray) -> np.ndarray:
    return np.where(valid, a, 0.0)


def _row_median(y: np.ndarray, valid: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Median of the valid entries of each row (faster than nanmedian on small rows)."""
    srt = np.sort(np.where(valid, y, np.inf), axis=1)
    lo = np.take_along_axis(srt, ((n - 1) // 2)[:, None], axis=1)[:, 0]
    hi = np.take_along_axis(srt, (n // 2)[:, None], axis=1)[:, 0]
    return 0.5 * (lo + hi)


def _weighted_line(x: np.ndarray, y: np.ndarray, wt: np.ndarray) -> tuple[np.ndarray, ...]:
    """Weighted least-squares line per row; ``wt`` is 0 on padding. Returns b0, b1."""
    sw = wt.sum(axis=1)
    xm = (wt * x).sum(axis=1) / sw
    ym = (wt * y).sum(axis=1) / sw
    dx = x - xm[:, None]
    sxx = (wt * dx * dx).sum(axis=1)
    sxy = (wt * dx * (y - ym[:, None])).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = sxy / sxx
    return ym - b1 * xm, b1


def _scale_step(absr: np.ndarray, valid: np.ndarray, n: np.ndarray, eps: float) -> np.ndarray:
    """Exact minimiser of L over sigma for fixed residuals, per row.

    dL/dsigma = n - sum_{|r| <= eps sigma} r^2 / sigma^2 - eps^2 #{|r| > eps sigma}
    increases with sigma, so its root is unique. With |r| sorted ascending (a_1..a_n)
    and the first m samples inside the threshold, the root is
    sigma_m^2 = S_m / (n - eps^2 (n - m)), S_m = a_1^2 + ... + a_m^2; the right m is
    the one whose sigma_m is consistent: a_m <= eps sigma_m <= a_{m+1}.
    """
    s_rows, m_cols = absr.shape
    a = np.sort(np.where(valid, absr, np.inf), axis=1)
    cum = np.zeros((s_rows, m_cols + 1))
    np.cumsum(np.where(np.isfinite(a), a * a, 0.0), axis=1, out=cum[:, 1:])
    m = np.arange(m_cols + 1)[None, :]
    nn = n[:, None].astype(np.float64)
    denom = nn - eps * eps * (nn - m)
    feasible = (m <= nn) & (denom > 0.0)
    sig = np.sqrt(np.where(feasible, cum, 0.0) / np.where(feasible, denom, 1.0))
    padded = np.concatenate([np.zeros((s_rows, 1)), a, np.full((s_rows, 1), np.inf)], axis=1)
    lo = padded[:, : m_cols + 1]  # a_m (a_0 = 0)
    hi = padded[:, 1:]  # a_{m+1} (inf past the last sample)
    es = eps * sig
    ok = feasible & (lo <= es * (1.0 + 1e-12)) & (hi >= es * (1.0 - 1e-12))
    rows = np.arange(s_rows)
    pick = sig[rows, np.argmax(ok, axis=1)]
    # No consistent segment only through round-off: fall back to the all-inlier root.
    fallback = np.sqrt(cum[rows, n] / np.maximum(n, 1))
    return np.where(ok.any(axis=1), pick, fallback)


def _partition_solution(
    x: np.ndarray,
    y: np.ndarray,
    valid: np.ndarray,
    n: np.ndarray,
    b0: np.ndarray,
    b1: np.ndarray,
    sigma: np.ndarray,
    eps: float,
) -> tuple[np.ndarray, ...]:
    """Exact minimiser of L for the inlier/outlier partition of the current iterate.

    With inliers I (|r| <= eps sigma) and outliers O of sign s fixed, the
    stationarity conditions of L are

        X_I^T (y_I - X_I b) + eps sigma X_O^T s = 0,
        (n - eps^2 |O|) sigma^2 = sum_I r_i^2,

    so ``b = b_I + sigma g`` with ``b_I`` the least-squares line of the inliers and
    ``g = eps (X_I^T X_I)^-1 X_O^T s``, and sigma is the positive root of a quadratic.
    If the partition this solution induces is the assumed one, the point is
    stationary, hence the global minimum of the convex L (Huber 1981, Sec. 7.8,
    describes the same finite-step idea for a fixed scale). Returns b0, b1, sigma and
    a bool mask of the rows where the solution is consistent.
    """
    r = y - b0[:, None] - b1[:, None] * x
    inl = valid & (np.abs(r) <= eps * sigma[:, None] + 1e-12)  # + round-off
    sgn = np.where(valid & ~inl, np.sign(r), 0.0)
    fi = inl.astype(np.float64)
    ni = fi.sum(axis=1)
    sx, sxx = (fi * x).sum(axis=1), (fi * x * x).sum(axis=1)
    sy, sxy = (fi * y).sum(axis=1), (fi * x * y).sum(axis=1)
    so, sox = sgn.sum(axis=1), (sgn * x).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        det = ni * sxx - sx * sx
        bi0 = (sxx * sy - sx * sxy) / det
        bi1 = (ni * sxy - sx * sy) / det
        g0 = eps * (sxx * so - sx * sox) / det
        g1 = eps * (ni * sox - sx * so) / det
        r0 = (y - bi0[:, None] - bi1[:, None] * x) * fi
        a = (g0[:, None] + g1[:, None] * x) * fi
        qa, qb, qc = (r0 * r0).sum(axis=1), (r0 * a).sum(axis=1), (a * a).sum(axis=1)
        q = n - eps * eps * (n - ni) - qc
        disc = qb * qb + q * qa
        # Inliers exactly on a line (noise-free data, or few points): the minimum may
        # lie on the boundary sigma = 0, where L is 2 eps sum |r_i| (least absolute
        # deviations). It is optimal there if L grows with sigma (q >= 0) and the LAD
        # subgradient condition holds: multipliers u in [-1, 1] with
        # X_I^T u = -X_O^T s. For two inliers u = -a / eps is the only solution; three
        # or more exactly collinear points are accepted as the exact line (they do not
        # occur in noisy data; in noise-free data they are the surface).
        exact_fit = qa <= 1e-24 * np.maximum(ni, 1.0)
        # Otherwise the positive root of q s^2 + 2 qb s - qa = 0, without cancellation.
        sig = np.where(exact_fit, 0.0, qa / (qb + np.sqrt(disc)))
        p0, p1 = bi0 + sig * g0, bi1 + sig * g1
        res = y - p0[:, None] - p1[:, None] * x
        band = eps * sig[:, None]
        slack = 1e-9 * band + 1e-12  # round-off, in standardised units
        fits_in = ~inl | (np.abs(res) <= band + slack)
        fits_out = ~(valid & ~inl) | ((np.abs(res) >= band - slack) & (np.sign(res) == sgn))
        lad_ok = (q >= 0) & (
            (ni >= 3) | (np.where(inl, np.abs(a), 0.0) <= eps * (1.0 + 1e-9)).all(axis=1)
        )
    regular = ~exact_fit & (disc >= 0) & np.isfinite(sig) & (sig > _SIGMA_FLOOR)
    ok = (
        (ni >= 2)
        & (det > 1e-12 * np.maximum(ni * sxx, 1e-300))
        & (regular | (exact_fit & lad_ok))
        & (fits_in & fits_out).all(axis=1)
    )
    return p0, p1, sig, ok


def huber_line_fit(
    x: np.ndarray,
    y: np.ndarray,
    valid: np.ndarray,
    *,
    epsilon: float = 1.35,
    max_iter: int = 200,
    tol: float = 1e-10,
) -> HuberLineFit:
    """Huber regression ``y ~ b0 + b1 x`` with concomitant scale, for S strips at once.

    Parameters
    ----------
    x, y : ndarray, shape (S, M)
        Samples; entries where ``valid`` is False are ignored.
    valid : ndarray of bool, shape (S, M)
        Mask of real samples; each row needs >= 2 samples with distinct ``x``.
    epsilon : float
        Huber threshold in units of the scale (> 1); scikit-learn's default 1.35
        gives 95 % efficiency on Gaussian noise.
    max_iter : int
        Iteration cap.
    tol : float
        Convergence threshold on the change of (b0, b1, sigma) in standardised units
        (x and y each divided by a robust spread of the row).

    Returns
    -------
    HuberLineFit
        Parameters in the units of ``x`` and ``y``.
    """
    valid = np.asarray(valid, dtype=bool)
    n = valid.sum(axis=1)
    x = _zeroed(np.asarray(x, dtype=np.float64), valid)
    y = _zeroed(np.asarray(y, dtype=np.float64), valid)
    # Standardise every row (the estimator is affine equivariant, this only helps
    # conditioning): x by mean and standard deviation, y by median and mean |y - med|.
    xm = x.sum(axis=1) / n
    xs = np.sqrt(_zeroed((x - xm[:, None]) ** 2, valid).sum(axis=1) / n)
    xs = np.where(xs > 0, xs, 1.0)
    ymed = _row_median(y, valid, n)
    ys = _zeroed(np.abs(y - ymed[:, None]), valid).sum(axis=1) / n
    ys = np.where(ys > 0, ys, 1.0)
    xt = _zeroed((x - xm[:, None]) / xs[:, None], valid)
    yt = _zeroed((y - ymed[:, None]) / ys[:, None], valid)

    b0, b1 = _weighted_line(xt, yt, valid.astype(np.float64))  # start from least squares
    sigma = np.ones(len(n))
    converged = np.zeros(len(n), dtype=bool)
    act = np.arange(len(n))  # rows still iterating; finished rows drop out
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        xa, ya, va, na = xt[act], yt[act], valid[act], n[act]
        a0, a1, sa = b0[act], b1[act], sigma[act]
        absr = np.abs(ya - a0[:, None] - a1[:, None] * xa)
        s_new = np.maximum(_scale_step(absr, va, na, epsilon), _SIGMA_FLOOR)
        c = (epsilon * s_new)[:, None]
        wt = np.where(absr <= c, 1.0, c / np.maximum(absr, 1e-300)) * va
        n0, n1 = _weighted_line(xa, ya, wt)
        change = np.maximum.reduce([np.abs(n0 - a0), np.abs(n1 - a1), np.abs(s_new - sa)])
        # Jump to the exact minimum once the IRLS iterate has the right partition; if
        # it has not, the partition of that candidate is tried once (active-set step).
        p0, p1, ps, exact = _partition_solution(xa, ya, va, na, n0, n1, s_new, epsilon)
        retry = ~exact & np.isfinite(p0) & np.isfinite(p1) & np.isfinite(ps)
        if retry.any():
            q0, q1, qs, ex2 = _partition_solution(
                xa,
                ya,
                va,
                na,
                np.where(retry, p0, n0),
                np.where(retry, p1, n1),
                np.where(retry, ps, s_new),
                epsilon,
            )
            take = retry & ex2
            p0, p1, ps = np.where(take, q0, p0), np.where(take, q1, p1), np.where(take, qs, ps)
            exact = exact | take
        b0[act] = np.where(exact, p0, n0)
        b1[act] = np.where(exact, p1, n1)
        sigma[act] = np.where(exact, ps, s_new)
        # A scale at the floor means the line passes exactly through a subset of the
        # points (noise-free data, or n <= 4 where Huber's scale collapses): the
        # minimum lies on the boundary sigma -> 0 and the iterate is final.
        fin = exact | (change < tol) | (s_new <= _COLLAPSED)
        converged[act[fin]] = True
        act = act[~fin]
        if act.size == 0:
            break
    slope = b1 * ys / xs
    intercept = ymed + ys * b0 - slope * xm
    return HuberLineFit(intercept, slope, sigma * ys, converged & np.isfinite(slope), it)


def huber_objective(
    x: np.ndarray, y: np.ndarray, intercept: float, slope: float, scale: float, epsilon: float
) -> float:
    """Value of the concomitant-scale Huber objective ``L`` for one strip (tests, diagnostics).

    Parameters
    ----------
    x, y : ndarray, shape (n,)
        Samples.
    intercept, slope, scale : float
        Line ``b0 + b1 x`` and scale ``sigma > 0``.
    epsilon : float
        Huber threshold.

    Returns
    -------
    float
        ``sum_i sigma + sigma H_eps(r_i / sigma)`` in units of y.
    """
    z = np.abs(np.asarray(y) - intercept - slope * np.asarray(x)) / scale
    h = np.where(z <= epsilon, z * z, 2.0 * epsilon * z - epsilon * epsilon)
    return float(np.sum(scale + scale * h))


def ols_line_fit(x: np.ndarray, y: np.ndarray, valid: np.ndarray) -> OlsLineFit:
    """Least-squares line with the classical slope standard error, for S strips at once.

    Parameters
    ----------
    x, y : ndarray, shape (S, M)
        Samples; entries where ``valid`` is False are ignored.
    valid : ndarray of bool, shape (S, M)
        Samples to use; rows with fewer than 3 samples or no spread in ``x`` (beyond
        round-off) give a NaN slope and standard error.

    Returns
    -------
    OlsLineFit
    """
    valid = np.asarray(valid, dtype=bool)
    vw = valid.astype(np.float64)
    n = valid.sum(axis=1)
    x = _zeroed(np.asarray(x, dtype=np.float64), valid)
    y = _zeroed(np.asarray(y, dtype=np.float64), valid)
    with np.errstate(divide="ignore", invalid="ignore"):
        xm = x.sum(axis=1) / n
        ym = y.sum(axis=1) / n
        dx = (x - xm[:, None]) * vw
        dy = (y - ym[:, None]) * vw
        sxx = (dx * dx).sum(axis=1)
        slope = (dx * dy).sum(axis=1) / sxx
        res = dy - slope[:, None] * dx
        rss = (res * res).sum(axis=1)
        stderr = np.sqrt(rss / (n - 2) / sxx)
    # No spread in x beyond round-off (1e-10 of the largest |x|) leaves the slope undefined.
    xmax = np.abs(x).max(axis=1)
    bad = (n < 3) | ~(sxx > n * (1e-10 * xmax) ** 2)
    slope = np.where(bad, np.nan, slope)
    stderr = np.where(bad, np.nan, stderr)
    return OlsLineFit(ym - slope * xm, slope, stderr, n)
