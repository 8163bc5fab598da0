"""Time parameterization of joint paths: TOPP-RA at the robot's limits, checked densely.

:func:`time_optimal` finds the fastest rest-to-rest traversal of a
:class:`~fosplan.planning.curves.JointPath` under joint velocity and acceleration limits
with TOPP-RA (toppra 0.6.10; H. Pham and Q.-C. Pham, "A New Approach to Time-Optimal
Path Parameterization Based on Reachability Analysis", IEEE T-RO 34(3), 2018). toppra
enforces the limits at its grid points only; between them the joint velocity
``q'(s) sd`` and acceleration ``q''(s) sd^2 + q'(s) sdd`` can exceed them. The result is
therefore sampled densely (1 kHz) and, if a limit is exceeded, slowed down by a uniform
time scaling ``t -> c t``, which divides velocities by ``c`` and accelerations by
``c^2``, until the dense check passes. The output samples follow the law smoothed over
8 ms (the robot runs their quintic interpolant, which cannot follow a jump of the
acceleration), and the motion through them must pass the robot's execution check
(:mod:`fosplan.robot.executable`) within 0.1 % of the limits
(:func:`~fosplan.planning.limit_check.fit_to_dt`). :func:`uniform` times the same path
with every velocity and acceleration limit scaled by one factor.

The time law is toppra's ``ParametrizeConstAccel``: the path acceleration ``sdd`` is
constant between grid points, so ``sd^2`` is linear in ``s`` there
(:class:`PathProfile`). The FOS-constrained refinement re-times along the same ``s``
by changing the grid velocities of a profile.

This module owns the timing result and the two timing functions. The time law and its
samples are in :mod:`fosplan.planning.profile`, the dense check and its repair in
:mod:`fosplan.planning.limit_check`, the toppra calls in :mod:`fosplan.planning.topp`;
their public names used here are re-exported.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from fosplan.core.checks import check_positive
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ShapeError, ValidationError
from fosplan.planning.limit_check import (
    DEFAULT_CHECK_RATE_HZ,
    LimitCheck,
    check_limits,
    fit_to_dt,
)
from fosplan.planning.outcome import TimedOutcome
from fosplan.planning.profile import GeometricPath, PathProfile, PathSample, sample_profile
from fosplan.planning.topp import (
    joint_limit_constraints,
    profile_from_velocities,
    return_codes,
    solve_rest_to_rest,
)

__all__ = [
    "DEFAULT_CHECK_RATE_HZ",
    "DEFAULT_DT_S",
    "DEFAULT_GRID_POINTS",
    "GeometricPath",
    "LimitCheck",
    "PathProfile",
    "PathSample",
    "TimingResult",
    "TimingStatus",
    "check_limits",
    "sample_profile",
    "time_optimal",
    "uniform",
]

logger = logging.getLogger(__name__)

#: Output sample period, s (250 Hz, the rate of the robot interface).
DEFAULT_DT_S = 0.004
#: TOPP-RA grid points, uniform in s.
DEFAULT_GRID_POINTS = 501


# ------------------------------------------------------------------------ results


class TimingStatus(enum.Enum):
    """Outcome of :func:`time_optimal` (after toppra's ``ParameterizationReturnCode``)."""

    #: A rest-to-rest trajectory within the limits on the dense check.
    SUCCESS = "success"
    #: toppra found no controllable parameterization (``FailUncontrollable``).
    INFEASIBLE = "infeasible"
    #: toppra stopped on a numerical problem (``ErrForwardPassFail``, ``ErrShortPath``,
    #: ``ErrUnknown``) or returned non-finite velocities.
    SOLVER_ERROR = "solver_error"
    #: The dense check still failed after the allowed number of slow-downs.
    LIMITS_EXCEEDED = "limits_exceeded"


@dataclass(frozen=True, eq=False)
class TimingResult(TimedOutcome):
    """Result of :func:`time_optimal` / :func:`uniform`.

    Attributes
    ----------
    status : TimingStatus
        SUCCESS or the kind of failure.
    reason : str
        Human-readable explanation (what toppra returned, what the check did).
    trajectory : Trajectory or None
        Samples every ``dt`` from 0 to ``duration_s`` of ``profile`` smoothed over
        ``SMOOTHING_PERIODS`` samples, at rest at both ends, checked against ``limits``
        and executable (SUCCESS only).
    sample : PathSample or None
        The same samples with the path parameter ``s``, ``sd`` (1/s), ``sdd``
        (1/s^2) of the smoothed law (SUCCESS only).
    profile : PathProfile or None
        The final time law over the grid (after the slow-down), before the smoothing
        (which makes the samples last ``SMOOTHING_PERIODS dt`` longer); None when
        toppra failed.
    limits : JointLimits
        The limits the path was timed against (scaled ones for :func:`uniform`).
    limit_scale : float
        Factor the robot's velocity and acceleration limits were scaled by (1 for
        :func:`time_optimal`).
    grid_points : int
        TOPP-RA grid points.
    dt : float
        Output sample period, s.
    toppra_duration_s : float
        Duration of toppra's own solution, s (NaN when it failed).
    repair_scale : float
        Uniform time scale the dense check required (1 when toppra's solution already
        respected the limits between grid points).
    time_scale : float
        Total time scale applied to toppra's solution: ``repair_scale`` and the
        rounding of the duration up to a whole number of ``dt``.
    toppra_check : LimitCheck or None
        Dense check of toppra's own solution.
    final_check : LimitCheck or None
        Dense check of the returned time law (1 kHz and every output sample).
    executed_check : LimitCheck or None
        Peak velocity and acceleration ratios of the motion the robot executes through
        the output samples (their quintic Hermite interpolant, the execution check of
        :mod:`fosplan.robot.executable`).
    compute_time_s : float
        Wall time of the whole call, s.
    """

    STATUS_TYPE = TimingStatus

    status: TimingStatus
    reason: str
    trajectory: Trajectory | None
    sample: PathSample | None
    profile: PathProfile | None
    limits: JointLimits
    limit_scale: float
    grid_points: int
    dt: float
    toppra_duration_s: float
    repair_scale: float = 1.0
    time_scale: float = 1.0
    toppra_check: LimitCheck | None = None
    final_check: LimitCheck | None = None
    executed_check: LimitCheck | None = None
    compute_time_s: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if (self.status is TimingStatus.SUCCESS) != (self.trajectory is not None):
            raise ValidationError("a TimingResult has a trajectory exactly when it succeeded")

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable key numbers (status, durations, scales, peak ratios)."""
        out: dict[str, Any] = {
            "status": self.status.value, "reason": self.reason,
            "duration_s": self.duration_s, "toppra_duration_s": self.toppra_duration_s,
            "repair_scale": self.repair_scale, "time_scale": self.time_scale,
            "limit_scale": self.limit_scale, "grid_points": self.grid_points, "dt_s": self.dt,
        }
        for key, chk in (("toppra_check", self.toppra_check), ("final_check", self.final_check),
                         ("executed_check", self.executed_check)):
            if chk is not None:
                out[key] = {"velocity_ratio": chk.velocity_ratio.tolist(),
                            "acceleration_ratio": chk.acceleration_ratio.tolist()}
        return out


# ------------------------------------------------------------------------ TOPP-RA


def _count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValidationError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)


def _check_path(path: GeometricPath, s: np.ndarray, limits: JointLimits) -> None:
    """Reject a path that leaves the position limits, is not finite or does not move."""
    q = np.asarray(path(s, 0), dtype=np.float64)
    if q.shape != (s.shape[0], limits.n):
        raise ShapeError.expected("path(s)", q.shape, f"({s.shape[0]}, {limits.n})")
    for order in (0, 1, 2):
        values = q if order == 0 else np.asarray(path(s, order), dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            k, j = (int(i) for i in np.argwhere(bad)[0])
            raise ValidationError(
                f"the path's derivative of order {order} is not finite at s = {s[k]:.6g}, "
                f"joint {j + 1}: {values[k, j]} rad"
            )
    limits.check(q)
    travel = float(np.abs(q - q[0]).max())
    if travel < 1e-9:
        raise ValidationError(
            f"the path does not move (largest joint travel {travel:.3g} rad); nothing to time"
        )


def time_optimal(
    path: GeometricPath,
    limits: JointLimits,
    *,
    grid_points: int = DEFAULT_GRID_POINTS,
    dt: float = DEFAULT_DT_S,
    check_rate_hz: float = DEFAULT_CHECK_RATE_HZ,
    rtol: float = 1e-6,
    max_repairs: int = 5,
    solver_wrapper: str = "compiled",
) -> TimingResult:
    """Fastest rest-to-rest traversal of ``path`` within joint velocity and acceleration limits.

    1. TOPP-RA (``toppra.algorithm.TOPPRA`` with ``JointVelocityConstraint`` and
       ``JointAccelerationConstraint``, interpolation discretization) on
       ``grid_points`` points uniform in ``s``, from ``sd = 0`` to ``sd = 0``
       (rest to rest), time law ``ParametrizeConstAccel``.
    2. The law is smoothed over ``SMOOTHING_PERIODS dt`` and its duration rounded up
       to a whole number of ``dt`` (a uniform slow-down by less than ``dt / T``).
    3. Dense check (:func:`check_limits`: ``check_rate_hz`` and both sides of every
       grid time). If a ratio exceeds ``1 + rtol``, the law is slowed uniformly by
       :attr:`LimitCheck.time_scale_needed`, rounded again and checked again. The
       output samples must be within ``limits`` (``rtol``) and the motion the robot
       executes through them within 0.1 % (``limit_check.check_executed``); a few
       longer roundings are tried, then the law is slowed uniformly again; at most
       ``max_repairs`` slow-downs in all (:func:`~fosplan.planning.limit_check.fit_to_dt`).
    4. The smoothed motion is sampled every ``dt`` from 0 to the duration.

    Parameters
    ----------
    path : GeometricPath
        Joint path over ``s`` in ``path.path_interval`` (a
        :class:`~fosplan.planning.curves.JointPath`).
    limits : JointLimits
        Velocity (rad/s) and acceleration (rad/s^2) limits; the path must lie within
        the position limits.
    grid_points : int, default ``DEFAULT_GRID_POINTS``
        TOPP-RA grid points (>= 3).
    dt : float, default ``DEFAULT_DT_S``
        Output sample period, s.
    check_rate_hz : float, default ``DEFAULT_CHECK_RATE_HZ``
        Rate of the dense check, Hz.
    rtol : float, default 1e-6
        Relative excess over a limit that the check tolerates (the slack of
        :meth:`JointLimits.check`).
    max_repairs : int, default 5
        Largest number of slow-downs.
    solver_wrapper : {"compiled", "seidel", "hotqpoases"}, default "compiled"
        The TOPP-RA solve (:func:`~fosplan.planning.topp.solve_rest_to_rest`): the
        compiled reachability kernel, or toppra's own solver wrapper (the reference).

    Returns
    -------
    TimingResult
        SUCCESS with the trajectory, or INFEASIBLE / SOLVER_ERROR / LIMITS_EXCEEDED with
        the reason. An infeasible instance is a result, not an exception.

    Raises
    ------
    ValidationError, ShapeError
        Bad settings, or limits for another number of joints than the path has.
    JointLimitError
        The path leaves the position limits.
    """
    t_start = time.perf_counter()
    if not isinstance(limits, JointLimits):
        raise ValidationError(f"limits = {limits!r} must be a JointLimits")
    if int(path.dof) != limits.n:
        raise ShapeError(f"the path has {path.dof} joints but limits describe {limits.n}")
    grid_points = _count("grid_points", grid_points, 3)
    max_repairs = _count("max_repairs", max_repairs, 0)
    dt = check_positive("dt", dt, unit="s")
    check_rate_hz = check_positive("check_rate_hz", check_rate_hz, unit="Hz")
    rtol = check_positive("rtol", rtol, unit="(relative)", strict=False)
    s0, s1 = (float(x) for x in path.path_interval)
    grid = np.linspace(s0, s1, grid_points)
    _check_path(path, np.linspace(s0, s1, 8 * grid_points), limits)

    def result(status: TimingStatus, reason: str, **kw: Any) -> TimingResult:
        level = logging.DEBUG if status is TimingStatus.SUCCESS else logging.INFO
        logger.log(level, "time_optimal: %s: %s", status.value, reason)
        return TimingResult(status, reason, kw.pop("trajectory", None), kw.pop("sample", None),
                            kw.pop("profile", None), limits, 1.0, grid_points, dt,
                            kw.pop("toppra_duration_s", math.nan),
                            compute_time_s=time.perf_counter() - t_start, **kw)

    # Step 1: TOPP-RA, rest to rest (toppra is imported on this first call, not with
    # the module: it imports matplotlib).
    sd, code = solve_rest_to_rest(joint_limit_constraints(limits), path, grid,
                                  solver_wrapper=solver_wrapper)
    codes = return_codes()
    if code is not codes.Ok:
        status = (TimingStatus.INFEASIBLE if code is codes.FailUncontrollable
                  else TimingStatus.SOLVER_ERROR)
        return result(status, f"toppra returned {code.name}: {code.value}")
    raw = profile_from_velocities(grid, sd)
    if isinstance(raw, str):
        return result(TimingStatus.SOLVER_ERROR, raw)
    t_raw = raw.duration
    first = check_limits(path, raw, limits, rate_hz=check_rate_hz)

    # Steps 2 and 3: round to dt and slow down until the dense check passes.
    def retry(attempt: int, check: LimitCheck) -> None:
        logger.debug("dense check %d: worst ratio %.6g, slowing by %.6g", attempt,
                     check.worst_ratio, check.time_scale_needed)

    fit = fit_to_dt(path, raw, limits, dt=dt, rate_hz=check_rate_hz, rtol=rtol,
                    max_repairs=max_repairs, on_retry=retry)
    profile, check, executed = fit.profile, fit.check, fit.executed_check
    if not fit.passed:
        why = (("; ".join(fit.execution.problems) or "the output samples exceed the limits")
               if check.passes(rtol) else
               f"the dense check still exceeds the limits by a ratio {check.worst_ratio:.6g}")
        return result(TimingStatus.LIMITS_EXCEEDED, f"{why} after {max_repairs} slow-downs",
                      profile=profile, toppra_duration_s=t_raw, toppra_check=first,
                      final_check=check, executed_check=executed)
    repair, c_total = fit.repair_scale, fit.time_scale
    # Step 4: the output samples. Rest to rest: sd is exactly 0 at both ends, so qd is too.
    sample = fit.sample
    try:
        traj = sample.trajectory(limits)
    except JointLimitError as exc:  # cannot happen after the check; kept as a result
        return result(TimingStatus.LIMITS_EXCEEDED, f"output samples exceed the limits: {exc}",
                      profile=profile, toppra_duration_s=t_raw, toppra_check=first,
                      final_check=check, executed_check=executed)
    reason = (f"toppra {t_raw:.4f} s on {grid_points} grid points, dense check worst ratio "
              f"{first.worst_ratio:.6f}; slowed by {repair:.6f} (the dense and execution "
              f"checks, executed worst ratio {executed.worst_ratio:.6f}) and "
              f"{c_total / repair:.6f} (rounding to dt = {dt:g} s), smoothed over "
              f"{1e3 * (traj.duration - profile.duration):.3g} ms: {traj.duration:.4f} s")
    return result(TimingStatus.SUCCESS, reason, trajectory=traj, sample=sample,
                  profile=profile, toppra_duration_s=t_raw, repair_scale=repair,
                  time_scale=c_total, toppra_check=first, final_check=check,
                  executed_check=executed)


def uniform(path: GeometricPath, limits: JointLimits, factor: float,
            **kwargs: Any) -> TimingResult:
    """Time-optimal traversal with every velocity and acceleration limit times ``factor``.

    The *conservative* trajectory of the benchmark: one factor in (0, 1] for all
    joints (:meth:`JointLimits.scaled`). Its duration lies between ``T / sqrt(factor)``
    (acceleration-bound paths) and ``T / factor`` (velocity-bound paths), ``T`` being
    the :func:`time_optimal` duration, since slowing a trajectory by ``c`` divides its
    velocities by ``c`` and its accelerations by ``c^2``.

    Parameters
    ----------
    path : GeometricPath
    limits : JointLimits
        The robot's limits (unscaled).
    factor : float
        Scale of the velocity and acceleration limits, in (0, 1].
    **kwargs
        Passed to :func:`time_optimal`.

    Returns
    -------
    TimingResult
        With ``limits`` the scaled limits and ``limit_scale = factor``; its samples
        follow the law smoothed over ``SMOOTHING_PERIODS dt`` (the bounds above hold
        for the law, the samples last that much longer).
    """
    try:
        f = float(factor)
    except (TypeError, ValueError):
        raise ValidationError(f"factor = {factor!r} must be a number in (0, 1]") from None
    if not math.isfinite(f):
        raise ValidationError(f"factor = {f} must be a number in (0, 1]")
    return dataclasses.replace(time_optimal(path, limits.scaled(f), **kwargs), limit_scale=f)
