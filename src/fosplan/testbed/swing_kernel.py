"""The swing integrator as a compiled kernel: the midpoint rule of :mod:`.swing`, in numba.

:func:`fosplan.testbed.swing.simulate_swing` advances a batch of B experiments one
numpy step at a time: each step is a few dozen array operations on B numbers, so for
the cell's batches (tens to a few hundred experiments) the time goes to numpy's call
overhead, not to arithmetic. The two swing angles of one experiment need about 200
floating-point operations per evaluation; this module advances the whole batch in one
compiled loop instead, step by step and experiment by experiment within a step (the
campaign runs batches in parallel threads: the kernels release the GIL). The
functions are compiled on first use and cached on disk by numba, so a new process
loads them instead of compiling them again.

The arithmetic is that of :func:`fosplan.testbed.pendulum.swing_accelerations`,
term for term and in the same order, and the drive is interpolated the same way, so
the states agree with the numpy reference to round-off (tested to 1e-9 rad). The numpy
path stays the reference (``kernel="numpy"``) and is used when numba is not installed;
this module needs numba, so :mod:`.swing` imports it only then.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numba
import numpy as np

__all__ = ["hot_samples", "integrate_rk2"]

logger = logging.getLogger(__name__)


@numba.njit(cache=True, fastmath=False)
def _accel(a, b, sa, ca, sb, cb, ad, bd, c0x, c0y, c0z, wx, wy, wz, ex, ey, ez,
           L, Ix, Iy, Iz, mL, kx, ky, cx, cy, mLLy, free, inv_mb):  # pragma: no cover
    """(ä, b̈) of one pendulum: :func:`fosplan.testbed.pendulum.swing_accelerations`,
    with the sines and cosines of the angles given (the caller takes them: about 15 %
    faster than taking them here, same values)."""
    ux, uz = sa * cb, ca * cb
    ssb, csb = sa * sb, ca * sb
    vx = uz * ad - ssb * bd
    vy = cb * bd
    vz = -ux * ad - csb * bd
    q2 = ad * ad + bd * bd
    abd = ad * bd
    abd2 = abd + abd
    wu = wx * ux + wy * sb + wz * uz
    w2 = wx * wx + wy * wy + wz * wz
    tx = ((ey * uz - ez * sb) + wx * wu - ux * w2 + 2.0 * (wy * vz - wz * vy) - ux * q2
          - csb * abd2)
    ty = (ez * ux - ex * uz) + wy * wu - sb * w2 + 2.0 * (wz * vx - wx * vz) - sb * bd * bd
    tz = ((ex * sb - ey * ux) + wz * wu - uz * w2 + 2.0 * (wx * vy - wy * vx) - uz * q2
          + ssb * abd2)
    fx, fy, fz = c0x + L * tx, c0y + L * ty, c0z + L * tz
    x1, z1 = wx * ca - wz * sa, wx * sa + wz * ca
    Wx, Wy, Wz = x1, wy * cb - z1 * sb, wy * sb + z1 * cb
    x1, z1 = ex * ca - ez * sa, ex * sa + ez * ca
    Ex, Ey, Ez = x1, ey * cb - z1 * sb, ey * sb + z1 * cb
    ory, orz = ad * cb, ad * sb
    Ox, Oy, Oz = Wx - bd, Wy + ory, Wz + orz
    bx = Ex - (ory * Wz - orz * Wy)
    by = Ey - (orz * Wx + bd * Wz) - abd * sb
    bz = Ez + (bd * Wy + ory * Wx) + abd * cb
    IOx, IOy, IOz = Ix * Ox, Iy * Oy, Iz * Oz
    qa = (-mL * (uz * fx - ux * fz) - cb * (Iy * by + (Oz * IOx - Ox * IOz))
          - sb * (Iz * bz + (Ox * IOy - Oy * IOx)) - kx * a - cx * ad)
    qb = (mL * (ssb * fx - cb * fy + csb * fz) + (Ix * bx + (Oy * IOz - Oz * IOy))
          - ky * b - cy * bd)
    ma = mLLy * (cb * cb) + Iz * (sb * sb)
    return qa / ma * free, qb * inv_mb


@numba.njit(cache=True, fastmath=False, inline="always")
def _drive_at(hot, i, per_sample, out):  # pragma: no cover
    """The drive channels at fine index ``i`` for every experiment, into ``out`` (9, B):
    linear between samples, held after the last (``at`` of :func:`.swing.simulate_swing`)."""
    n_k, _, n_b = hot.shape
    last_k = n_k - 1
    k = i // per_sample
    r = i - k * per_sample
    if k >= last_k:
        for c in range(9):
            for j in range(n_b):
                out[c, j] = hot[last_k, c, j]
    elif r == 0:
        for c in range(9):
            for j in range(n_b):
                out[c, j] = hot[k, c, j]
    else:
        f = r / per_sample
        for c in range(9):
            for j in range(n_b):
                y0 = hot[k, c, j]
                out[c, j] = y0 + f * (hot[k + 1, c, j] - y0)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _run(hot, const, state, total, every, per_sample, h):  # pragma: no cover
    """The midpoint rule of every experiment of the batch, all advanced step by step.

    Each step depends on the one before, and one step of one experiment (two
    evaluations of :func:`_accel`, sines and divisions among them) is a chain of
    dependent operations; the experiments of the batch are independent chains. So the
    loop over the experiments runs inside the loop over the steps: the processor
    overlaps the chains of consecutive experiments. Integrating one experiment's whole
    transport after the other took about 1.3 times longer on the training campaign's
    batches (248-258 against 190-203 ns per experiment step, one core, 2026-12-18),
    with the same arithmetic in the same order: the states are the same bit for bit.
    """
    n_b = hot.shape[2]
    n_store = total // every + 1
    store = np.empty((n_store, 6, n_b))
    h2 = h / 2.0
    a_, b_, ad_, bd_ = state[0].copy(), state[1].copy(), state[2].copy(), state[3].copy()
    d = np.empty((9, n_b))
    dm = np.empty((9, n_b))
    for n in range(total + 1):
        _drive_at(hot, 2 * n, per_sample, d)
        last = n == total
        if not last:
            _drive_at(hot, 2 * n + 1, per_sample, dm)
        keep = last or n % every == 0
        s = n_store - 1 if last else n // every
        for j in range(n_b):
            L, Ix, Iy, Iz = const[0, j], const[1, j], const[2, j], const[3, j]
            mL, kx, ky, cx, cy = const[4, j], const[5, j], const[6, j], const[7, j], const[8, j]
            mLLy, free, inv_mb = const[9, j], const[10, j], const[11, j]
            a, b, ad, bd = a_[j], b_[j], ad_[j], bd_[j]
            sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
            k1a, k1b = _accel(a, b, sa, ca, sb, cb, ad, bd, d[0, j], d[1, j], d[2, j],
                              d[3, j], d[4, j], d[5, j], d[6, j], d[7, j], d[8, j], L, Ix,
                              Iy, Iz, mL, kx, ky, cx, cy, mLLy, free, inv_mb)
            if keep:
                store[s, 0, j], store[s, 1, j], store[s, 2, j] = a, b, ad
                store[s, 3, j], store[s, 4, j], store[s, 5, j] = bd, k1a, k1b
            if last:
                continue
            a2, b2 = a + h2 * ad, b + h2 * bd
            ad2, bd2 = ad + h2 * k1a, bd + h2 * k1b
            sa, ca, sb, cb = math.sin(a2), math.cos(a2), math.sin(b2), math.cos(b2)
            k2a, k2b = _accel(a2, b2, sa, ca, sb, cb, ad2, bd2, dm[0, j], dm[1, j],
                              dm[2, j], dm[3, j], dm[4, j], dm[5, j], dm[6, j], dm[7, j],
                              dm[8, j], L, Ix, Iy, Iz, mL, kx, ky, cx, cy, mLLy, free,
                              inv_mb)
            a_[j], b_[j] = a + h * ad2, b + h * bd2
            ad_[j], bd_[j] = ad + h * k2a, bd + h * k2b
    return store


@numba.njit(cache=True, fastmath=False, nogil=True)
def _hot(gravity, lin, omega, alpha, p0):  # pragma: no cover
    """The 9 drive channels of :func:`.swing._hot_samples`, time-major (K, 9, B)."""
    n_b, n_k = gravity.shape[0], gravity.shape[1]
    out = np.empty((n_k, 9, n_b))
    for j in range(n_b):
        px, py, pz = p0[0, j], p0[1, j], p0[2, j]
        for k in range(n_k):
            wx, wy, wz = omega[j, k, 0], omega[j, k, 1], omega[j, k, 2]
            ex, ey, ez = alpha[j, k, 0], alpha[j, k, 1], alpha[j, k, 2]
            # numpy.cross: c0 = a1 b2 - a2 b1, c1 = a2 b0 - a0 b2, c2 = a0 b1 - a1 b0
            epx, epy, epz = ey * pz - ez * py, ez * px - ex * pz, ex * py - ey * px
            wpx, wpy, wpz = wy * pz - wz * py, wz * px - wx * pz, wx * py - wy * px
            wwx, wwy, wwz = wy * wpz - wz * wpy, wz * wpx - wx * wpz, wx * wpy - wy * wpx
            out[k, 0, j] = lin[j, k, 0] - gravity[j, k, 0] + epx + wwx
            out[k, 1, j] = lin[j, k, 1] - gravity[j, k, 1] + epy + wwy
            out[k, 2, j] = lin[j, k, 2] - gravity[j, k, 2] + epz + wwz
            out[k, 3, j], out[k, 4, j], out[k, 5, j] = wx, wy, wz
            out[k, 6, j], out[k, 7, j], out[k, 8, j] = ex, ey, ez
    return out


def hot_samples(gravity: np.ndarray, linear_acceleration: np.ndarray,
                angular_velocity: np.ndarray, angular_acceleration: np.ndarray,
                p0: np.ndarray) -> np.ndarray:
    """The drive channels of the integrator at the samples, compiled (:func:`.swing._hot_samples`).

    ``c0 = a - g + α × p0 + ω × (ω × p0)``, then ω and α, with numpy's operations in
    numpy's order, so the result is the reference's bit for bit.

    Parameters
    ----------
    gravity, linear_acceleration, angular_velocity, angular_acceleration : ndarray, shape (B, K, 3)
        The tool drive in tool axes (m/s^2, m/s^2, rad/s, rad/s^2).
    p0 : ndarray, shape (3, B)
        Pivots, m.

    Returns
    -------
    ndarray, shape (K, 9, B)
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    return _hot(f(gravity), f(linear_acceleration), f(angular_velocity),
                f(angular_acceleration), f(p0))


def integrate_rk2(hot: np.ndarray, constants: Any, state: np.ndarray, total: int, every: int,
                  per_sample: int, h: float) -> np.ndarray:
    """Integrate a batch with the midpoint rule in the compiled kernel.

    Parameters
    ----------
    hot : ndarray, shape (K, 9, B)
        The drive channels at the samples (``_hot_samples`` of :mod:`.swing`).
    constants : SwingConstants
        The B pendulums.
    state : ndarray, shape (4, B)
        (a, b, ȧ, ḃ) at the start, rad and rad/s.
    total, every, per_sample : int
        Steps, the storage stride and the fine-grid points per drive sample.
    h : float
        Step, s.

    Returns
    -------
    ndarray, shape (total // every + 1, 6, B)
        (a, b, ȧ, ḃ, ä, b̈) at the stored steps, as :func:`.swing.simulate_swing` keeps them.
    """
    P = constants
    const = np.ascontiguousarray(np.stack([P.L, P.Ix, P.Iy, P.Iz, P.mL, P.kx, P.ky, P.cx,
                                           P.cy, P.mLLy, P.free, P.inv_mb]), dtype=np.float64)
    return _run(np.ascontiguousarray(hot, dtype=np.float64), const,
               np.ascontiguousarray(state, dtype=np.float64), int(total), int(every),
               int(per_sample), float(h))
