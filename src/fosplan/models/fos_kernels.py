"""The FOS chain of :mod:`fosplan.models.predictor` as compiled kernels (numba).

:func:`~fosplan.models.predictor.motion_features` and the models after it evaluate a
200-sample trajectory with about 1500 small numpy calls (Euler angles, unwrapping,
finite differences, waypoint interpolation, Model 2's terms per column, the loads, the
swing oscillator, the margin model's features); most of the time goes to call
overhead, not to arithmetic. The kernels here do the same arithmetic in a few compiled
loops over the samples and edges:

- :func:`paper_control`: U of Eq. 4 (``features="paper"``), as
  :func:`~fosplan.models.amplitude_inputs.control_features`: Euler angles as scipy's
  ``Rotation.from_matrix(R).as_euler("xyz")`` computes them (Shepperd's quaternion,
  then the angles of Bernardes & Viollet 2022), ``numpy.unwrap``, ``numpy.gradient``
  on the sample times (its uniform and non-uniform formulas), and the linear
  interpolation at the waypoints;
- :func:`motion_inputs`: Model 1 (Eq. 3), Model 2's active terms on the clamped inputs
  and the clipped envelope (Eq. 6), the loads (Eq. 9): the Model 3 inputs. The terms
  are grouped by their factors of X (:func:`split_terms`), so that a sample's factors
  of U and the sums of a group are evaluated once for the four edges, in loops over
  blocks of samples that the compiler vectorises; the sines and cosines there are
  fdlibm's (:func:`_sin_quadrant`, within 1 ulp of libm's);
- :func:`swing_psi`: the swing oscillator of
  :mod:`fosplan.models.swing_response` (its reference loop, step for step);
- :func:`margin_log_fos`: the harm features of :mod:`fosplan.models.margin_harm` and
  the log-linear margin model;
- :func:`rq_mean`, :func:`rq_mean_block`, :func:`rq_block`, :func:`posterior_std`:
  Model 3's GPR, its mean a kernel row at a time (nothing of size queries x training
  points is stored), or the rational-quadratic kernel block with the mean in the same
  pass, for the triangular product of the std and its row norms.

Where the time goes for the planner's 200-750 samples x 4 edges: the GPR mean is
bounded by one square root and half a division per query and training point (the two
share one unit of the processor), its std by the triangular product with L^-1
(n^2 / 2 multiply-adds per query, in BLAS), the features by the scalar arcsines and
Euler angles (bit for bit scipy's).

Every kernel follows its numpy reference operation for operation where the order of
rounding matters, so the results agree with it to round-off (tested to 1e-9 relative,
``tests/models/test_fos_kernels.py``); the numpy code stays the reference and the
fallback. The functions are compiled on first use and cached on disk by numba; they
follow numpy's error model (a division by zero gives inf or NaN, as in the reference),
which also lets LLVM vectorise the square roots and divisions of the GPR kernels.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = [
    "FACTOR_COS",
    "FACTOR_ID",
    "FACTOR_SIN",
    "SplitTerms",
    "margin_log_fos",
    "motion_inputs",
    "paper_control",
    "posterior_std",
    "rq_block",
    "rq_mean",
    "rq_mean_block",
    "split_terms",
    "swing_equilibrium",
    "swing_psi",
]

#: Factor kinds of Model 2's active terms (:class:`~fosplan.models.amplitude_library.
#: ActiveTerms`): the input itself, sin(k v), cos(k v).
FACTOR_ID, FACTOR_SIN, FACTOR_COS = 0, 1, 2
# |second Euler angle| (or its distance to π) below which scipy reports gimbal lock, rad.
_GIMBAL_EPS = 1e-7
_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _wrap_pi(x):  # pragma: no cover
    """An angle of [-2π, 2π] moved into [-π, π] (π and -π stay), as scipy does."""
    if x < -math.pi:
        return x + _TWO_PI
    if x > math.pi:
        return x - _TWO_PI
    return x


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _euler_xyz(rot, out):  # pragma: no cover
    """Extrinsic xyz Euler angles (T, 3) of rotations (T, 3, 3), as scipy; returns the
    number of samples in gimbal lock (where scipy warns and sets the third angle to 0)."""
    q = np.empty(4)
    singular = 0
    for t in range(rot.shape[0]):
        m = rot[t]
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        # Shepperd's method: the branch of the largest of diag(R) and the trace
        choice = 0
        best = m[0, 0]
        if m[1, 1] > best:
            choice, best = 1, m[1, 1]
        if m[2, 2] > best:
            choice, best = 2, m[2, 2]
        if tr > best:
            choice = 3
        if choice == 3:
            q[0] = m[2, 1] - m[1, 2]
            q[1] = m[0, 2] - m[2, 0]
            q[2] = m[1, 0] - m[0, 1]
            q[3] = 1.0 + tr
        else:
            i = choice
            j = (i + 1) % 3
            k = (j + 1) % 3
            q[i] = 1.0 - tr + 2.0 * m[i, i]
            q[j] = m[j, i] + m[i, j]
            q[k] = m[k, i] + m[i, k]
            q[3] = m[k, j] - m[j, k]
        nrm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        for i in range(4):
            q[i] = q[i] / nrm
        # Bernardes & Viollet (2022) for the sequence xyz (i, j, k = 0, 1, 2; sign +1)
        a = q[3] - q[1]
        b = q[0] + q[2]
        c = q[1] + q[3]
        d = q[2] - q[0]
        half_sum = math.atan2(b, a)
        half_diff = math.atan2(d, c)
        mid = 2.0 * math.atan2(math.hypot(c, d), math.hypot(a, b))
        if abs(mid) <= _GIMBAL_EPS:
            first, third = 2.0 * half_sum, 0.0
            singular += 1
        elif abs(mid - math.pi) <= _GIMBAL_EPS:
            first, third = -2.0 * half_diff, 0.0
            singular += 1
        else:
            first, third = half_sum - half_diff, half_sum + half_diff
        out[t, 0] = _wrap_pi(first)
        out[t, 1] = _wrap_pi(mid - math.pi / 2)
        out[t, 2] = _wrap_pi(third)
    return singular


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _unwrap(p):  # pragma: no cover
    """``numpy.unwrap(p, axis=0)`` (period 2π) in place, p of shape (T, C)."""
    n_t, n_c = p.shape
    for c in range(n_c):
        prev = p[0, c]
        cum = 0.0
        for t in range(1, n_t):
            cur = p[t, c]
            dd = cur - prev
            ddmod = (dd + math.pi) % _TWO_PI - math.pi
            if ddmod == -math.pi and dd > 0:
                ddmod = math.pi
            corr = ddmod - dd
            if abs(dd) < math.pi:
                corr = 0.0
            cum += corr
            p[t, c] = cur + cum
            prev = cur


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _gradient(f, t, out):  # pragma: no cover
    """``numpy.gradient(f, t, axis=0)`` (edge order 1), f (T >= 2, C), into ``out``."""
    n_t, n_c = f.shape
    d0 = t[1] - t[0]
    uniform = True
    for i in range(1, n_t - 1):
        if t[i + 1] - t[i] != d0:
            uniform = False
            break
    for i in range(1, n_t - 1):
        if uniform:
            for c in range(n_c):
                out[i, c] = (f[i + 1, c] - f[i - 1, c]) / (2.0 * d0)
        else:
            dx1 = t[i] - t[i - 1]
            dx2 = t[i + 1] - t[i]
            a = -dx2 / (dx1 * (dx1 + dx2))
            b = (dx2 - dx1) / (dx1 * dx2)
            cc = dx1 / (dx2 * (dx1 + dx2))
            for c in range(n_c):
                out[i, c] = a * f[i - 1, c] + b * f[i, c] + cc * f[i + 1, c]
    dl = d0 if uniform else t[n_t - 1] - t[n_t - 2]
    for c in range(n_c):
        out[0, c] = (f[1, c] - f[0, c]) / d0
        out[n_t - 1, c] = (f[n_t - 1, c] - f[n_t - 2, c]) / dl


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def paper_control(tt, pos, rot, vel, acc, n, step, by_column=False):  # pragma: no cover
    """U of Eq. 4 (``features="paper"``): 19 n columns per sample.

    Parameters
    ----------
    tt : ndarray, shape (T,)
        Sample times, s, strictly increasing.
    pos, vel, acc : ndarray, shape (T, 3)
        TCP position (m), linear velocity (m/s) and acceleration (m/s^2), base frame.
    rot : ndarray, shape (T, 3, 3)
        TCP orientation.
    n : int
        Waypoints (>= 1).
    step : float
        Their spacing, s (> 0).
    by_column : bool
        Return U transposed, a row per column (the layout :func:`motion_inputs` reads
        in its vectorised loops over samples).

    Returns
    -------
    u : ndarray, shape (T, 19 n), or (19 n, T) when ``by_column``
        As :func:`~fosplan.models.amplitude_inputs.control_features`.
    singular : int
        Samples in gimbal lock (scipy warns there; the caller uses the reference then).
    """
    n_t = tt.shape[0]
    chans = np.empty((18, n_t))
    ang = np.empty((n_t, 3))
    singular = _euler_xyz(rot, ang)
    _unwrap(ang)
    dang = np.zeros((n_t, 3))
    ddang = np.zeros((n_t, 3))
    if n_t > 1:
        _gradient(ang, tt, dang)
        _gradient(dang, tt, ddang)
    for t in range(n_t):
        for c in range(3):
            chans[c, t] = pos[t, c]
            chans[3 + c, t] = ang[t, c]
            chans[6 + c, t] = vel[t, c]
            chans[9 + c, t] = dang[t, c]
            chans[12 + c, t] = acc[t, c]
            chans[15 + c, t] = ddang[t, c]
    width = 19
    out = np.empty((width * n, n_t)) if by_column else np.empty((n_t, width * n))
    last = n_t - 1
    t0 = tt[0]
    lo = np.zeros(n_t, dtype=np.int64)
    wt = np.zeros(n_t)
    gap = np.empty(n_t)
    for k in range(n):
        c0 = width * k
        # tau grows with i: the searchsorted(tt, tau, side="right") of the reference
        # by a pointer that only moves forward (O(T) per waypoint, the same index)
        right = 0
        for i in range(n_t):
            tau = max(tt[i] - k * step, t0)
            if last > 0:
                while right < n_t and tt[right] <= tau:
                    right += 1
                hi = min(max(right, 1), last)
                lo[i] = hi - 1
                wt[i] = (tau - tt[hi - 1]) / (tt[hi] - tt[hi - 1])
            gap[i] = tau - max(tt[i] - (k + 1) * step, t0)
        for c in range(18):
            src = chans[c]
            if last == 0:
                v = src[0]
                if by_column:
                    out[c0 + c, 0] = v
                else:
                    out[0, c0 + c] = v
                continue
            if by_column:
                dst = out[c0 + c]
                for i in range(n_t):
                    j = lo[i]
                    dst[i] = src[j] * (1.0 - wt[i]) + src[j + 1] * wt[i]
            else:
                for i in range(n_t):
                    j = lo[i]
                    out[i, c0 + c] = src[j] * (1.0 - wt[i]) + src[j + 1] * wt[i]
        for i in range(n_t):
            if by_column:
                out[c0 + 18, i] = gap[i]
            else:
                out[i, c0 + 18] = gap[i]
    return out, singular


class SplitTerms(NamedTuple):
    """Model 2's active terms split into the factors of X and those of U.

    A term is a coefficient times a product of factors; its factors of X are constant
    per edge and those of U shared by the edges of a sample, so the envelope of
    edge j at sample t is ``sum_g x_g[j] s_g[t]`` with ``s_g[t]`` the sum of the U parts
    of the terms of group g (terms with the same X part) and ``x_g[j]`` that X part
    (:func:`split_terms`, read by :func:`motion_inputs`).

    Attributes
    ----------
    u_part : ndarray of int64, shape (K, width)
        Factor columns (1-based, 0 the constant 1) of U in each term, terms ordered
        by group.
    x_part : ndarray of int64, shape (G, width)
        Factor columns of X of each group.
    start : ndarray of int64, shape (G + 1,)
        The terms of group g are ``start[g]:start[g + 1]``.
    coef : ndarray, shape (K,)
        Their coefficients, rad per unit of the term.
    """

    u_part: np.ndarray
    x_part: np.ndarray
    start: np.ndarray
    coef: np.ndarray


def split_terms(f_col: np.ndarray, products: np.ndarray, coef: np.ndarray,
                p_x: int) -> SplitTerms:
    """Group Model 2's active terms by their factors of X (:class:`SplitTerms`).

    Parameters
    ----------
    f_col : ndarray of int, shape (F,)
        Input column of Z = [X, U] of every distinct factor.
    products : ndarray of int, shape (K, width)
        Factor columns (1-based, 0 the constant 1) multiplied into each term.
    coef : ndarray, shape (K,)
        Coefficients of the terms, rad per unit of the term.
    p_x : int
        Columns of X.

    Returns
    -------
    SplitTerms
    """
    prod = np.asarray(products, dtype=np.int64)
    is_x = np.zeros(len(f_col) + 1, dtype=bool)
    is_x[1:] = np.asarray(f_col) < p_x
    groups: dict[tuple[int, ...], list[int]] = {}
    for r, row in enumerate(prod):
        key = tuple(sorted(int(c) for c in row if is_x[c]))
        groups.setdefault(key, []).append(r)
    width = prod.shape[1]
    order = [r for rows in groups.values() for r in rows]
    u_part = np.where(is_x[prod], 0, prod)[order] if order else prod.copy()
    x_part = np.zeros((len(groups), width), dtype=np.int64)
    start = np.zeros(len(groups) + 1, dtype=np.int64)
    for g, (key, rows) in enumerate(groups.items()):
        x_part[g, :len(key)] = key
        start[g + 1] = start[g] + len(rows)
    return SplitTerms(np.ascontiguousarray(u_part, dtype=np.int64), x_part, start,
                      np.ascontiguousarray(np.asarray(coef, dtype=np.float64)[order]))


# fdlibm's (FreeBSD msun) argument reduction by π/2 for |x| < 2^20 π/2 (e_rem_pio2.c,
# "medium" case, one round: π/2 = _PIO2_1 + _PIO2_1T to 33 + 53 bits) and its kernels
# of sin and cos on [-π/4, π/4] (k_sin.c, k_cos.c), accurate to < 1 ulp there.
_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00
_PIO2_1T = 6.07710050650619224932e-11
# 1.5 · 2^52: adding and subtracting it rounds a double of magnitude < 2^51 to an integer.
_ROUND = 6755399441055744.0
# Arguments of the compiled sin and cos, rad: |x| below this (2^19 π/2), where n π/2
# with n = round(2x/π) is exact in _PIO2_1 (n of 20 bits, _PIO2_1 of 33).
_TRIG_MAX = 823549.6
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, \
    -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, \
    1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, \
    2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, \
    -1.13596475577881948265e-11


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _sin_quadrant(x, shift):  # pragma: no cover
    """sin(x + shift π/2) for |x| < :data:`_TRIG_MAX`, without branches (vectorisable):
    fdlibm's reduction and kernels, the quadrant by selects."""
    fn = (x * _INVPIO2 + _ROUND) - _ROUND
    n = int(fn) + shift
    r = x - fn * _PIO2_1
    w = fn * _PIO2_1T
    y0 = r - w
    y1 = (r - y0) - w
    # k_sin.c with a tail (iy = 1)
    z = y0 * y0
    zz = z * z
    rs = _S2 + z * (_S3 + z * _S4) + z * zz * (_S5 + z * _S6)
    s = y0 - ((z * (0.5 * y1 - z * y0 * rs) - y1) - z * y0 * _S1)
    # k_cos.c
    rc = z * (_C1 + z * (_C2 + z * _C3)) + zz * zz * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    one_hz = 1.0 - hz
    c = one_hz + (((1.0 - one_hz) - hz) + (z * rc - y0 * y1))
    v = c if n & 1 else s
    return -v if n & 2 else v


# Samples per block of motion_inputs: its factor and group arrays stay in the L1 cache.
_BLOCK = 64


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def motion_inputs(rot, acc, u, edges_unit, edges, theta0, ref_tilt, kappa, x_pkg,
                  f_col, f_kind, f_harm, u_part, x_part, start, coef, lo, hi, amp_max,
                  mass, gravity):  # pragma: no cover
    """Model 3 inputs from the TCP motion and U: Models 1 and 2 and the loads.

    Model 2's terms are evaluated by groups (:class:`SplitTerms`): every factor of U
    once per sample, every factor of X once per edge, the U part of a group once per
    sample and the envelope of an edge as one sum over the groups, in loops over
    blocks of samples that the compiler vectorises (the sines and cosines by
    :func:`_sin_quadrant` where their argument allows).

    Parameters
    ----------
    rot : ndarray, shape (T, 3, 3)
        TCP orientation.
    acc : ndarray, shape (T, 3)
        TCP linear acceleration, m/s^2, base frame.
    u : ndarray, shape (p_u, T)
        Model 2's control input, transposed (:func:`paper_control` ``by_column``).
    edges_unit, edges : ndarray, shape (4, 3)
        Edge directions v_j normalised (for the tilt) and as given (for the loads).
    theta0 : ndarray, shape (4,)
        θ_j^s(0), rad.
    ref_tilt : ndarray, shape (4,) or (0,)
        Tilt of every edge at the reference orientation, rad (empty: the first
        sample's).
    kappa : float
        Model 1's κ, rad/rad.
    x_pkg : ndarray, shape (4, p_x)
        Package features X of every edge.
    f_col, f_kind, f_harm : ndarray of int, shape (F,)
        Model 2's distinct factors: input column of Z = [X, U], kind
        (:data:`FACTOR_ID`, :data:`FACTOR_SIN`, :data:`FACTOR_COS`) and harmonic.
    u_part, x_part, start, coef : ndarray
        Model 2's active terms by groups (:func:`split_terms`).
    lo, hi : ndarray, shape (p_x + p_u,)
        Training box of Z (inputs are clamped to it).
    amp_max : float
        Largest training envelope, rad.
    mass : float
        Package mass, kg.
    gravity : ndarray, shape (3,)
        Gravity in the base frame, m/s^2.

    Returns
    -------
    feats : ndarray, shape (T, 4, 4)
        [θ̂_j, A_j, L_l,j, L_a] (rad, rad, N, N).
    ths : ndarray, shape (T, 4)
        θ_j^s, rad.
    """
    n_t = rot.shape[0]
    n_e = edges.shape[0]
    p_x = x_pkg.shape[1]
    n_f = f_col.shape[0]
    n_g = x_part.shape[0]
    width = u_part.shape[1]
    feats = np.empty((n_t, n_e, 4))
    ths = np.empty((n_t, n_e))
    ref = np.empty(n_e)
    # the X part of every group and edge, from the factors on the clamped X
    fac_x = np.ones((n_e, n_f + 1))
    for j in range(n_e):
        for f in range(n_f):
            col = f_col[f]
            if col < p_x:
                fac_x[j, f + 1] = _factor(x_pkg[j, col], lo[col], hi[col], f_kind[f],
                                          f_harm[f])
    x_g = np.ones((n_e, n_g))
    for j in range(n_e):
        for g in range(n_g):
            for s_ in range(x_part.shape[1]):
                x_g[j, g] *= fac_x[j, x_part[g, s_]]
    # the factors of U, a row per factor (row 0 the constant 1), a column per sample
    fac = np.ones((n_f + 1, _BLOCK))
    sums = np.empty((n_g, _BLOCK))
    term = np.empty(_BLOCK)
    for t0 in range(0, n_t, _BLOCK):
        nb = min(_BLOCK, n_t - t0)
        for f in range(n_f):
            col = f_col[f]
            if col < p_x:
                continue
            c, lo_, hi_, kind, h = col - p_x, lo[col], hi[col], f_kind[f], f_harm[f]
            row = fac[f + 1]
            src = u[c]
            if kind == FACTOR_ID:
                for i in range(nb):
                    row[i] = min(max(src[t0 + i], lo_), hi_)
            elif max(abs(h * lo_), abs(h * hi_)) < _TRIG_MAX:
                shift = 0 if kind == FACTOR_SIN else 1
                for i in range(nb):
                    row[i] = _sin_quadrant(h * min(max(src[t0 + i], lo_), hi_), shift)
            else:
                for i in range(nb):
                    row[i] = _factor(src[t0 + i], lo_, hi_, kind, h)
        # Eq. 6: the U part of every group, sum over its terms
        for g in range(n_g):
            srow = sums[g]
            for i in range(nb):
                srow[i] = 0.0
            for r in range(start[g], start[g + 1]):
                cr = coef[r]
                if width == 2:
                    # one pass (row 0 of fac is 1: a product by it is exact)
                    fa, fb = fac[u_part[r, 0]], fac[u_part[r, 1]]
                    for i in range(nb):
                        srow[i] += cr * fa[i] * fb[i]
                    continue
                for i in range(nb):
                    term[i] = cr
                for s_ in range(width):
                    a = u_part[r, s_]
                    if a != 0:
                        frow = fac[a]
                        for i in range(nb):
                            term[i] *= frow[i]
                for i in range(nb):
                    srow[i] += term[i]
        for i in range(nb):
            t = t0 + i
            # Eq. 9: φ = R^T m (g - a), L_l,j = φ · v_j, L_a = φ_z
            w0 = mass * (gravity[0] - acc[t, 0])
            w1 = mass * (gravity[1] - acc[t, 1])
            w2 = mass * (gravity[2] - acc[t, 2])
            ph0 = rot[t, 0, 0] * w0 + rot[t, 1, 0] * w1 + rot[t, 2, 0] * w2
            ph1 = rot[t, 0, 1] * w0 + rot[t, 1, 1] * w1 + rot[t, 2, 1] * w2
            ph2 = rot[t, 0, 2] * w0 + rot[t, 1, 2] * w1 + rot[t, 2, 2] * w2
            for j in range(n_e):
                # Eq. 3 with the tilt of edge_tilt: arcsin(clip(v_j · R^T(-z), -1, 1))
                s = (-rot[t, 2, 0]) * edges_unit[j, 0] \
                    + (-rot[t, 2, 1]) * edges_unit[j, 1] \
                    + (-rot[t, 2, 2]) * edges_unit[j, 2]
                tilt = math.asin(min(max(s, -1.0), 1.0))
                if t == 0:
                    ref[j] = tilt if ref_tilt.shape[0] == 0 else ref_tilt[j]
                ths[t, j] = theta0[j] + kappa * (tilt - ref[j])
                # Eq. 6 on the clamped Z = [X_j, U_t], then clipped to [0, amp_max]
                amp = 0.0
                for g in range(n_g):
                    amp += x_g[j, g] * sums[g, i]
                amp = min(max(amp, 0.0), amp_max)
                feats[t, j, 0] = ths[t, j] + amp
                feats[t, j, 1] = amp
                feats[t, j, 2] = ph0 * edges[j, 0] + ph1 * edges[j, 1] + ph2 * edges[j, 2]
                feats[t, j, 3] = ph2
    return feats, ths


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _factor(v, lo, hi, kind, harmonic):  # pragma: no cover
    """One factor of Model 2's terms at the input ``v`` clamped to [lo, hi]."""
    v = min(max(v, lo), hi)
    if kind == FACTOR_ID:
        return v
    if kind == FACTOR_SIN:
        return math.sin(harmonic * v)
    return math.cos(harmonic * v)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def swing_equilibrium(rot, acc, gravity):  # pragma: no cover
    """Quasi-static swing angles (T, 2) toward tool x and y, rad, as
    :func:`~fosplan.models.swing_response.swing_overshoot` forms them: h = -R^T (a - g),
    ψ_eq = (atan2(h_x, h_z), atan2(h_y, h_z))."""
    n_t = rot.shape[0]
    eq = np.empty((n_t, 2))
    for t in range(n_t):
        f0 = acc[t, 0] - gravity[0]
        f1 = acc[t, 1] - gravity[1]
        f2 = acc[t, 2] - gravity[2]
        h0 = -(rot[t, 0, 0] * f0 + rot[t, 1, 0] * f1 + rot[t, 2, 0] * f2)
        h1 = -(rot[t, 0, 1] * f0 + rot[t, 1, 1] * f1 + rot[t, 2, 1] * f2)
        h2 = -(rot[t, 0, 2] * f0 + rot[t, 1, 2] * f1 + rot[t, 2, 2] * f2)
        eq[t, 0] = math.atan2(h0, h2)
        eq[t, 1] = math.atan2(h1, h2)
    return eq


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def swing_psi(t, eq, w, z, max_step):  # pragma: no cover
    """ψ (T, 2) of the swing oscillator from rest at ``eq[0]``: the semi-implicit Euler
    loop of :func:`fosplan.models.swing_response._integrate_reference`, step for step.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, non-decreasing.
    eq : ndarray, shape (T, 2)
        Quasi-static swing angles, rad.
    w, z : float
        Natural angular frequency (rad/s) and damping ratio.
    max_step : float
        Largest integration step, s.
    """
    n = t.shape[0]
    psi = np.empty((n, 2))
    psi[0, 0], psi[0, 1] = eq[0, 0], eq[0, 1]
    x0, x1 = eq[0, 0], eq[0, 1]
    v0 = v1 = 0.0
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        if dt <= 0:
            psi[k, 0], psi[k, 1] = x0, x1
            continue
        m = max(1, math.ceil(dt / max_step - 1e-6))
        h = dt / m
        for s in range(m):
            frac = (s + 0.5) / m
            g0 = eq[k - 1, 0] + (eq[k, 0] - eq[k - 1, 0]) * frac
            g1 = eq[k - 1, 1] + (eq[k, 1] - eq[k - 1, 1]) * frac
            v0 = v0 + h * (-w * w * (x0 - g0) - 2.0 * z * w * v0)
            v1 = v1 + h * (-w * w * (x1 - g1) - 2.0 * z * w * v1)
            x0 = x0 + h * v0
            x1 = x1 + h * v1
        psi[k, 0], psi[k, 1] = x0, x1
    return psi


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def margin_log_fos(feats, theta0, eq, psi, edges, coef, intercept, weight_feature,
                   reference_force, theta_clip):  # pragma: no cover
    """Harm features and log FOS of the margin model at every sample and edge.

    Parameters
    ----------
    feats : ndarray, shape (T, 4, 4)
        Model 3 inputs (:func:`motion_inputs`).
    theta0 : ndarray, shape (4,)
        θ_j^s(0), rad.
    eq : ndarray, shape (T, 2)
        Quasi-static swing angles toward tool x and y, rad (:func:`swing_equilibrium`).
    psi : ndarray, shape (T, 2)
        The oscillator's ψ (:func:`swing_psi`), rad.
    edges : ndarray, shape (4, 3)
        Edge directions v_j in the TCP frame.
    coef : ndarray, shape (12,)
        Weights w >= 0, log FOS per feature unit.
    intercept : float
        b, log FOS.
    weight_feature : float
        φ7 = log1p(m g / C).
    reference_force : float
        C, N.
    theta_clip : float
        Curvature at which the seal erosion stops growing, rad.

    Returns
    -------
    ndarray, shape (T, 4)
        log FOS; NaN where an input is not finite.
    """
    n_t, n_e = feats.shape[0], feats.shape[1]
    out = np.empty((n_t, n_e))
    phi = np.empty(12)
    for t in range(n_t):
        over0, over1 = psi[t, 0] - eq[t, 0], psi[t, 1] - eq[t, 1]
        for j in range(n_e):
            theta, amp, lat, ax = feats[t, j, 0], feats[t, j, 1], feats[t, j, 2], \
                feats[t, j, 3]
            swing = over0 * edges[j, 0] + over1 * edges[j, 1]
            th0 = theta0[j]
            if not (math.isfinite(theta) and math.isfinite(amp) and math.isfinite(lat)
                    and math.isfinite(ax) and math.isfinite(th0) and math.isfinite(swing)):
                out[t, j] = np.nan
                continue
            seal = -math.log(math.cos(min(max(theta, 0.0), theta_clip)))
            axial_n = math.log1p(max(ax, 0.0) / reference_force)
            phi[0] = seal
            phi[1] = max(theta, 0.0)
            phi[2] = max(amp, 0.0)
            phi[3] = axial_n
            phi[4] = math.log1p(abs(lat) / reference_force)
            phi[5] = seal * axial_n
            phi[6] = weight_feature
            phi[7] = max(theta, 0.0) * axial_n
            pk = max(th0, 0.0)
            phi[8] = pk
            phi[9] = pk * axial_n
            sw = max(swing, 0.0)
            phi[10] = sw
            phi[11] = sw * axial_n
            acc_ = 0.0
            for k in range(12):
                acc_ += phi[k] * coef[k]
            out[t, j] = intercept - acc_
    return out


@numba.njit(cache=True, fastmath={"reassoc", "contract"}, error_model="numpy")
def _dot(a, b, n):  # pragma: no cover
    """sum(a[:n] * b[:n]), vectorised (the order of the sum is the compiler's)."""
    acc = 0.0
    for k in range(n):
        acc += a[k] * b[k]
    return acc


# Bound on |z|^2 c2 + max |x|^2 c2 below which every 1 + |z - x|^2 c2 of a kernel row
# (<= 1 + 2 (|z|^2 + |x|^2) c2, with round-off) is below 1e300, so that the product of
# two of their square roots is finite.
_PAIR_MAX = 1e290


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def _max(a):  # pragma: no cover
    """Largest element of a non-empty 1-D array (NaN if one is NaN)."""
    out = a[0]
    for k in range(1, a.shape[0]):
        v = a[k]
        if v > out or v != v:
            out = v
    return out


@numba.njit(cache=True, fastmath={"reassoc"}, error_model="numpy", inline="always")
def _rq_half_mean(z, cross, xnorm, c2, weights, mean, block, store):  # pragma: no cover
    """The loop of :func:`rq_mean` and :func:`rq_mean_block`: the mean of every query
    into ``mean``, and with ``store`` (a constant of each caller, so that the compiler
    drops the other branch) the kernel values into ``block``."""
    n = xnorm.shape[0]
    h = n // 2
    xnorm_max = _max(xnorm)
    for i in range(z.shape[0]):
        row = block[i if store else 0]
        z0, z1, z2, z3 = z[i, 0], z[i, 1], z[i, 2], z[i, 3]
        zn = (z0 * z0 + z1 * z1 + z2 * z2 + z3 * z3) * c2
        acc = 0.0
        first = 0
        if zn + xnorm_max < _PAIR_MAX:
            first = 2 * h
            for k in range(h):
                kb = k + h
                da = z0 * cross[0, k] + z1 * cross[1, k] + z2 * cross[2, k] \
                    + z3 * cross[3, k]
                db = z0 * cross[0, kb] + z1 * cross[1, kb] + z2 * cross[2, kb] \
                    + z3 * cross[3, kb]
                a = math.sqrt(1.0 + max(da + xnorm[k] + zn, 0.0))
                b = math.sqrt(1.0 + max(db + xnorm[kb] + zn, 0.0))
                r = 1.0 / (a * b)
                ra, rb = b * r, a * r
                if store:
                    row[k] = ra
                    row[kb] = rb
                acc += ra * weights[k] + rb * weights[kb]
        for k in range(first, n):
            d = z0 * cross[0, k] + z1 * cross[1, k] + z2 * cross[2, k] + z3 * cross[3, k]
            s = math.sqrt(1.0 + max(d + xnorm[k] + zn, 0.0))
            if store:
                row[k] = 1.0 / s
            acc += weights[k] / s
        mean[i] = acc


@numba.njit(cache=True, fastmath={"reassoc"}, error_model="numpy")
def rq_mean(z, cross, xnorm, c2, weights, out):  # pragma: no cover
    """GPR mean ``k(z, X) · weights`` of Model 3's four inputs at α = 1/2, without
    storing the kernel block: ``1 / sqrt(1 + |z - x|^2 c2)`` over the training points
    (the squared distance formed as :func:`rq_block` forms it), summed as the values are
    formed, in one vectorised loop per query (the compiler may reorder the sums, the
    squared distance's included: a change of round-off, ~1e-16 of |z|^2 c2 + |x|^2 c2,
    as the reference's matrix product makes its own).

    The square roots and divisions share one unit of the processor, which bounds the
    kernel: the reciprocals of the square roots a, b of two training points come from
    one division, 1/a = b / (a b) and 1/b = a / (a b) (within 2 ulp of 1 / sqrt), where
    a b cannot overflow (:data:`_PAIR_MAX`; farther queries divide one at a time). A
    reciprocal square root by Newton's iteration (a guess from the bits, 4 steps for
    round-off) is slower.

    Parameters
    ----------
    z : ndarray, shape (m, 4)
        Standardized queries.
    cross, xnorm, c2
        As for :func:`rq_block`.
    weights : ndarray, shape (n,)
        c K^-1 y, FOS.
    out : ndarray, shape (m,)
        The mean, FOS, written in place.
    """
    _rq_half_mean(z, cross, xnorm, c2, weights, out, np.empty((1, 1)), False)


@numba.njit(cache=True, fastmath={"reassoc"}, error_model="numpy")
def rq_mean_block(z, cross, xnorm, c2, weights, out, mean):  # pragma: no cover
    """:func:`rq_mean` that also stores the kernel block ``(1 + |z - x|^2 c2)^(-1/2)``
    (α = 1/2, four inputs, scale 1) for the posterior std.

    The mean is :func:`rq_mean`'s, term for term and summed in the same loop, so that a
    mean with its std and one without agree bit for bit; the block holds the values of
    :func:`rq_block` at that exponent, to 2 ulp (the reciprocals paired as in
    :func:`rq_mean`). One pass over the training points serves both, where the kernel
    block and then the mean took two.

    Parameters
    ----------
    z : ndarray, shape (m, 4)
        Standardized queries.
    cross, xnorm, c2
        As for :func:`rq_block`.
    weights : ndarray, shape (n,)
        c K^-1 y, FOS.
    out : ndarray, shape (m, n)
        The kernel block, written in place.
    mean : ndarray, shape (m,)
        The mean, FOS, written in place.
    """
    _rq_half_mean(z, cross, xnorm, c2, weights, mean, out, True)


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def rq_block(z, cross, xnorm, c2, exponent, scale, out, weights, mean):  # pragma: no cover
    """Rational-quadratic kernel block ``scale · (1 + |z - x|^2 c2)^(-exponent)``.

    ``|z - x|^2 c2`` is formed as :meth:`fosplan.models.fos.FOSModel._kernel_block`
    forms it (``z · cross + |x|^2 c2 + |z|^2 c2``, clamped at 0). For an exponent of
    0.5 or 1 the power is a square root and a division or a division, and
    ``mean`` receives ``out · weights``; otherwise ``out`` holds the clamped
    ``|z - x|^2 c2`` and the caller applies the power.

    Parameters
    ----------
    z : ndarray, shape (m, 4)
        Standardized queries.
    cross : ndarray, shape (4, n)
        -2 c2 times the standardized training inputs, transposed.
    xnorm : ndarray, shape (n,)
        |x|^2 c2 of every training input.
    c2 : float
        1 / (2 α l^2).
    exponent : float
        α of Eq. 11.
    scale : float
        Factor of the block (c, or 1).
    out : ndarray, shape (m, n)
        Written in place.
    weights : ndarray, shape (n,)
        Weights of the mean (c K^-1 y, FOS).
    mean : ndarray, shape (m,)
        ``out · weights`` when the power was applied.

    Returns
    -------
    bool
        Whether the power was applied.
    """
    m, n = z.shape[0], xnorm.shape[0]
    d_feat = z.shape[1]
    half = exponent == 0.5
    one = exponent == 1.0
    for i in range(m):
        row = out[i]
        zn = 0.0
        for f in range(d_feat):
            zn += z[i, f] * z[i, f]
        zn *= c2
        # loops over the training points innermost (vectorised), one pass per step
        zi = z[i, 0]
        for k in range(n):
            row[k] = zi * cross[0, k]
        for f in range(1, d_feat):
            zi = z[i, f]
            for k in range(n):
                row[k] += zi * cross[f, k]
        for k in range(n):
            row[k] = max(row[k] + xnorm[k] + zn, 0.0)
        if half:
            for k in range(n):
                row[k] = scale / math.sqrt(1.0 + row[k])
        elif one:
            for k in range(n):
                row[k] = scale / (1.0 + row[k])
        if half or one:
            mean[i] = _dot(row, weights, n)
    return half or one


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def posterior_std(v, constant, out):  # pragma: no cover
    """``sqrt(max(c - |v_i|^2, 0))`` of every row of ``v`` (m, n): the posterior std
    from v = L^-1 k* (Alg. 2.1 of Rasmussen & Williams, line 5-6), FOS."""
    n = v.shape[1]
    for i in range(v.shape[0]):
        row = v[i]
        out[i] = math.sqrt(max(constant - _dot(row, row, n), 0.0))
