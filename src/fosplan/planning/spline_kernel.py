"""A joint path's cubic spline and its first two derivatives at once, as a compiled kernel.

:func:`fosplan.planning.profile.sample_profile` needs ``q(s)``, ``q'(s)`` and
``q''(s)`` of a :class:`~fosplan.planning.curves.JointPath` at the same path
positions; scipy evaluates the spline once per order, each call with its own search of
the intervals and its own checks. This kernel finds each position's interval once and
evaluates the cubic and its derivatives from scipy's own piecewise-polynomial
coefficients (``CubicSpline.c``, shape (4, M - 1, n), highest power first), by Horner's
rule, so the values agree with scipy's to round-off (tested). Positions outside the
knots are extrapolated from the end intervals, as scipy does; the path clips them to
[0, 1] before.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["spline_derivatives"]


@numba.njit(cache=True)
def _evaluate(x, c, s, q, dq, ddq):  # pragma: no cover
    n_seg = x.shape[0] - 1
    n = c.shape[2]
    for k in range(s.shape[0]):
        v = s[k]
        i = np.searchsorted(x, v, side="right") - 1
        i = min(max(i, 0), n_seg - 1)
        d = v - x[i]
        for j in range(n):
            c3, c2, c1, c0 = c[0, i, j], c[1, i, j], c[2, i, j], c[3, i, j]
            q[k, j] = ((c3 * d + c2) * d + c1) * d + c0
            dq[k, j] = (3.0 * c3 * d + 2.0 * c2) * d + c1
            ddq[k, j] = 6.0 * c3 * d + 2.0 * c2


def spline_derivatives(x: np.ndarray, c: np.ndarray, s: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values, first and second derivatives of a cubic piecewise polynomial at ``s``.

    Parameters
    ----------
    x : ndarray, shape (M,)
        Breakpoints, increasing.
    c : ndarray, shape (4, M - 1, n)
        Coefficients per interval, highest power first (scipy's ``PPoly.c``), in powers
        of ``s - x[i]``.
    s : ndarray, shape (K,)
        Positions.

    Returns
    -------
    q, dq, ddq : ndarray, shape (K, n)
        The polynomial and its derivatives with respect to ``s``.
    """
    s = np.ascontiguousarray(s, dtype=np.float64)
    n = c.shape[2]
    q, dq, ddq = (np.empty((s.shape[0], n)) for _ in range(3))
    _evaluate(x, c, s, q, dq, ddq)
    return q, dq, ddq
