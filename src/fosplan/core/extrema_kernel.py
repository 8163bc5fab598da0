"""Extrema of a trajectory's quintic Hermite interpolant, as a compiled kernel.

:meth:`fosplan.core.trajectory.Trajectory.extrema_by_order` bounds every sample
interval's polynomial by its Bernstein coefficients and searches the intervals that may
reach beyond the extreme samples; in numpy that is a few dozen array operations and a
batch of companion-matrix eigenvalue problems per call, about 2 ms for a 1-s trajectory,
and the planner's limit checks call it for every candidate time law. This kernel does
the same per interval and joint in one compiled loop.

The arithmetic is that of the numpy path (the same coefficients, Bernstein bound and
candidate points: the interval's ends and the real roots of the derivative in [0, 1]),
except for the roots of degree 3 and 4: the numpy path takes the real parts of the
companion matrix's eigenvalues, this kernel brackets the real roots between the
critical points (the roots of the next derivative, recursively) and bisects them to
machine precision. The extreme values therefore agree to round-off (tested to 1e-12
of the value's scale) and their times to the precision of the roots.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fosplan.core.checks import kernel_input

__all__ = ["extrema"]

#: Bisection steps per bracketed root (the bracket is at most [0, 1]: 2^-60 < 1e-18).
_BISECT = 60
#: Largest polynomial degree handled (the quintic).
_MAX_DEGREE = 5


@numba.njit(cache=True)
def _horner(c, n, s):  # pragma: no cover
    """Value at ``s`` of ``sum_{i <= n} c[i] s^i``."""
    v = 0.0
    for p in range(n, -1, -1):
        v = v * s + c[p]
    return v


@numba.njit(cache=True)
def _roots_unit(c, n, out):  # pragma: no cover
    """Real roots in [0, 1] of ``sum_{i <= n} c[i] s^i`` (where it changes sign) into out.

    Returns their number (n <= 5). The derivatives of order ``n - 1``, ..., 1 are taken
    in turn from the linear one up: the roots of each split [0, 1] into intervals on
    which the next one is monotone, and each interval that brackets a sign change is
    bisected. (A loop rather than a recursion: it compiles several times faster.)
    """
    while n > 0 and c[n] == 0.0:
        n -= 1
    if n == 0:
        return 0
    # der[m]: the derivative of order n - m, of degree m (der[n] is the polynomial)
    der = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        der[n, i] = c[i]
    for m in range(n - 1, 0, -1):
        for i in range(m + 1):
            der[m, i] = der[m + 1, i + 1] * (i + 1)
    crit = np.empty(n + 1)
    roots = np.empty(n + 1)
    k = 0  # roots of der[1] (linear)
    if der[1, 1] != 0.0:
        r = -der[1, 0] / der[1, 1]
        if 0.0 <= r <= 1.0:
            roots[0] = r
            k = 1
    for m in range(2, n + 1):
        # der[m]'s roots from the roots of its derivative der[m - 1] (in roots[:k])
        poly = der[m]
        crit[0] = 0.0
        for i in range(k):
            crit[i + 1] = roots[i]
        crit[k + 1] = 1.0
        found = 0
        for i in range(k + 1):
            a, b = crit[i], crit[i + 1]
            fa, fb = _horner(poly, m, a), _horner(poly, m, b)
            if fa == 0.0:
                if found == 0 or out[found - 1] != a:
                    out[found] = a
                    found += 1
                continue
            if fa * fb > 0.0 or fb == 0.0:
                continue
            for _ in range(_BISECT):
                mid = 0.5 * (a + b)
                if mid <= a or mid >= b:
                    break
                fm = _horner(poly, m, mid)
                if fm == 0.0:
                    a = b = mid
                    break
                if (fm > 0.0) == (fa > 0.0):
                    a, fa = mid, fm
                else:
                    b = mid
            out[found] = 0.5 * (a + b)
            found += 1
        if _horner(poly, m, 1.0) == 0.0 and (found == 0 or out[found - 1] != 1.0):
            out[found] = 1.0
            found += 1
        for i in range(found):
            roots[i] = out[i]
        k = found
    for i in range(k):
        out[i] = roots[i]
    return k


@numba.njit(cache=True)
def _quadratic_roots(f, out):  # pragma: no cover
    """The two candidate roots of ``f[0] + f[1] s + f[2] s^2``, as the numpy path takes them.

    The cancellation-free closed form; a complex pair gives its real part twice; a
    vanishing leading coefficient is replaced by ``1e-13`` of the largest one.
    """
    scale = max(abs(f[0]), abs(f[1]), abs(f[2]))
    floor = 1e-13 * scale if scale > 0 else 1.0
    lead = f[2] if abs(f[2]) > floor else math.copysign(floor, f[2])
    c0, c1 = f[0], f[1]
    disc = c1 * c1 - 4.0 * lead * c0
    if disc >= 0.0:
        root = math.sqrt(disc)
        qq = -0.5 * (c1 + math.copysign(root, c1))
        out[0] = qq / lead
        out[1] = 0.0 if qq == 0.0 else c0 / qq
    else:
        out[0] = out[1] = -c1 / (2.0 * lead)
    for i in range(2):
        v = out[i]
        if math.isnan(v):
            v = 0.0
        out[i] = min(max(v, 0.0), 1.0)
    return 2


@numba.njit(cache=True)
def _extrema(t, q, qd, qdd, quintic, bern, fac, orders, lo, t_lo, hi, t_hi):  # pragma: no cover
    """Per order ``orders[o]``: lo/hi (o, n) start at the extreme samples, updated in place."""
    n_int = t.shape[0] - 1
    n = q.shape[1]
    n_o = orders.shape[0]
    b = np.empty(6)
    c = np.empty(6)
    e = np.empty(6)
    de = np.empty(5)
    cand = np.empty(7)
    roots = np.empty(6)
    best_hi = np.full((n_o, n), -np.inf)
    best_lo = np.full((n_o, n), np.inf)
    when_hi = np.zeros((n_o, n))
    when_lo = np.zeros((n_o, n))
    for k in range(n_int):
        h = t[k + 1] - t[k]
        h2 = h * h
        for j in range(n):
            b[0], b[1], b[2] = q[k, j], h * qd[k, j], h2 * qdd[k, j]
            b[3], b[4], b[5] = q[k + 1, j], h * qd[k + 1, j], h2 * qdd[k + 1, j]
            for p in range(6):
                acc = 0.0
                for r in range(6):
                    acc += quintic[p, r] * b[r]
                c[p] = acc
            for o in range(n_o):
                order = orders[o]
                m = 5 - order
                ho = h ** order
                for i in range(m + 1):
                    e[i] = c[i + order] * (fac[order, i] / ho)
                b_max, b_min = -np.inf, np.inf
                for r in range(m + 1):
                    acc = 0.0
                    for i in range(r + 1):
                        acc += bern[order, r, i] * e[i]
                    b_max = max(b_max, acc)
                    b_min = min(b_min, acc)
                if not (b_max > hi[o, j] or b_min < lo[o, j]):
                    continue
                for i in range(m):
                    de[i] = e[i + 1] * (i + 1)
                cand[0], cand[1] = 0.0, 1.0
                if m - 1 == 2:
                    k_r = _quadratic_roots(de, roots)
                else:
                    k_r = _roots_unit(de, m - 1, roots)
                for i in range(k_r):
                    cand[2 + i] = roots[i]
                v_hi, v_lo = -np.inf, np.inf
                s_hi = s_lo = 0.0
                for i in range(2 + k_r):
                    v = _horner(e, m, cand[i])
                    if v > v_hi:
                        v_hi, s_hi = v, cand[i]
                    if v < v_lo:
                        v_lo, s_lo = v, cand[i]
                if v_hi > best_hi[o, j]:
                    best_hi[o, j], when_hi[o, j] = v_hi, t[k] + s_hi * h
                if v_lo < best_lo[o, j]:
                    best_lo[o, j], when_lo[o, j] = v_lo, t[k] + s_lo * h
    for o in range(n_o):
        for j in range(n):
            if best_hi[o, j] > hi[o, j]:
                hi[o, j], t_hi[o, j] = best_hi[o, j], when_hi[o, j]
            if best_lo[o, j] < lo[o, j]:
                lo[o, j], t_lo[o, j] = best_lo[o, j], when_lo[o, j]


def _constants() -> tuple[np.ndarray, np.ndarray]:
    """Per order (0, 1, 2): derivative factors (3, 6) and Bernstein matrices (3, 6, 6)."""
    fac = np.zeros((3, 6))
    bern = np.zeros((3, 6, 6))
    for order in range(3):
        m = 5 - order
        fac[order, :m + 1] = [math.perm(i + order, order) for i in range(m + 1)]
        for k in range(m + 1):
            for i in range(k + 1):
                bern[order, k, i] = math.comb(k, i) / math.comb(m, i)
    return fac, bern


# read-only once here: kernel_input passes them through without a view at every call
_FAC, _BERN = (kernel_input(a) for a in _constants())


def extrema(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
            quintic: np.ndarray, orders: tuple[int, ...]
            ) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Smallest and largest value of the interpolant's derivatives of ``orders``, and when.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, increasing.
    q, qd, qdd : ndarray, shape (T, n)
        Positions (rad), velocities (rad/s), accelerations (rad/s^2) at the samples.
    quintic : ndarray, shape (6, 6)
        The quintic Hermite basis (powers by rows).
    orders : tuple of {0, 1, 2}
        Derivative orders.

    Returns
    -------
    dict
        ``{order: (lo, t_lo, hi, t_hi)}``, arrays of shape (n,), as
        :meth:`fosplan.core.trajectory.Trajectory.extrema_by_order` returns them.
    """
    ends = [(q, qd, qdd)[o] for o in orders]
    cols = np.arange(q.shape[1])
    i_lo = [x.argmin(axis=0) for x in ends]
    i_hi = [x.argmax(axis=0) for x in ends]
    lo = np.array([x[i, cols] for x, i in zip(ends, i_lo, strict=True)])
    hi = np.array([x[i, cols] for x, i in zip(ends, i_hi, strict=True)])
    t_lo = np.array([t[i] for i in i_lo], dtype=np.float64)
    t_hi = np.array([t[i] for i in i_hi], dtype=np.float64)
    ki = kernel_input  # the inputs read-only: one compiled variant whoever calls
    _extrema(ki(t), ki(q), ki(qd), ki(qdd), ki(quintic), ki(_BERN), ki(_FAC),
             ki(orders, np.int64), lo, t_lo, hi, t_hi)
    return {o: (lo[k], t_lo[k], hi[k], t_hi[k]) for k, o in enumerate(orders)}
