"""The joint motion of a time law on a spline joint path, in compiled loops.

Two things the planner does to every candidate time law, at every re-timing iteration,
on a few hundred to a few thousand times each:

- :func:`motion_peaks`, the dense limit check of
  :func:`fosplan.planning.limit_check.check_limits`: the largest joint speed
  ``|q'(s) sd|`` and acceleration ``|q''(s) sd^2 + q'(s) sdd|`` of each joint;
- :func:`sample_motion`, :func:`fosplan.planning.profile.sample_profile`: the path
  position, its rates and the joint motion at given times, of a
  :class:`~fosplan.planning.profile.PathProfile` or of its
  :class:`~fosplan.planning.profile.SmoothedProfile`.

In numpy each is a dozen array operations, a spline evaluation and, for the smoothed
law, two evaluations of the law and two of its integral; together they were a quarter
of Table V's planning time. Here every time is one pass: the law exactly as
``PathProfile.evaluate`` and ``SmoothedProfile.evaluate`` compute it (the same
operations in the same order, ``pow`` for the cubes as numpy takes it), the spline's
derivatives exactly as :mod:`fosplan.planning.spline_kernel` takes them, the joint
motion in ``sample_profile``'s order. The results are the numpy path's bit for bit
(tested). Where a path position falls outside [0, 1] (beyond round-off) or is not
finite, the functions return None and the caller runs the numpy path, which raises
its error.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fosplan.core.checks import kernel_input

__all__ = ["motion_peaks", "sample_motion"]


@numba.njit(cache=True, fastmath=False, inline="always")
def _law(grid, sd, sdd, times, ts, right):  # pragma: no cover
    """``PathProfile.evaluate`` at one time: (s, sd, sdd)."""
    duration = times[times.shape[0] - 1]
    g_last = grid[grid.shape[0] - 1]
    if ts < 0.0:
        ts = 0.0
    elif ts > duration:
        ts = duration
    if right:
        i = np.searchsorted(times, ts, side="right") - 1
    else:
        i = np.searchsorted(times, ts, side="left") - 1
    i = min(max(i, 0), sdd.shape[0] - 1)
    tau = ts - times[i]
    u = sdd[i]
    s = grid[i] + sd[i] * tau + 0.5 * u * (tau * tau)
    v = sd[i] + u * tau
    if v <= 0.0:  # numpy.maximum(v, 0.0): -0.0 becomes 0.0, NaN stays
        v = 0.0
    if ts >= duration:
        s, v = g_last, sd[sd.shape[0] - 1]
    if s > g_last:
        s = g_last
    return s, v, u


@numba.njit(cache=True, fastmath=False, inline="always")
def _integral(grid, sd, sdd, times, S, t):  # pragma: no cover
    """``SmoothedProfile._integral`` at one time."""
    T = times[times.shape[0] - 1]
    if t >= T:
        return S[S.shape[0] - 1] + grid[grid.shape[0] - 1] * (t - T)
    if t <= 0.0:
        return grid[0] * t
    i = np.searchsorted(times, t, side="right") - 1
    i = min(max(i, 0), sdd.shape[0] - 1)
    d = t - times[i]
    return S[i] + grid[i] * d + sd[i] * (d * d) / 2 + sdd[i] * math.pow(d, 3.0) / 6


@numba.njit(cache=True, fastmath=False, inline="always")
def _piece(x, s):  # pragma: no cover
    """``JointPath.derivatives``' spline interval of path position ``s`` and the offset
    into it, ``s`` clipped to [0, 1]; interval -1 when ``s`` lies outside [0, 1] by more
    than round-off (1e-9) or is not finite."""
    if not (s >= -1e-9 and s <= 1.0 + 1e-9):
        return -1, 0.0
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    j = np.searchsorted(x, s, side="right") - 1
    j = min(max(j, 0), x.shape[0] - 2)
    return j, s - x[j]


@numba.njit(cache=True, fastmath=False, nogil=True)
def _peaks(grid, sd, sdd, times, x, c, t, right, vel, acc):  # pragma: no cover
    """Fold the joint motion at times ``t`` into the running maxima ``vel`` and ``acc``.

    Returns False (and stops) at a path position outside [0, 1] by more than 1e-9 or
    not finite.
    """
    n = c.shape[2]
    for k in range(t.shape[0]):
        s, v, u = _law(grid, sd, sdd, times, t[k], right)
        j, d = _piece(x, s)
        if j < 0:
            return False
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
    f = kernel_input  # read-only inputs: one compiled variant whoever holds the arrays
    n = coefficients.shape[2]
    vel, acc = np.zeros(n), np.zeros(n)
    args = (f(gridpoints), f(sd), f(sdd), f(times), f(breaks), f(coefficients))
    for t, right in ((t_right, True), (t_left, False)):
        if not _peaks(*args, f(t), right, vel, acc):
            return None
    return vel, acc


@numba.njit(cache=True, fastmath=False, nogil=True)
def _sample(grid, sd, sdd, times, S, w, x, c, t, right, s_out, sd_out, sdd_out, q, qd,
            qdd):  # pragma: no cover
    """The motion at times ``t`` (already clipped to the law) into the output arrays;
    ``w > 0``: the law smoothed over ``w`` (``S``: the base law's integral at its grid
    times). False at a path position outside [0, 1] or not finite."""
    g0, g_last = grid[0], grid[grid.shape[0] - 1]
    n = c.shape[2]
    duration = times[times.shape[0] - 1] + w if w > 0.0 else times[times.shape[0] - 1]
    for k in range(t.shape[0]):
        ts = t[k]
        if ts < 0.0:
            ts = 0.0
        elif ts > duration:
            ts = duration
        if w > 0.0:
            # SmoothedProfile.evaluate: the window mean of the base law's positions, its
            # rate from the base's positions and its acceleration from the base's rates
            s1, v1, _ = _law(grid, sd, sdd, times, ts, True)
            s0, v0, _ = _law(grid, sd, sdd, times, ts - w, True)
            s = (_integral(grid, sd, sdd, times, S, ts)
                 - _integral(grid, sd, sdd, times, S, ts - w)) / w
            if s < g0:
                s = g0
            elif s > g_last:
                s = g_last
            if ts >= duration:
                s = g_last
            v = (s1 - s0) / w
            if v <= 0.0:  # numpy.maximum(v, 0.0)
                v = 0.0
            u = (v1 - v0) / w
        else:
            s, v, u = _law(grid, sd, sdd, times, ts, right)
        s_out[k], sd_out[k], sdd_out[k] = s, v, u
        j, d = _piece(x, s)
        if j < 0:
            return False
        vv = v * v
        for m in range(n):
            c3, c2, c1, c0 = c[0, j, m], c[1, j, m], c[2, j, m], c[3, j, m]
            dq = (3.0 * c3 * d + 2.0 * c2) * d + c1
            ddq = 6.0 * c3 * d + 2.0 * c2
            q[k, m] = ((c3 * d + c2) * d + c1) * d + c0
            qd[k, m] = dq * v
            qdd[k, m] = ddq * vv + dq * u
    return True


def sample_motion(gridpoints: np.ndarray, sd: np.ndarray, sdd: np.ndarray, times: np.ndarray,
                  integral: np.ndarray | None, window_s: float, breaks: np.ndarray,
                  coefficients: np.ndarray, t: np.ndarray, right: bool
                  ) -> tuple[np.ndarray, ...] | None:
    """Path position, rates and joint motion of a time law on a spline path at times ``t``.

    Parameters
    ----------
    gridpoints, sd, sdd, times : ndarray
        The law, or the base law of a smoothed one (as for :func:`motion_peaks`).
    integral : ndarray, shape (M,), or None
        The base law's integral at its grid times (``SmoothedProfile``); None for the
        law itself.
    window_s : float
        The smoothing window, s (> 0 with ``integral``).
    breaks, coefficients : ndarray
        The path's spline pieces (as for :func:`motion_peaks`).
    t : ndarray, shape (K,)
        Times within the law's duration, s.
    right : bool
        Take the law's acceleration from the interval after a grid time (the law
        itself only).

    Returns
    -------
    tuple of ndarray or None
        ``s, sd, sdd`` (K,) and ``q, qd, qdd`` (K, n), as ``sample_profile`` has them;
        None when a path position leaves [0, 1].
    """
    f = kernel_input  # read-only inputs: one compiled variant whoever holds the arrays
    tt = f(t)
    k, n = tt.shape[0], coefficients.shape[2]
    out = (np.empty(k), np.empty(k), np.empty(k), np.empty((k, n)), np.empty((k, n)),
           np.empty((k, n)))
    smoothed = integral is not None
    ok = _sample(f(gridpoints), f(sd), f(sdd), f(times),
                 f(integral if smoothed else np.zeros(1)),
                 float(window_s) if smoothed else 0.0, f(breaks), f(coefficients), tt,
                 bool(right), *out)
    return out if ok else None
