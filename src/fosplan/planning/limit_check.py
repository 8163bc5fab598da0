"""The dense checks of a time law: between TOPP-RA's grid points, and as the robot runs it.

Two motions can exceed the joint limits where nobody looks:

- **The time law between grid points.** toppra enforces the joint limits at its grid
  points only; between them the joint velocity ``q'(s) sd`` and acceleration
  ``q''(s) sd^2 + q'(s) sdd`` can exceed them. :func:`check_limits` samples a timed
  path densely (:class:`LimitCheck`).
- **The executed motion between output samples.** The robot (and the virtual cell)
  runs the quintic Hermite interpolant through the 4 ms output samples, not the time
  law. Its acceleration is continuous; where the law's path acceleration jumps inside
  a sample interval it overshoots, by 16 % of a full reversal ``+A -> -A`` halfway
  between two samples and by up to 75 % just after a sample (measured 1-12 % on the
  shipped tasks, 74 % on a straight joint line; ``docs/planning.md``, "The executed
  motion"). :func:`check_executed` applies the execution check of the robot
  (:func:`fosplan.robot.executable.check_executable`, the one the virtual cell applies
  before it runs a trajectory) to the output samples, with the planner's own, tighter
  tolerance :data:`PLANNER_TOLERANCE`.

:func:`fit_to_dt` is the repair shared by :func:`~fosplan.planning.timing.time_optimal`
and the FOS re-timing (:func:`~fosplan.planning.retime.retime`): it samples the law
smoothed over :data:`SMOOTHING_PERIODS` output periods
(:class:`~fosplan.planning.profile.SmoothedProfile`: the path acceleration ramps over
8 ms instead of jumping, and the motion lasts 8 ms longer), rounds it to a whole number
of output periods and slows it down uniformly (``t -> c t`` divides velocities by
``c`` and accelerations by ``c^2``) until both checks pass.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core.checks import check_positive, readonly
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.planning.profile import (
    GeometricPath,
    PathProfile,
    PathSample,
    SmoothedProfile,
    TimeLaw,
    sample_profile,
)
from fosplan.robot.executable import EXECUTION_TOLERANCE, ExecutionCheck, check_executable

#: The compiled dense check can run (:mod:`fosplan.planning.motion_kernel` needs numba).
_HAS_NUMBA = NUMBA_AVAILABLE

__all__ = [
    "DEFAULT_CHECK_RATE_HZ",
    "DEFAULT_PHASE_STEPS",
    "PLANNER_POSITION_TOLERANCE_RAD",
    "PLANNER_TOLERANCE",
    "SMOOTHING_PERIODS",
    "DtFit",
    "LimitCheck",
    "check_executed",
    "check_limits",
    "fit_to_dt",
]

logger = logging.getLogger(__name__)

#: Rate of the dense limit check, Hz.
DEFAULT_CHECK_RATE_HZ = 1000.0
#: Relative excess over a velocity or acceleration limit that the planner allows its
#: executed motion (0.1 %): a tenth of the execution check's
#: ``EXECUTION_TOLERANCE`` (1 %), so that no planned trajectory comes near a refusal.
PLANNER_TOLERANCE = 0.1 * EXECUTION_TOLERANCE
#: Excursion beyond a position limit that the planner allows its executed motion, rad
#: (a tenth of the execution check's).
PLANNER_POSITION_TOLERANCE_RAD = 1e-5
#: Smoothing window of the time laws, output periods (8 ms at 4 ms): long enough that
#: the interpolant through the samples of the smoothed law stays within about 1 % of
#: the limits, one window longer than the law (``docs/planning.md``, "The executed
#: motion").
SMOOTHING_PERIODS = 2
#: Roundings of a time law to whole output periods that :func:`fit_to_dt` tries for an
#: executable one before it slows the law down uniformly (4 periods: 16 ms at 4 ms).
DEFAULT_PHASE_STEPS = 4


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

    @classmethod
    def from_execution(cls, report: ExecutionCheck, n_samples: int) -> LimitCheck:
        """The velocity and acceleration ratios of an execution check."""
        return cls(report.velocity_ratio, report.acceleration_ratio, int(n_samples))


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
    n_samples = int(t.shape[0] + profile.times.shape[0])
    peaks = _compiled_peaks(path, profile, t)
    if peaks is None:
        right = sample_profile(path, profile, t, side="right")
        left = sample_profile(path, profile, profile.times, side="left")
        peaks = (np.abs(np.vstack([right.qd, left.qd])).max(axis=0),
                 np.abs(np.vstack([right.qdd, left.qdd])).max(axis=0))
    return LimitCheck(readonly(peaks[0] / limits.velocity),
                      readonly(peaks[1] / limits.acceleration), n_samples)


def _compiled_peaks(path: GeometricPath, profile: PathProfile, t: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`check_limits`' peaks by the compiled kernel (the same values bit for bit,
    :mod:`fosplan.planning.motion_kernel`), or None where it does not apply: a path
    without spline pieces (not a :class:`~fosplan.planning.curves.JointPath`), a
    smoothed law, no numba, or a path position outside [0, 1] (the numpy path raises)."""
    pieces = getattr(path, "spline_pieces", None)
    if not _HAS_NUMBA or pieces is None or not isinstance(profile, PathProfile):
        return None
    from fosplan.planning.motion_kernel import motion_peaks

    return motion_peaks(profile.gridpoints, profile.sd, profile.sdd, profile.times, *pieces,
                        t, profile.times)


def check_executed(sample: PathSample | Trajectory, limits: JointLimits, *,
                   tolerance: float = PLANNER_TOLERANCE,
                   position_tolerance_rad: float = PLANNER_POSITION_TOLERANCE_RAD
                   ) -> ExecutionCheck:
    """The execution check of the motion the robot runs through output samples.

    Parameters
    ----------
    sample : PathSample or Trajectory
        Output samples (every ``dt``), K >= 2: their ``t`` (s), ``q`` (rad), ``qd``
        (rad/s) and ``qdd`` (rad/s^2) are used.
    limits : JointLimits
        Position (rad), velocity (rad/s) and acceleration (rad/s^2) limits.
    tolerance : float, default ``PLANNER_TOLERANCE``
        Relative excess over a velocity or acceleration limit tolerated.
    position_tolerance_rad : float, default ``PLANNER_POSITION_TOLERANCE_RAD``
        Excursion beyond a position limit tolerated, rad.

    Returns
    -------
    ExecutionCheck
        :func:`fosplan.robot.executable.check_executable` of the samples' quintic
        Hermite interpolant (``Trajectory.sample``), the motion the cell executes.
    """
    traj = (sample if isinstance(sample, Trajectory)
            else Trajectory(sample.t, sample.q, sample.qd, sample.qdd))
    return check_executable(traj, limits, tolerance=tolerance,
                            position_tolerance_rad=position_tolerance_rad,
                            name="the planned samples")


@dataclass(frozen=True, eq=False)
class DtFit:
    """A time law rounded to whole output periods and slowed until the dense check passed.

    Attributes
    ----------
    passed : bool
        The dense check of ``profile`` passed (otherwise the slow-downs ran out and
        ``profile`` is the last one tried).
    profile : PathProfile
        The rounded (and slowed) law before smoothing.
    law : SmoothedProfile or PathProfile
        The law the samples follow: ``profile`` smoothed (``profile`` itself without
        smoothing); its duration is a whole number of ``dt``.
    times : ndarray, shape (K,)
        Output sample times every ``dt`` from 0, the last one exactly the duration of
        ``law``, s.
    check : LimitCheck
        Dense check of ``profile`` (the check rate; every output sample too when the
        law is not smoothed).
    sample : PathSample
        The output samples of ``profile`` at ``times``.
    execution : ExecutionCheck
        Execution check of the motion through ``sample`` (:func:`check_executed`).
    repair_scale : float
        Uniform time scale the checks required before the rounding (1 when the law
        already respected the limits between grid points and its smoothed samples
        were executable).
    time_scale : float
        Total time scale applied to the law: ``repair_scale``, the rounding and the
        search of the roundings.
    """

    passed: bool
    profile: PathProfile
    law: TimeLaw
    times: np.ndarray
    check: LimitCheck
    sample: PathSample
    execution: ExecutionCheck
    repair_scale: float
    time_scale: float

    @property
    def executed_check(self) -> LimitCheck:
        """The velocity and acceleration ratios of the executed motion."""
        return LimitCheck.from_execution(self.execution, int(self.times.shape[0]))


def fit_to_dt(path: GeometricPath, raw: PathProfile, limits: JointLimits, *, dt: float,
              rate_hz: float, rtol: float, max_repairs: int,
              on_retry: Callable[[int, LimitCheck], None] | None = None,
              tolerance: float = PLANNER_TOLERANCE,
              smoothing_periods: int = SMOOTHING_PERIODS,
              phase_steps: int = DEFAULT_PHASE_STEPS) -> DtFit:
    """Smooth ``raw``, round it to whole output periods and slow it down until the checks pass.

    1. The law is smoothed over ``w = smoothing_periods dt``
       (:class:`~fosplan.planning.profile.SmoothedProfile`: its path acceleration ramps
       over ``w`` where ``raw``'s jumps, and it lasts ``w`` longer) and its duration
       rounded up to a whole number ``N`` of ``dt`` (a uniform slow-down of ``raw`` by
       less than ``dt / T``). The unsmoothed law is checked densely
       (:func:`check_limits` at ``rate_hz``, within ``rtol``); if it fails, it is
       slowed uniformly by :attr:`LimitCheck.time_scale_needed` (a repair).
    2. The output samples every ``dt`` of the smoothed law must lie within the limits
       (within ``rtol``), and the motion the robot executes through them must pass
       the execution check (:func:`check_executed`, within ``tolerance``). They are
       tried at ``N``, ``N + 1``, ..., ``N + phase_steps - 1`` periods (the residual
       overshoot of the interpolant depends on where the ramps fall between the
       samples); the first that passes is returned.
    3. If none passes, the law is slowed uniformly by the largest
       :attr:`LimitCheck.time_scale_needed` of those tried (a repair) and step 2
       repeated, at most ``max_repairs`` repairs in all.

    Parameters
    ----------
    path : GeometricPath
        The path ``raw`` traverses.
    raw : PathProfile
        The time law to fit, at rest at both ends.
    limits : JointLimits
        Position (rad), velocity (rad/s) and acceleration (rad/s^2) limits.
    dt : float
        Output sample period, s.
    rate_hz : float
        Rate of the dense check of the law, Hz.
    rtol : float
        Relative excess over a limit that the checks of the law and of the samples
        tolerate.
    max_repairs : int
        Largest number of uniform slow-downs.
    on_retry : callable, optional
        Called as ``on_retry(attempt, check)`` before every repair (for the caller's
        log), with the check that failed (the law's, or the worst executed motion's).
    tolerance : float, default ``PLANNER_TOLERANCE``
        Relative excess over a velocity or acceleration limit that the executed motion
        may have.
    smoothing_periods : int, default ``SMOOTHING_PERIODS``
        Smoothing window in output periods (>= 0; 0: the law is not smoothed).
    phase_steps : int, default ``DEFAULT_PHASE_STEPS``
        Roundings tried per repair (>= 1).

    Returns
    -------
    DtFit
        ``passed`` False when a check still fails after ``max_repairs`` repairs.
    """
    t_raw = raw.duration
    window = smoothing_periods * dt

    def rounded(n_steps: int) -> tuple[PathProfile, TimeLaw, np.ndarray, float]:
        c_total = (n_steps * dt - window) / t_raw
        profile = raw.time_scaled(c_total)
        law: TimeLaw = SmoothedProfile(profile, window) if window > 0 else profile
        times = np.arange(n_steps + 1) * dt
        times[-1] = law.duration  # equal up to round-off; the end is then exact
        return profile, law, times, c_total

    # c is the scale of raw before rounding to dt.
    c = 1.0
    for attempt in range(max_repairs + 1):
        n_min = max(1, math.ceil((c * t_raw + window) / dt - 1e-9))
        profile, law, times, c_total = rounded(n_min)
        check = check_limits(path, profile, limits, rate_hz=rate_hz,
                             times=None if window > 0 else times)
        if not check.passes(rtol):
            sample = sample_profile(path, law, times)
            execution = check_executed(sample, limits, tolerance=tolerance)
            if on_retry is not None:
                on_retry(attempt, check)
            c = c_total * check.time_scale_needed * (1.0 + 1e-9)
            continue
        # The law passes at n_min, so at every longer rounding (its velocities fall as
        # 1/c, its accelerations as 1/c^2): search the roundings for an executable one.
        worst: LimitCheck | None = None
        need = 1.0
        for n_steps in range(n_min, n_min + phase_steps):
            profile, law, times, c_total = rounded(n_steps)
            sample = sample_profile(path, law, times)
            execution = check_executed(sample, limits, tolerance=tolerance)
            at_samples = LimitCheck(readonly(np.abs(sample.qd).max(axis=0) / limits.velocity),
                                    readonly(np.abs(sample.qdd).max(axis=0)
                                             / limits.acceleration), int(times.shape[0]))
            if execution.executable and at_samples.passes(rtol):
                if n_steps > n_min:
                    check = check_limits(path, profile, limits, rate_hz=rate_hz,
                                         times=None if window > 0 else times)
                return DtFit(True, profile, law, times, check, sample, execution, c,
                             c_total)
            executed = LimitCheck.from_execution(execution, int(times.shape[0]))
            if not executed.passes(tolerance):
                step = executed.time_scale_needed
            elif not at_samples.passes(rtol):
                step = at_samples.time_scale_needed
            else:  # a position, which no ratio measures: 1 % and look again
                step = 1.01
            if c_total * step > need:
                need, worst = c_total * step, executed
        if on_retry is not None and worst is not None:
            on_retry(attempt, worst)
        c = need * (1.0 + 1e-9)
    return DtFit(False, profile, law, times, check, sample, execution, c, c_total)
