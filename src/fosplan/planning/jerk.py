"""Jerk-limited output: follow a planned trajectory with Ruckig under per-joint jerk limits.

The planner's time-optimal timing (TOPP-RA with constant acceleration per grid interval)
steps the joint accelerations at every grid point; a robot controller that limits jerk
would smooth those steps on its own and so run a motion the FOS was never checked on.
:func:`jerk_limit` produces the jerk-limited motion itself:

1. **Waypoints.** The trajectory's interpolant is sampled every ``waypoint_dt`` (s):
   positions, velocities and accelerations, clipped into the limits by round-off only.
2. **Segments.** Ruckig (offline, state to state; its intermediate-waypoint mode needs a
   network service and is never used) computes, for each pair of consecutive waypoints,
   the time-optimal jerk-limited motion between the two states within the velocity,
   acceleration, jerk and position limits, no shorter than the original segment
   (``minimum_duration``), so the result never runs ahead of the planned timing, whose
   speed was chosen for the FOS. Where the step in acceleration cannot be made under
   the jerk limit in the segment's time, Ruckig lengthens the segment: that is the cost
   in transport time.
3. **Samples.** Each segment is sampled at every switching time of its jerk profile
   (per joint) and at least every ``sample_dt``, so each sample interval lies inside one
   constant-jerk phase, where the quintic interpolant the controller and the virtual
   cell run reproduces the motion exactly: the peak jerk of the output (checked, exact:
   :meth:`~fosplan.core.Trajectory.peak_jerk`) is within the limits.
4. **FOS re-check.** With an FOS function, the output's FOS is predicted at every
   sample; if it falls below the threshold, the planned trajectory is slowed in time by
   ``1 + k * slow_step`` (k = 1, 2, ...) and followed again, up to ``max_slowdown``;
   beyond that the result is INFEASIBLE with the reason.

Between waypoints the joints move on Ruckig's profiles rather than on the planned path's
spline; the largest joint-space distance of an output sample from the planned path is
reported (``max_path_deviation_rad``).
"""

from __future__ import annotations

import enum
import itertools
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core import Trajectory
from fosplan.core.checks import as_array, check_positive
from fosplan.core.limits import JointLimits
from fosplan.errors import ValidationError
from fosplan.planning.fos import FOSFunction, evaluate_fos, threshold_of

__all__ = [
    "DEFAULT_MAX_SLOWDOWN",
    "DEFAULT_SAMPLE_DT_S",
    "DEFAULT_SLOW_STEP",
    "DEFAULT_WAYPOINT_DT_S",
    "JERK_WINDOW_S",
    "JerkLimitResult",
    "JerkStatus",
    "jerk_limit",
    "windowed_peak_jerk",
]

logger = logging.getLogger(__name__)

#: Spacing of the waypoints taken from the planned trajectory, s: 40 ms, ten of the
#: planner's 4-ms samples. Shorter segments follow the planned path more closely but
#: leave less time to change the acceleration within the jerk limit.
DEFAULT_WAYPOINT_DT_S: Final = 0.04
#: Longest interval between output samples, s: 4 ms, the planner's own output period.
DEFAULT_SAMPLE_DT_S: Final = 0.004
#: Step of the slow-down after a failed FOS re-check: 5 % of the duration.
DEFAULT_SLOW_STEP: Final = 0.05
#: Largest slow-down tried before giving up: 1.5 x the planned duration.
DEFAULT_MAX_SLOWDOWN: Final = 1.5
#: Most waypoints (segments + 1): 120 s at 10 ms, the trajectory files' 120 s cap.
MAX_WAYPOINTS: Final = 12_001
#: Limits are reached by round-off only: targets are clipped this far inside them.
_INSIDE: Final = 1.0 - 1e-9
#: Window of the reported peak jerk, s: 1 ms. The quintic through the samples
#: reproduces each constant-jerk phase exactly, but across a switching time merged
#: into a sample interval its instantaneous jerk overshoots for a fraction of a
#: millisecond (reported as ``peak_jerk_instant``); the change of acceleration over
#: 1 ms is what drives the motors.
JERK_WINDOW_S: Final = 1e-3
#: Switching times closer than this are merged, s: 10 us.
_MERGE_S: Final = 1e-5


class JerkStatus(enum.Enum):
    """Outcome of :func:`jerk_limit`."""

    #: A jerk-limited trajectory (meeting the threshold, with an FOS function).
    OK = "ok"
    #: None: Ruckig found no segment motion, or no slow-down met the threshold.
    INFEASIBLE = "infeasible"


@dataclass(frozen=True, eq=False)
class JerkLimitResult:
    """Result of :func:`jerk_limit`.

    Attributes
    ----------
    status : JerkStatus
    reason : str
        What was done, or why there is no trajectory (value, bound, unit).
    trajectory : Trajectory or None
        The jerk-limited trajectory (with its FOS (T, 4) when an FOS function was
        given); None when INFEASIBLE.
    input_duration_s : float
        Duration of the planned trajectory, s.
    duration_s : float
        Duration of ``trajectory``, s (NaN without one).
    slowdown : float
        Time scale applied to the planned trajectory before following it (1.0: none).
    peak_jerk_in : ndarray, shape (n,)
        Peak jerk of the planned trajectory's interpolant per joint, rad/s^3.
    peak_jerk : ndarray, shape (n,)
        Peak jerk of ``trajectory``'s interpolant per joint, rad/s^3, as the largest
        change of acceleration over :data:`JERK_WINDOW_S` (NaN without one).
    peak_jerk_instant : ndarray, shape (n,)
        Its exact instantaneous peak, rad/s^3 (NaN without one).
    jerk_limits : ndarray, shape (n,)
        The limits applied, rad/s^3.
    min_fos : float
        Smallest FOS of ``trajectory`` (NaN without an FOS function or a trajectory).
    threshold : float
        The FOS threshold (NaN without an FOS function).
    max_path_deviation_rad : float
        Largest joint-space distance (Euclidean over joints) of an output sample from
        the planned path, rad (NaN without a trajectory).
    n_segments : int
        Ruckig segments.
    compute_time_s : float
        Wall time, s.
    """

    status: JerkStatus
    reason: str
    trajectory: Trajectory | None
    input_duration_s: float
    duration_s: float
    slowdown: float
    peak_jerk_in: np.ndarray
    peak_jerk: np.ndarray
    peak_jerk_instant: np.ndarray
    jerk_limits: np.ndarray
    min_fos: float
    threshold: float
    max_path_deviation_rad: float
    n_segments: int
    compute_time_s: float

    @property
    def ok(self) -> bool:
        """True when a jerk-limited trajectory was produced."""
        return self.status is JerkStatus.OK

    @property
    def added_s(self) -> float:
        """Transport time the jerk limit costs, s (NaN without a trajectory)."""
        return self.duration_s - self.input_duration_s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (NaN becomes None)."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        ratio = self.peak_jerk / self.jerk_limits
        return {
            "status": self.status.value, "reason": self.reason,
            "input_duration_s": num(self.input_duration_s), "duration_s": num(self.duration_s),
            "added_s": num(self.added_s), "slowdown": float(self.slowdown),
            "peak_jerk_in_rad_s3": [float(x) for x in self.peak_jerk_in],
            "peak_jerk_rad_s3": [num(float(x)) for x in self.peak_jerk],
            "peak_jerk_instant_rad_s3": [num(float(x)) for x in self.peak_jerk_instant],
            "jerk_limits_rad_s3": [float(x) for x in self.jerk_limits],
            "peak_jerk_ratio": num(float(np.max(ratio))) if np.isfinite(ratio).all() else None,
            "min_fos": num(self.min_fos), "threshold": num(self.threshold),
            "max_path_deviation_rad": num(self.max_path_deviation_rad),
            "n_segments": int(self.n_segments), "compute_time_s": float(self.compute_time_s),
        }


class _SegmentFailed(Exception):
    """Ruckig found no motion for one segment (message: which and why)."""


def _stretched(traj: Trajectory, factor: float) -> Trajectory:
    """``traj`` run ``factor`` times slower: the same path, q(t / factor)."""
    if factor == 1.0:
        return traj
    return Trajectory(traj.t[0] + (traj.t - traj.t[0]) * factor, traj.q, traj.qd / factor,
                      traj.qdd / factor**2)


def _switch_times(profiles: list[Any], duration: float) -> np.ndarray:
    """Sorted times (s) in [0, duration] at which any joint's jerk changes in a segment."""
    out = [0.0, duration]
    for prof in profiles:
        t0 = 0.0
        brake = getattr(prof, "brake", None)
        if brake is not None and brake.duration > 0:
            out.extend(t0 + np.cumsum(brake.t))
            t0 += brake.duration
        out.extend(t0 + np.cumsum(prof.t))
    return np.sort(np.clip(np.asarray(out, dtype=np.float64), 0.0, duration))


#: Gauss-Legendre nodes and weights on [0, 1], 3 points: exact for quintics.
_GL_X: Final = 0.5 + 0.5 * np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
_GL_W: Final = np.array([5.0, 8.0, 5.0]) / 18.0


class _Smoothed:
    """The planned motion averaged over a sliding window of ``tau`` seconds.

    With the planned trajectory ``q`` extended at rest before its start and after its
    end, the reference is ``r(t) = (1/tau) * integral of q over [t - tau, t]`` for t in
    [t0, T + tau]: it starts and ends at rest at the same states, its velocity and
    acceleration are those of ``q`` averaged over the window (so within the same
    limits) and its jerk is ``(qdd(t) - qdd(t - tau)) / tau``, bounded by the spread
    of each joint's acceleration divided by ``tau``. The integrals are exact: the
    interpolant is a quintic on each sample interval, integrated by 3-point
    Gauss-Legendre quadrature.
    """

    def __init__(self, traj: Trajectory, tau: float) -> None:
        self.traj, self.tau = traj, tau
        t = traj.t
        h = np.diff(t)
        nodes = (t[:-1, None] + h[:, None] * _GL_X[None, :]).ravel()
        qn = traj.sample(nodes)[0].reshape(len(h), 3, -1)
        per = h[:, None] * np.einsum("g,kgn->kn", _GL_W, qn)
        self.cum = np.vstack([np.zeros((1, traj.n_joints)), np.cumsum(per, axis=0)])

    def _integral(self, x: np.ndarray) -> np.ndarray:
        """``integral of q from t0 to x`` (q extended at rest), shape (K, n)."""
        traj, t0, t1 = self.traj, self.traj.t[0], self.traj.t[-1]
        xc = np.clip(x, t0, t1)
        k = np.clip(np.searchsorted(traj.t, xc, side="right") - 1, 0, len(traj) - 2)
        part = xc - traj.t[k]
        nodes = (traj.t[k][:, None] + part[:, None] * _GL_X[None, :]).ravel()
        qn = traj.sample(nodes)[0].reshape(len(x), 3, -1)
        out = self.cum[k] + part[:, None] * np.einsum("g,kgn->kn", _GL_W, qn)
        out += np.minimum(x - t0, 0.0)[:, None] * traj.q[0]
        out += np.maximum(x - t1, 0.0)[:, None] * traj.q[-1]
        return out

    def _state(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        traj, t0, t1 = self.traj, self.traj.t[0], self.traj.t[-1]
        q, qd, qdd = traj.sample(np.clip(x, t0, t1))
        before, after = x < t0, x > t1
        q[before], q[after] = traj.q[0], traj.q[-1]
        qd[before | after] = 0.0
        qdd[before | after] = 0.0
        return q, qd, qdd

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at times ``x`` (K,)."""
        tau = self.tau
        if tau == 0.0:
            return self.traj.sample(np.clip(x, self.traj.t[0], self.traj.t[-1]))
        q1, v1, _ = self._state(x)
        q0, v0, _ = self._state(x - tau)
        r = (self._integral(x) - self._integral(x - tau)) / tau
        return r, (q1 - q0) / tau, (v1 - v0) / tau


def smoothing_window(traj: Trajectory, jerk: np.ndarray) -> float:
    """Window (s) over which averaging bounds every joint's jerk by ``jerk`` (rad/s^3).

    The averaged motion's jerk is ``(qdd(t) - qdd(t - tau)) / tau``; its magnitude is at
    most the spread ``max qdd - min qdd`` of the joint's acceleration (0 included: the
    motion is at rest outside the trajectory) over ``tau``.
    """
    lo, _, hi, _ = traj.extrema(2)
    spread = np.maximum(hi, 0.0) - np.minimum(lo, 0.0)
    return float(np.max(spread / jerk))


def windowed_peak_jerk(traj: Trajectory, window: float = JERK_WINDOW_S) -> np.ndarray:
    """Largest change of acceleration over ``window`` seconds per joint, rad/s^3.

    Evaluated on the interpolant at steps of ``window / 4``, with windows starting at
    every step; shape (n,).
    """
    step = window / 4.0
    t = np.arange(traj.t[0], traj.t[-1] - window + 1e-12, step)
    if t.size == 0:
        return np.zeros(traj.n_joints)
    a0 = traj.sample(t)[2]
    a1 = traj.sample(np.minimum(t + window, traj.t[-1]))[2]
    return np.abs(a1 - a0).max(axis=0) / window


def _sample_times(switches: np.ndarray, duration: float, sample_dt: float) -> np.ndarray:
    """Sample times of one segment: its switching times, then a grid filling the gaps.

    Switching times closer than :data:`_MERGE_S` to an earlier kept one are dropped
    (an interval that short makes the quintic through its ends ill-conditioned); grid
    points at most ``sample_dt`` apart fill every longer gap.
    """
    kept = [switches[0]]
    for x in switches[1:]:
        if x - kept[-1] > _MERGE_S:
            kept.append(x)
    if duration - kept[-1] <= _MERGE_S and len(kept) > 1:
        kept.pop()
    if kept[-1] != duration:
        kept.append(duration)
    out = [kept[0]]
    for a, b in itertools.pairwise(kept):
        k = max(1, math.ceil((b - a) / sample_dt - 1e-9))
        out.extend(np.linspace(a, b, k + 1)[1:])
    return np.asarray(out)


def _follow(traj: Trajectory, limits: JointLimits, jerk: np.ndarray, waypoint_dt: float,
            sample_dt: float) -> tuple[Trajectory, np.ndarray, np.ndarray, float]:
    """Follow the smoothed ``traj`` through waypoints with Ruckig.

    Returns the output trajectory, per segment the output sample index at which it
    starts, the waypoint times (s, on the reference's clock) and the smoothing window
    (s), for the path deviation.
    """
    from ruckig import InputParameter, Result, Ruckig, RuckigError
    from ruckig import Trajectory as RuckigTrajectory

    n = traj.n_joints
    tau = smoothing_window(traj, jerk)
    ref = _Smoothed(traj, tau)
    span = traj.duration + tau
    n_seg = max(1, math.ceil(span / waypoint_dt - 1e-9))
    if n_seg + 1 > MAX_WAYPOINTS:
        raise ValidationError(f"the trajectory lasts {span:.6g} s: {n_seg + 1} "
                              f"waypoints at {waypoint_dt:g} s exceed {MAX_WAYPOINTS}")
    tw = np.linspace(traj.t[0], traj.t[0] + span, n_seg + 1)
    qw, vw, aw = ref(tw)
    qw[0], qw[-1] = traj.q[0], traj.q[-1]
    vw[0], aw[0], vw[-1], aw[-1] = traj.qd[0], traj.qdd[0], traj.qd[-1], traj.qdd[-1]
    vmax, amax = limits.velocity * _INSIDE, limits.acceleration * _INSIDE
    vw = np.clip(vw, -vmax, vmax)
    aw = np.clip(aw, -amax, amax)
    qw = np.clip(qw, limits.lower, limits.upper)

    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = jerk.tolist()
    inp.min_position = limits.lower.tolist()
    inp.max_position = limits.upper.tolist()
    ts, qs, vs, as_ = [], [], [], []
    starts = np.empty(n_seg, dtype=np.int64)
    t_start, count = float(traj.t[0]), 0
    for i in range(n_seg):
        inp.current_position, inp.current_velocity = qw[i].tolist(), vw[i].tolist()
        inp.current_acceleration = aw[i].tolist()
        inp.target_position, inp.target_velocity = qw[i + 1].tolist(), vw[i + 1].tolist()
        inp.target_acceleration = aw[i + 1].tolist()
        inp.minimum_duration = float(tw[i + 1] - tw[i])
        seg = RuckigTrajectory(n)
        try:
            result = otg.calculate(inp, seg)
        except RuckigError as exc:
            raise _SegmentFailed(f"segment {i + 1} of {n_seg} (t = {tw[i]:.4f} s): {exc}"
                                 ) from None
        if result not in (Result.Working, Result.Finished):
            raise _SegmentFailed(f"segment {i + 1} of {n_seg} (t = {tw[i]:.4f} s): Ruckig "
                                 f"returned {result.name}")
        d = float(seg.duration)
        times = _sample_times(_switch_times(list(seg.profiles[0]), d), d, sample_dt)
        first = 0 if i == 0 else 1  # the previous segment's last sample is this one's first
        starts[i] = count
        for tau in times[first:]:
            p, v, a = seg.at_time(float(tau))
            ts.append(t_start + float(tau))
            qs.append(p)
            vs.append(v)
            as_.append(a)
        count += len(times) - first
        t_start += d
    out = Trajectory(np.asarray(ts), np.asarray(qs), np.asarray(vs), np.asarray(as_))
    return out, starts, tw, tau


def _path_deviation(planned: Trajectory, out: Trajectory, starts: np.ndarray,
                    tw: np.ndarray, tau: float) -> float:
    """Largest joint-space distance of an output sample from the planned path, rad.

    Segment ``i`` follows the reference between ``tw[i]`` and ``tw[i + 1]``, which
    averages the planned motion over the ``tau`` seconds before; its samples are
    compared with the planned path densely sampled over that span and one waypoint
    spacing either side.
    """
    t0, t1 = planned.t[0], planned.t[-1]
    bounds = np.append(starts, len(out) - 1)
    step = float(tw[1] - tw[0]) if len(tw) > 1 else 0.0
    worst = 0.0
    for i in range(len(starts)):
        lo = float(np.clip(tw[i] - tau - step, t0, t1))
        hi = float(np.clip(tw[i + 1] + step, t0, t1))
        dense = planned.sample(np.linspace(lo, hi, 201))[0]
        pts = out.q[bounds[i]:bounds[i + 1] + 1]
        d = np.linalg.norm(pts[:, None, :] - dense[None, :, :], axis=-1).min(axis=1)
        worst = max(worst, float(d.max()))
    return worst


def jerk_limit(trajectory: Trajectory, limits: JointLimits, *, jerk: ArrayLike | None = None,
               fos: FOSFunction | None = None, threshold: float | None = None,
               waypoint_dt: float = DEFAULT_WAYPOINT_DT_S,
               sample_dt: float = DEFAULT_SAMPLE_DT_S, slow_step: float = DEFAULT_SLOW_STEP,
               max_slowdown: float = DEFAULT_MAX_SLOWDOWN) -> JerkLimitResult:
    """Follow a planned trajectory under per-joint jerk limits (see the module docstring).

    Parameters
    ----------
    trajectory : Trajectory
        The planned trajectory (rest to rest, as :func:`fosplan.planning.plan` returns).
    limits : JointLimits
        Position (rad), velocity (rad/s), acceleration (rad/s^2) and, unless ``jerk`` is
        given, jerk (rad/s^3) limits.
    jerk : array_like, shape (n,), optional
        Jerk limits, rad/s^3 (> 0); default ``limits.jerk``.
    fos : FOSFunction, optional
        Re-check the FOS of the result; slow down until it meets ``threshold``.
    threshold : float, optional
        FOS threshold; default the FOS function's own (``fos.threshold``, else 1.06).
    waypoint_dt : float, default 0.04
        Waypoint spacing, s, in [0.005, 1].
    sample_dt : float, default 0.004
        Longest output sample interval, s, in (0, waypoint_dt].
    slow_step : float, default 0.05
        Slow-down step after a failed FOS re-check (fraction of the duration, > 0).
    max_slowdown : float, default 1.5
        Largest slow-down factor tried (>= 1).

    Returns
    -------
    JerkLimitResult

    Raises
    ------
    ValidationError
        No jerk limits, limits of the wrong shape or not positive, spacings out of range,
        a trajectory of another joint count.
    """
    t_begin = time.perf_counter()
    if not isinstance(trajectory, Trajectory):
        raise ValidationError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    n = trajectory.n_joints
    if limits.n != n:
        raise ValidationError(f"the trajectory has {n} joints but the limits describe {limits.n}")
    if jerk is None:
        if limits.jerk is None:
            raise ValidationError("no jerk limits: the robot states none; pass jerk "
                                  f"(rad/s^3, shape ({n},)) or configure them (cell.toml)")
        j = np.asarray(limits.jerk, dtype=np.float64)
    else:
        j = as_array("jerk", jerk, (n,), unit="rad/s^3")
        if (j <= 0).any():
            i = int(np.argmax(j <= 0))
            raise ValidationError(f"jerk[{i}] = {j[i]:g} rad/s^3 must be > 0 rad/s^3")
    waypoint_dt = check_positive("waypoint_dt", waypoint_dt, unit="s")
    if not 0.005 <= waypoint_dt <= 1.0:
        raise ValidationError.out_of_range("waypoint_dt", waypoint_dt, lower=0.005, upper=1.0,
                                           unit="s")
    sample_dt = check_positive("sample_dt", sample_dt, unit="s")
    if sample_dt > waypoint_dt:
        raise ValidationError(f"sample_dt = {sample_dt:g} s must not exceed waypoint_dt = "
                              f"{waypoint_dt:g} s")
    slow_step = check_positive("slow_step", slow_step, unit="(fraction)")
    max_slowdown = check_positive("max_slowdown", max_slowdown, unit="(factor)")
    if max_slowdown < 1.0:
        raise ValidationError(f"max_slowdown = {max_slowdown:g} must be >= 1")
    thr = math.nan
    if fos is not None:
        thr = (threshold_of(fos) if threshold is None
               else check_positive("threshold", threshold, unit="(FOS)"))

    peak_in = windowed_peak_jerk(trajectory)
    nan_n = np.full(n, np.nan)

    def result(status: JerkStatus, reason: str, traj: Trajectory | None, factor: float,
               min_fos: float = math.nan, deviation: float = math.nan,
               n_seg: int = 0) -> JerkLimitResult:
        level = logging.DEBUG if status is JerkStatus.OK else logging.INFO
        logger.log(level, "jerk limit: %s: %s", status.value, reason)
        return JerkLimitResult(
            status, reason, traj, trajectory.duration,
            math.nan if traj is None else traj.duration, factor, peak_in,
            nan_n if traj is None else windowed_peak_jerk(traj),
            nan_n if traj is None else traj.peak_jerk()[0], j, min_fos, thr, deviation, n_seg,
            time.perf_counter() - t_begin)

    k, notes = 0, []
    while True:
        factor = 1.0 + k * slow_step
        if factor > max_slowdown + 1e-12:
            return result(JerkStatus.INFEASIBLE,
                          f"the jerk-limited trajectory keeps FOS < {thr:g} up to a slow-down "
                          f"of {max_slowdown:g} x ({notes[-1]})", None, factor - slow_step)
        planned = _stretched(trajectory, factor)
        try:
            out, starts, tw, tau = _follow(planned, limits, j, waypoint_dt, sample_dt)
        except _SegmentFailed as exc:
            return result(JerkStatus.INFEASIBLE, f"no jerk-limited motion for {exc}", None,
                          factor)
        deviation = _path_deviation(planned, out, starts, tw, tau)
        n_seg = len(starts)
        added = out.duration - trajectory.duration
        if fos is None:
            return result(JerkStatus.OK, f"jerk-limited: {out.duration:.4f} s "
                          f"(+{added:.4f} s), {n_seg} segments", out, factor,
                          deviation=deviation, n_seg=n_seg)
        F = evaluate_fos(fos, out.t, out.q, out.qd, out.qdd)
        m = float(F.min())
        if m >= thr:
            note = "" if k == 0 else f" after slowing down x {factor:g}"
            return result(JerkStatus.OK, f"jerk-limited{note}: {out.duration:.4f} s "
                          f"(+{added:.4f} s), minimum FOS {m:.4g} >= {thr:g}",
                          out.with_fos(F), factor, m, deviation, n_seg)
        notes.append(f"minimum FOS {m:.4g} at x {factor:g}")
        logger.info("jerk limit: minimum FOS %.4g < %g at slow-down %g; slowing down", m,
                    thr, factor)
        k += 1
