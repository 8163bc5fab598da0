"""The overshoot of a generic hanging pendulum driven by the TCP motion: a margin feature.

The paper's packages "behave similarly to a driven pendulum" (Sec. IV-B). Whatever the
package, its content settles, when the tool holds a constant specific force, at the
angle that force prescribes (the quasi-static tilt, which Model 1 and the loads of
Eq. 9 already carry); a trajectory that changes the force quickly makes it overshoot
that angle. :func:`swing_overshoot` integrates a *unit* damped pendulum (natural
frequency ``frequency_hz``, damping ratio ``damping_ratio``: a response-spectrum
oscillator, not a model of any one package) driven by the direction of the specific
force in the tool frame, and returns, per edge, how far it swings toward that edge
beyond the quasi-static angle. The margin model learns how much that overshoot costs.

Frames: the TCP z axis points into the package; the content hangs along −f, f = a_TCP −
g the specific force. The quasi-static swing angles toward tool x and y are
ψ_eq = (atan2(h_x, h_z), atan2(h_y, h_z)), h = −R^T f / |f|, and each obeys
ψ̈ = −ω² (ψ − ψ_eq) − 2 ζ ω ψ̇ from rest at ψ_eq(t_0).

Integration: semi-implicit Euler with steps of at most 2 ms, ψ_eq interpolated linearly
between samples. With a constant step that recursion is a linear time-invariant filter,
so every run of equal sample intervals is one :func:`scipy.signal.lfilter` call
(:func:`_integrate`); :func:`_integrate_reference` is the same recursion as a plain loop,
kept as the reference it is tested against (agreement to 1e-9 rad).
"""

from __future__ import annotations

import logging
import math
from typing import Final

import numpy as np
from scipy.signal import lfilter, ss2tf

from fosplan.core import TcpMotion
from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ShapeError
from fosplan.models.loads import STANDARD_GRAVITY

__all__ = ["DEFAULT_SWING_DAMPING", "DEFAULT_SWING_HZ", "SWING_MAX_STEP_S", "swing_overshoot"]

logger = logging.getLogger(__name__)

#: Natural frequency of the response oscillator, Hz (the real recordings swing at about
#: 3 Hz; heavier packages on longer envelopes lower: 2 Hz is in between).
DEFAULT_SWING_HZ: Final = 2.0
#: Damping ratio of the response oscillator (lightly damped: it measures excitation).
DEFAULT_SWING_DAMPING: Final = 0.1
#: Largest integration step, s (ω dt <= 0.025 at 2 Hz).
SWING_MAX_STEP_S: Final = 0.002
_MAX_STEP_S: Final = SWING_MAX_STEP_S


def swing_overshoot(t: np.ndarray, tcp: TcpMotion, edge_directions: np.ndarray, *,
                    frequency_hz: float = DEFAULT_SWING_HZ,
                    damping_ratio: float = DEFAULT_SWING_DAMPING) -> np.ndarray:
    """Swing beyond the quasi-static angle toward every edge, along a TCP motion.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times, s, non-decreasing.
    tcp : TcpMotion
        TCP motion at those samples (base frame, z up).
    edge_directions : ndarray, shape (4, 3)
        Edge directions v_j in the TCP frame.
    frequency_hz, damping_ratio : float
        The response oscillator (module docstring).

    Returns
    -------
    ndarray, shape (T, 4)
        (ψ − ψ_eq) · v_j, rad: > 0 when the content swings further toward edge j than
        the quasi-static angle.
    """
    t = as_array("t", t, (None,), unit="s")
    n = t.shape[0]
    if tcp.rotation.shape[0] != n:
        raise ShapeError(f"t has {n} samples but the TCP motion {tcp.rotation.shape[0]}")
    v = as_array("edge_directions", edge_directions, (4, 3))
    w = 2.0 * math.pi * check_positive("frequency_hz", frequency_hz, unit="Hz")
    z = check_positive("damping_ratio", damping_ratio, unit="")
    f = tcp.linear_acceleration - np.asarray(STANDARD_GRAVITY)            # (T, 3) base
    h = -np.einsum("tji,tj->ti", tcp.rotation, f)                          # R^T (−f)
    eq = np.stack([np.arctan2(h[:, 0], h[:, 2]), np.arctan2(h[:, 1], h[:, 2])], axis=1)
    psi = _integrate(t, eq, w, z)
    over = psi - eq
    return over @ v[:, :2].T


def _integrate_reference(t: np.ndarray, eq: np.ndarray, w: float, z: float) -> np.ndarray:
    """ψ (T, 2) by the semi-implicit Euler loop, from rest at ``eq[0]`` (the reference)."""
    n = t.shape[0]
    psi = np.empty((n, 2))
    psi[0] = eq[0]
    x, xd = eq[0].copy(), np.zeros(2)
    for k in range(1, n):
        dt = float(t[k] - t[k - 1])
        if dt <= 0:
            psi[k] = x
            continue
        m = _substeps(dt)
        h_dt = dt / m
        for s in range(m):
            target = eq[k - 1] + (eq[k] - eq[k - 1]) * ((s + 0.5) / m)
            xd = xd + h_dt * (-w * w * (x - target) - 2.0 * z * w * xd)   # semi-implicit
            x = x + h_dt * xd
        psi[k] = x
    return psi


def _substeps(dt: float) -> int:
    """Sub-steps of an interval of ``dt`` s: at most 2 ms each (an exact multiple of
    2 ms, up to rounding, is split exactly)."""
    return max(1, math.ceil(dt / _MAX_STEP_S - 1e-6))


# Sample intervals that differ by less than this fraction share one filter.
_SAME_STEP_RTOL: Final = 1e-9


def _integrate(t: np.ndarray, eq: np.ndarray, w: float, z: float) -> np.ndarray:
    """ψ (T, 2): :func:`_integrate_reference`, one linear filter per run of equal steps.

    With step h the recursion on y = (ψ, ψ̇) is y' = A y + B u (u the interpolated ψ_eq at
    the mid-step), and the sample value is ψ after the last sub-step of an interval. A
    run that starts from state y0 is filtered from zero state with two inputs (c2, c1)
    prepended such that A B c2 + B c1 = y0 (the pair (A, B) is controllable).
    """
    n = t.shape[0]
    psi = np.empty((n, 2))
    psi[0] = eq[0]
    if n == 1:
        return psi
    dt = np.diff(t)
    runs = 1 + int(np.count_nonzero(np.abs(np.diff(dt)) > _SAME_STEP_RTOL * np.abs(dt[1:])))
    if runs > max(4, n // 8):  # irregular sampling: a filter per run would cost more
        return _integrate_reference(t, eq, w, z)
    x, xd = eq[0].copy(), np.zeros(2)
    k = 0  # intervals dt[:k] are done; psi[k] is set
    while k < n - 1:
        d = float(dt[k])
        if d <= 0:
            psi[k + 1] = x
            k += 1
            continue
        same = np.abs(dt[k:] - d) <= _SAME_STEP_RTOL * d
        end = k + (int(np.argmin(same)) if not same.all() else same.shape[0])
        steps = float(dt[k:end].mean())
        m = _substeps(steps)
        h = steps / m
        a11, a12 = 1.0 - w * w * h * h, h * (1.0 - 2.0 * z * w * h)
        a21, a22 = -w * w * h, 1.0 - 2.0 * z * w * h
        a_mat = np.array([[a11, a12], [a21, a22]])
        b_vec = np.array([w * w * h * h, w * w * h])
        c_out = np.array([1.0, 0.0]) @ a_mat        # output: ψ after the step
        num, den = ss2tf(a_mat, b_vec[:, None], c_out[None, :], [[b_vec[0]]])
        frac = (np.arange(m) + 0.5) / m
        lo, hi = eq[k:end], eq[k + 1:end + 1]
        u = (lo[:, None, :] + (hi - lo)[:, None, :] * frac[None, :, None]).reshape(-1, 2)
        pre = np.linalg.solve(np.column_stack([a_mat @ b_vec, b_vec]), np.vstack([x, xd]))
        out = lfilter(num[0], den, np.vstack([pre, u]), axis=0)   # ψ after every input
        psi[k + 1:end + 1] = out[2 + m - 1::m]
        x = out[-1].copy()
        xd = (out[-1] - out[-2]) / h
        k = end
    return psi
