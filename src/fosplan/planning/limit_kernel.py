"""The dense limit check of a time law on a joint path, as one compiled loop.

:func:`fosplan.planning.limit_check.check_limits` samples a TOPP-RA law densely (1 kHz
and both sides of every grid time) and takes the largest joint speed ``|q'(s) sd|``
and acceleration ``|q''(s) sd^2 + q'(s) sdd|`` of each joint. In numpy that is a
:meth:`~fosplan.planning.profile.PathProfile.evaluate`, a spline evaluation and a
dozen array operations per call, on a few thousand samples; the re-timing runs it at
every iteration and it was a tenth of Table V's planning time. This kernel walks the
samples once: the law at each time exactly as ``PathProfile.evaluate`` computes it, the
spline's first two derivatives exactly as :mod:`fosplan.planning.spline_kernel` does,
the joint motion in ``sample_profile``'s order of operations, and running maxima.
The peaks are therefore those of the numpy path bit for bit (tested); where a path
position falls outside [0, 1] (beyond round-off) or is not finite, the kernel says so
and the caller runs the numpy path, which raises its error.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["motion_peaks"]


@numba.njit(cache=True, fastmath=False, nogil=True)
def _peaks(grid, sd, sdd, times, x, c, t, right, vel, acc):  # pragma: no cover
    """Fold the joint motion at times ``t`` into the running maxima ``vel`` and ``acc``.

    Returns False (and stops) at a path position outside [0, 1] by more than 1e-9 or
    not finite.
    """
    n_int = sdd.shape[0]
    last = times.shape[0] - 1
    duration = times[last]
    g_last = grid[grid.shape[0] - 1]
    sd_last = sd[sd.shape[0] - 1]
    n_seg = x.shape[0] - 1
    n = c.shape[2]
    for k in range(t.shape[0]):
        # PathProfile.evaluate: the time clipped to [0, T], its interval, the law
        ts = t[k]
        if ts < 0.0:
            ts = 0.0
        elif ts > duration:
            ts = duration
        if right:
            i = np.searchsorted(times, ts, side="right") - 1
        else:
            i = np.searchsorted(times, ts, side="left") - 1
        i = min(max(i, 0), n_int - 1)
        tau = ts - times[i]
        u = sdd[i]
        s = grid[i] + sd[i] * tau + 0.5 * u * (tau * tau)
        v = sd[i] + u * tau
        if v < 0.0:
            v = 0.0
        if ts >= duration:
            s, v = g_last, sd_last
        if s > g_last:
            s = g_last
        # JointPath.derivatives: positions within [0, 1] up to round-off, clipped
        if not (s >= -1e-9 and s <= 1.0 + 1e-9):
            return False
        if s < 0.0:
            s = 0.0
        elif s > 1.0:
            s = 1.0
        j = np.searchsorted(x, s, side="right") - 1
        j = min(max(j, 0), n_seg - 1)
        d = s - x[j]
        vv = v * v
        for q in range(n):
            c3, c2, c1 = c[0, j, q], c[1, j, q], c[2, j, q]
            dq = (3.0 * c3 * d + 2.0 * c2) * d + c1
            ddq = 6.0 * c3 * d + 2.0 * c2
            a = abs(dq * v)
            if a > vel[q] or a != a:
                vel[q] = a
            a = abs(ddq * vv + dq * u)
            if a > acc[q] or a != a:
                acc[q] = a
    return True


def motion_peaks(gridpoints: np.ndarray, sd: np.ndarray, sdd: np.ndarray, times: np.ndarray,
                 breaks: np.ndarray, coefficients: np.ndarray, t_right: np.ndarray,
                 t_left: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Largest joint speed and acceleration of a time law on a cubic-spline joint path.

    Parameters
    ----------
    gridpoints, sd, sdd, times : ndarray
        The law (:class:`~fosplan.planning.profile.PathProfile`): grid points (M,),
        path velocity (M,) 1/s, path acceleration per interval (M - 1,) 1/s^2 and grid
        times (M,) s.
    breaks : ndarray, shape (P,)
        Knots of the path's spline.
    coefficients : ndarray, shape (4, P - 1, n)
        Its coefficients per interval, highest power first (scipy's ``PPoly.c``).
    t_right, t_left : ndarray, shape (K,), (L,)
        Times at which the law's acceleration is taken from the interval after, and
        before, the time, s.

    Returns
    -------
    (ndarray, ndarray) or None
        ``max |qd|`` (rad/s) and ``max |qdd|`` (rad/s^2) per joint, shape (n,), over
        both sets of times; None when a path position leaves [0, 1] (the caller's
        numpy path then raises).
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    n = coefficients.shape[2]
    vel, acc = np.zeros(n), np.zeros(n)
    args = (f(gridpoints), f(sd), f(sdd), f(times), f(breaks), f(coefficients))
    for t, right in ((t_right, True), (t_left, False)):
        if not _peaks(*args, f(t), right, vel, acc):
            return None
    return vel, acc
