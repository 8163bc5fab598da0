"""Time parameterization of joint paths: TOPP-RA at the robot's limits, checked densely.

:func:`time_optimal` finds the fastest rest-to-rest traversal of a
:class:`~fosplan.planning.paths.JointPath` under joint velocity and acceleration limits
with TOPP-RA (toppra 0.6.10; H. Pham and Q.-C. Pham, "A New Approach to Time-Optimal
Path Parameterization Based on Reachability Analysis", IEEE T-RO 34(3), 2018). toppra
enforces the limits at its grid points only; between them the joint velocity
``q'(s) sd`` and acceleration ``q''(s) sd^2 + q'(s) sdd`` can exceed them. The result is
therefore sampled densely (1 kHz and every output sample) and, if a limit is exceeded,
slowed down by a uniform time scaling ``t -> c t``, which divides velocities by ``c``
and accelerations by ``c^2``, until the dense check passes. :func:`uniform` times the
same path with every velocity and acceleration limit scaled by one factor.

The time law is toppra's ``ParametrizeConstAccel``: the path acceleration ``sdd`` is
constant between grid points, so ``sd^2`` is linear in ``s`` there
(:class:`PathProfile`). The FOS-constrained refinement re-times along the same ``s``
by changing the grid velocities of a profile.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core._checks import as_array, check_positive, readonly
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ShapeError, ValidationError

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
#: Rate of the dense limit check, Hz.
DEFAULT_CHECK_RATE_HZ = 1000.0
#: TOPP-RA grid points, uniform in s.
DEFAULT_GRID_POINTS = 501


class GeometricPath(Protocol):
    """What the timing needs of a path (toppra's ``AbstractGeometricPath`` interface)."""

    def __call__(self, s: ArrayLike, order: int = 0) -> np.ndarray: ...

    @property
    def dof(self) -> int: ...

    @property
    def path_interval(self) -> np.ndarray: ...


# ------------------------------------------------------------------------ profile


@dataclass(frozen=True, eq=False)
class PathProfile:
    """Rest-to-rest time law ``s(t)``: path velocities at grid points, constant ``sdd`` between.

    This is the law of toppra's ``ParametrizeConstAccel``: on grid interval ``i``
    the path acceleration is ``u_i = (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i))`` and
    the interval lasts ``2 (s_{i+1} - s_i) / (sd_i + sd_{i+1})``.

    Parameters
    ----------
    gridpoints : ndarray, shape (N,)
        Path positions, strictly increasing (N >= 2).
    sd : ndarray, shape (N,)
        Path velocities at the grid points, 1/s (>= 0; no two neighbours both 0).
    """

    gridpoints: np.ndarray
    sd: np.ndarray
    times: np.ndarray = field(init=False)
    sdd: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        s = as_array("gridpoints", self.gridpoints, (None,))
        if s.shape[0] < 2:
            raise ShapeError(f"gridpoints has {s.shape[0]} point(s), expected at least 2")
        ds = np.diff(s)
        if (ds <= 0).any():
            k = int(np.argmax(ds <= 0))
            raise ValidationError(
                f"gridpoints must increase strictly: s[{k + 1}] = {s[k + 1]:.9g} <= "
                f"s[{k}] = {s[k]:.9g}"
            )
        sd = as_array("sd", self.sd, s.shape, unit="1/s")
        if (sd < 0).any():
            k = int(np.argmax(sd < 0))
            raise ValidationError(f"sd[{k}] = {sd[k]:g} 1/s must be >= 0 1/s")
        pair = sd[1:] + sd[:-1]
        if (pair <= 0).any():
            k = int(np.argmax(pair <= 0))
            raise ValidationError(
                f"sd[{k}] and sd[{k + 1}] are both 0 1/s: the path would stop forever there"
            )
        dt = 2.0 * ds / pair
        object.__setattr__(self, "gridpoints", s)
        object.__setattr__(self, "sd", sd)
        object.__setattr__(self, "times", readonly(np.concatenate([[0.0], np.cumsum(dt)])))
        object.__setattr__(self, "sdd", readonly(0.5 * (sd[1:] ** 2 - sd[:-1] ** 2) / ds))

    @property
    def duration(self) -> float:
        """Time from the first to the last grid point, s."""
        return float(self.times[-1])

    def time_scaled(self, c: float) -> PathProfile:
        """The same path ``c`` times slower (``c > 0``): ``sd / c``, duration ``c T``."""
        c = check_positive("c", c, unit="(time scale)")
        return PathProfile(self.gridpoints, self.sd / c)

    def evaluate(self, t: ArrayLike, *, side: str = "right"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Path position, velocity and acceleration at times ``t``.

        Parameters
        ----------
        t : ndarray, shape (K,)
            Times in [0, duration], s (clipped to it).
        side : {"right", "left"}
            At a grid time, use the interval after (``"right"``) or before it
            (``"left"``); ``sdd`` jumps there.

        Returns
        -------
        s : ndarray, shape (K,)
        sd : ndarray, shape (K,)
            1/s.
        sdd : ndarray, shape (K,)
            1/s^2.
        """
        if side not in ("right", "left"):
            raise ValidationError(f"side = {side!r} must be 'right' or 'left'")
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self.duration)
        n_int = self.sdd.shape[0]
        i = np.clip(np.searchsorted(self.times, ts, side=side) - 1, 0, n_int - 1)
        tau = ts - self.times[i]
        u = self.sdd[i]
        s = self.gridpoints[i] + self.sd[i] * tau + 0.5 * u * tau**2
        sd = np.maximum(self.sd[i] + u * tau, 0.0)
        end = ts >= self.duration  # the last grid point exactly (no round-off in s, sd)
        s[end], sd[end] = self.gridpoints[-1], self.sd[-1]
        return np.minimum(s, self.gridpoints[-1]), sd, u.copy()


@dataclass(frozen=True, eq=False)
class PathSample:
    """A path traversed with a profile, sampled at given times.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times, s.
    s, sd, sdd : ndarray, shape (K,)
        Path position, velocity (1/s) and acceleration (1/s^2).
    q, qd, qdd : ndarray, shape (K, n)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2):
        ``q(s)``, ``q'(s) sd`` and ``q''(s) sd^2 + q'(s) sdd``.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def trajectory(self, limits: JointLimits | None = None) -> Trajectory:
        """The samples as a :class:`~fosplan.core.Trajectory` (checked against ``limits``)."""
        return Trajectory(self.t, self.q, self.qd, self.qdd, limits=limits)


def sample_profile(path: GeometricPath, profile: PathProfile, times: ArrayLike, *,
                   side: str = "right") -> PathSample:
    """Evaluate the joint motion of ``path`` traversed with ``profile`` at ``times``.

    Parameters
    ----------
    path : GeometricPath
        For example a :class:`~fosplan.planning.paths.JointPath`.
    profile : PathProfile
        Time law over the path's ``s``.
    times : ndarray, shape (K,)
        Times in [0, ``profile.duration``], s.
    side : {"right", "left"}
        Which interval's ``sdd`` to use at a grid time (see :meth:`PathProfile.evaluate`).

    Returns
    -------
    PathSample
    """
    t = np.clip(np.atleast_1d(np.asarray(times, dtype=np.float64)), 0.0, profile.duration)
    s, sd, sdd = profile.evaluate(t, side=side)
    dq = path(s, 1)
    return PathSample(t, s, sd, sdd, path(s, 0), dq * sd[:, None],
                      path(s, 2) * (sd**2)[:, None] + dq * sdd[:, None])


# ------------------------------------------------------------------------ dense check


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
class TimingResult:
    """Result of :func:`time_optimal` / :func:`uniform`.

    Attributes
    ----------
    status : TimingStatus
        SUCCESS or the kind of failure.
    reason : str
        Human-readable explanation (what toppra returned, what the check did).
    trajectory : Trajectory or None
        Samples every ``dt`` from 0 to ``duration_s``, at rest at both ends, checked
        against ``limits`` (SUCCESS only).
    sample : PathSample or None
        The same samples with the path parameter ``s``, ``sd`` (1/s), ``sdd``
        (1/s^2) (SUCCESS only).
    profile : PathProfile or None
        The final time law over the grid (after the slow-down); None when toppra failed.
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
    compute_time_s : float
        Wall time of the whole call, s.
    """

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
    compute_time_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.status, TimingStatus):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in TimingStatus]}"
            )
        if (self.status is TimingStatus.SUCCESS) != (self.trajectory is not None):
            raise ValidationError("a TimingResult has a trajectory exactly when it succeeded")

    @property
    def success(self) -> bool:
        """True when a trajectory was produced."""
        return self.status is TimingStatus.SUCCESS

    @property
    def duration_s(self) -> float:
        """Duration of the returned trajectory, s (NaN without one)."""
        return math.nan if self.trajectory is None else self.trajectory.duration

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable key numbers (status, durations, scales, peak ratios)."""
        out: dict[str, Any] = {
            "status": self.status.value, "reason": self.reason,
            "duration_s": self.duration_s, "toppra_duration_s": self.toppra_duration_s,
            "repair_scale": self.repair_scale, "time_scale": self.time_scale,
            "limit_scale": self.limit_scale, "grid_points": self.grid_points, "dt_s": self.dt,
        }
        for key, chk in (("toppra_check", self.toppra_check), ("final_check", self.final_check)):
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
    solver_wrapper: str = "seidel",
) -> TimingResult:
    """Fastest rest-to-rest traversal of ``path`` within joint velocity and acceleration limits.

    1. TOPP-RA (``toppra.algorithm.TOPPRA`` with ``JointVelocityConstraint`` and
       ``JointAccelerationConstraint``, interpolation discretization) on
       ``grid_points`` points uniform in ``s``, from ``sd = 0`` to ``sd = 0``
       (rest to rest), time law ``ParametrizeConstAccel``.
    2. The duration is rounded up to a whole number of ``dt`` (a uniform slow-down by
       less than ``dt / T``).
    3. Dense check (:func:`check_limits`: ``check_rate_hz``, every output sample and
       both sides of every grid time). If a ratio exceeds ``1 + rtol``, the law is
       slowed uniformly by :attr:`LimitCheck.time_scale_needed`, rounded again and
       checked again, at most ``max_repairs`` times.
    4. The motion is sampled every ``dt`` from 0 to the duration.

    Parameters
    ----------
    path : GeometricPath
        Joint path over ``s`` in ``path.path_interval`` (a
        :class:`~fosplan.planning.paths.JointPath`).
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
    solver_wrapper : str, default "seidel"
        toppra solver wrapper.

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

    import toppra.algorithm  # heavy (imports matplotlib): only when timing is asked for
    import toppra.constraint

    def result(status: TimingStatus, reason: str, **kw: Any) -> TimingResult:
        level = logging.DEBUG if status is TimingStatus.SUCCESS else logging.INFO
        logger.log(level, "time_optimal: %s: %s", status.value, reason)
        return TimingResult(status, reason, kw.pop("trajectory", None), kw.pop("sample", None),
                            kw.pop("profile", None), limits, 1.0, grid_points, dt,
                            kw.pop("toppra_duration_s", math.nan),
                            compute_time_s=time.perf_counter() - t_start, **kw)

    constraints = [
        toppra.constraint.JointVelocityConstraint(
            np.column_stack([-limits.velocity, limits.velocity])),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack([-limits.acceleration, limits.acceleration]),
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation),
    ]
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                       solver_wrapper=solver_wrapper,
                                       parametrizer="ParametrizeConstAccel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)  # rest to rest
    code = instance.problem_data.return_code
    codes = toppra.algorithm.ParameterizationReturnCode
    if code is not codes.Ok:
        status = (TimingStatus.INFEASIBLE if code is codes.FailUncontrollable
                  else TimingStatus.SOLVER_ERROR)
        return result(status, f"toppra returned {code.name}: {code.value}")
    sd = np.asarray(sd, dtype=np.float64)
    if not np.isfinite(sd).all():
        return result(TimingStatus.SOLVER_ERROR, "toppra returned non-finite path velocities")
    # toppra reaches sd = 0 at both ends up to round-off; rest to rest exactly.
    sd = np.maximum(sd, 0.0)
    sd[0] = sd[-1] = 0.0
    try:
        raw = PathProfile(grid, sd)
    except ValidationError as exc:
        return result(TimingStatus.SOLVER_ERROR, f"toppra's velocities are unusable: {exc}")
    t_raw = raw.duration
    first = check_limits(path, raw, limits, rate_hz=check_rate_hz)

    # Slow down until the dense check passes; c is the scale before rounding to dt.
    c = 1.0
    for attempt in range(max_repairs + 1):
        n_steps = max(1, math.ceil(c * t_raw / dt - 1e-9))
        c_total = n_steps * dt / t_raw
        profile = raw.time_scaled(c_total)
        times = np.arange(n_steps + 1) * dt
        times[-1] = profile.duration  # equal up to round-off; the end is then exact
        check = check_limits(path, profile, limits, rate_hz=check_rate_hz, times=times)
        if check.passes(rtol):
            break
        logger.debug("dense check %d: worst ratio %.6g, slowing by %.6g", attempt,
                     check.worst_ratio, check.time_scale_needed)
        c = c_total * check.time_scale_needed * (1.0 + 1e-9)
    else:
        return result(TimingStatus.LIMITS_EXCEEDED,
                      f"the dense check still exceeds the limits by a ratio "
                      f"{check.worst_ratio:.6g} after {max_repairs} slow-downs",
                      profile=profile, toppra_duration_s=t_raw, toppra_check=first,
                      final_check=check)
    repair = c
    sample = sample_profile(path, profile, times)
    # Rest to rest: sd is exactly 0 at both ends, so qd is too.
    try:
        traj = sample.trajectory(limits)
    except JointLimitError as exc:  # cannot happen after the check; kept as a result
        return result(TimingStatus.LIMITS_EXCEEDED, f"output samples exceed the limits: {exc}",
                      profile=profile, toppra_duration_s=t_raw, toppra_check=first,
                      final_check=check)
    reason = (f"toppra {t_raw:.4f} s on {grid_points} grid points, dense check worst ratio "
              f"{first.worst_ratio:.6f}; slowed by {repair:.6f} (check) and "
              f"{c_total / repair:.6f} (rounding to dt = {dt:g} s): "
              f"{traj.duration:.4f} s")
    return result(TimingStatus.SUCCESS, reason, trajectory=traj, sample=sample,
                  profile=profile, toppra_duration_s=t_raw, repair_scale=repair,
                  time_scale=c_total, toppra_check=first, final_check=check)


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
        With ``limits`` the scaled limits and ``limit_scale = factor``.
    """
    try:
        f = float(factor)
    except (TypeError, ValueError):
        raise ValidationError(f"factor = {factor!r} must be a number in (0, 1]") from None
    if not math.isfinite(f):
        raise ValidationError(f"factor = {f} must be a number in (0, 1]")
    return dataclasses.replace(time_optimal(path, limits.scaled(f), **kwargs), limit_scale=f)
