"""The dense check of joint velocities and accelerations between TOPP-RA's grid points.

toppra enforces the joint limits at its grid points only; between them the joint
velocity ``q'(s) sd`` and acceleration ``q''(s) sd^2 + q'(s) sdd`` can exceed them.
:func:`check_limits` samples a timed path densely (:class:`LimitCheck`), and
:func:`fit_to_dt` rounds a time law to a whole number of output periods and slows it
down uniformly (``t -> c t`` divides velocities by ``c`` and accelerations by ``c^2``)
until that check passes: the repair shared by :func:`~fosplan.planning.timing.time_optimal`
and the FOS re-timing (:func:`~fosplan.planning.retime.retime`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core.checks import check_positive, readonly
from fosplan.core.limits import JointLimits
from fosplan.planning.profile import GeometricPath, PathProfile, sample_profile

__all__ = [
    "DEFAULT_CHECK_RATE_HZ",
    "DtFit",
    "LimitCheck",
    "check_limits",
    "fit_to_dt",
]

logger = logging.getLogger(__name__)

#: Rate of the dense limit check, Hz.
DEFAULT_CHECK_RATE_HZ = 1000.0


@dataclass(frozen=True, eq=False)
class LimitCheck:
    """Peak joint velocity and acceleration of a timed path relative to the limits.

    Attributes
    ----------
    velocity_ratio : ndarray, shape (n,)
        ``max_t |qd_j| / velocity_limit_j`` per joint (1 = at the limit).
    acceleration_ratio : ndarray, shape (n,)
        ``max_t |qdd_j| / acceleration_limit_j`` per joint.
    n_samples : int
        Number of times checked (both sides of every grid time count once).
    """

    velocity_ratio: np.ndarray
    acceleration_ratio: np.ndarray
    n_samples: int

    @property
    def worst_ratio(self) -> float:
        """Largest ratio over joints and both quantities."""
        return float(max(self.velocity_ratio.max(), self.acceleration_ratio.max()))

    @property
    def time_scale_needed(self) -> float:
        """Smallest uniform time scale ``c >= 1`` that brings every ratio to <= 1.

        Velocities scale with ``1/c`` and accelerations with ``1/c^2``, so
        ``c = max(1, max velocity ratio, sqrt(max acceleration ratio))``.
        """
        return float(max(1.0, self.velocity_ratio.max(),
                         math.sqrt(float(self.acceleration_ratio.max()))))

    def passes(self, rtol: float) -> bool:
        """True when no ratio exceeds ``1 + rtol``."""
        return self.worst_ratio <= 1.0 + rtol


def check_limits(path: GeometricPath, profile: PathProfile, limits: JointLimits, *,
                 rate_hz: float = DEFAULT_CHECK_RATE_HZ,
                 times: ArrayLike | None = None) -> LimitCheck:
    """Check joint velocities and accelerations densely, not only at the grid points.

    The motion is sampled at ``rate_hz``, at the extra ``times`` (e.g. the output
    samples) and at every grid time from both sides (the path acceleration jumps
    there).

    Parameters
    ----------
    path : GeometricPath
    profile : PathProfile
    limits : JointLimits
        Velocity (rad/s) and acceleration (rad/s^2) limits; positions are not checked.
    rate_hz : float, default ``DEFAULT_CHECK_RATE_HZ``
        Sampling rate of the check, Hz.
    times : ndarray, shape (K,), optional
        Further times to check, s.

    Returns
    -------
    LimitCheck
    """
    rate_hz = check_positive("rate_hz", rate_hz, unit="Hz")
    T = profile.duration
    dense = np.linspace(0.0, T, max(2, math.ceil(T * rate_hz) + 1))
    parts = [dense, profile.times]
    if times is not None:
        parts.append(np.asarray(times, dtype=np.float64).ravel())
    t = np.unique(np.concatenate(parts))
    right = sample_profile(path, profile, t, side="right")
    left = sample_profile(path, profile, profile.times, side="left")
    qd = np.vstack([right.qd, left.qd])
    qdd = np.vstack([right.qdd, left.qdd])
    return LimitCheck(readonly(np.abs(qd).max(axis=0) / limits.velocity),
                      readonly(np.abs(qdd).max(axis=0) / limits.acceleration),
                      int(t.shape[0] + profile.times.shape[0]))


@dataclass(frozen=True, eq=False)
class DtFit:
    """A time law rounded to whole output periods and slowed until the dense check passed.

    Attributes
    ----------
    passed : bool
        The dense check of ``profile`` passed (otherwise the slow-downs ran out and
        ``profile`` is the last one tried).
    profile : PathProfile
        The rounded (and slowed) law; its duration is a whole number of ``dt``.
    times : ndarray, shape (K,)
        Output sample times every ``dt`` from 0, the last one exactly the duration, s.
    check : LimitCheck
        Dense check of ``profile`` (the check rate and every output sample).
    repair_scale : float
        Uniform time scale the check required before the rounding (1 when the law
        already respected the limits between grid points).
    time_scale : float
        Total time scale applied to the law: ``repair_scale`` and the rounding.
    """

    passed: bool
    profile: PathProfile
    times: np.ndarray
    check: LimitCheck
    repair_scale: float
    time_scale: float


def fit_to_dt(path: GeometricPath, raw: PathProfile, limits: JointLimits, *, dt: float,
              rate_hz: float, rtol: float, max_repairs: int,
              on_retry: Callable[[int, LimitCheck], None] | None = None) -> DtFit:
    """Round ``raw`` up to a whole number of ``dt`` and slow it down until the dense check passes.

    The duration is rounded up to a whole number of ``dt`` (a uniform slow-down by
    less than ``dt / T``) and the law checked densely (:func:`check_limits` at
    ``rate_hz`` and at every output sample). If a ratio exceeds ``1 + rtol``, the law
    is slowed uniformly by :attr:`LimitCheck.time_scale_needed`, rounded again and
    checked again, at most ``max_repairs`` times.

    Parameters
    ----------
    path : GeometricPath
        The path ``raw`` traverses.
    raw : PathProfile
        The time law to fit.
    limits : JointLimits
        Velocity (rad/s) and acceleration (rad/s^2) limits.
    dt : float
        Output sample period, s.
    rate_hz : float
        Rate of the dense check, Hz.
    rtol : float
        Relative excess over a limit that the check tolerates.
    max_repairs : int
        Largest number of slow-downs.
    on_retry : callable, optional
        Called as ``on_retry(attempt, check)`` after every failed check that is
        followed by a slow-down (for the caller's log).

    Returns
    -------
    DtFit
        ``passed`` False when the check still fails after ``max_repairs`` slow-downs.
    """
    t_raw = raw.duration
    # c is the scale before rounding to dt.
    c = 1.0
    for attempt in range(max_repairs + 1):
        n_steps = max(1, math.ceil(c * t_raw / dt - 1e-9))
        c_total = n_steps * dt / t_raw
        profile = raw.time_scaled(c_total)
        times = np.arange(n_steps + 1) * dt
        times[-1] = profile.duration  # equal up to round-off; the end is then exact
        check = check_limits(path, profile, limits, rate_hz=rate_hz, times=times)
        if check.passes(rtol):
            return DtFit(True, profile, times, check, c, c_total)
        if on_retry is not None:
            on_retry(attempt, check)
        c = c_total * check.time_scale_needed * (1.0 + 1e-9)
    return DtFit(False, profile, times, check, c, c_total)
