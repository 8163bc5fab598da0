"""Can the robot run a trajectory? The motion it executes, checked between the samples.

A joint trajectory is executed as the quintic Hermite interpolant through its samples
(:meth:`~fosplan.core.Trajectory.sample`: the virtual cell evaluates it at its MoCap
frames, :mod:`fosplan.testbed.execution`). Checking the samples alone
(:meth:`~fosplan.core.JointLimits.check`) misses what happens between them: two
samples 1 ms apart, 2 rad apart and at rest pass it, while the motion between them
needs 3750 rad/s. :func:`check_executable` checks the executed motion itself:

1. **Limits of the interpolant.** The exact extrema of the interpolant's position,
   velocity and acceleration on every sample interval
   (:meth:`~fosplan.core.Trajectory.extrema`) against the joint limits. A velocity or
   acceleration may exceed its limit by at most ``tolerance`` of it
   (:data:`EXECUTION_TOLERANCE`, 1 %: the margin of a trajectory from elsewhere whose
   samples were rounded or whose derivatives were estimated; the planner keeps its own
   output within 0.1 %, ``fosplan.planning.limit_check``); a position may leave its
   range by at most :data:`POSITION_TOLERANCE_RAD`.
2. **Derivatives that agree with the positions.** The stored velocities and
   accelerations must be those of the motion, not numbers of another one (a time
   axis stretched without its derivatives, velocities filled with zeros). On every
   sample interval ``[t_k, t_k + h]`` finite differences of the interpolant at the
   samples give the mean velocity ``(q_{k+1} - q_k) / h`` and the mean acceleration
   ``(qd_{k+1} - qd_k) / h``; they are compared with the trapezoidal means of the
   stored derivatives at the interval's ends. The allowances are the largest gaps a
   motion whose acceleration stays within ``M = (1 + tolerance) A`` can show:
   ``M h / 4`` for the velocity (the error bound of the trapezoidal rule for a
   function whose derivative is bounded by ``M``, attained by a velocity that rises at
   ``+M`` and falls at ``-M``) and ``2 M`` for the acceleration (both the mean and the
   stored values lie within ``+-M``; without a jerk limit nothing tighter holds:
   TOPP-RA's path acceleration may reverse twice inside one 4 ms interval), plus a
   round-off floor of ``1e-9`` of the limit. The interpolant reproduces the samples
   and their derivatives exactly, so a trajectory that passes the first check passes
   these too; when one fails, they say that the stored derivatives disagree with the
   positions rather than that the motion is merely too fast, and their message comes
   first.

The result is a typed report (:class:`ExecutionCheck`); :func:`require_executable`
raises its first problem as an error. Both take the robot's
:class:`~fosplan.core.JointLimits` (``Robot.limits``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Final

import numpy as np

from fosplan.core.checks import check_positive, readonly
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ShapeError, ValidationError

__all__ = [
    "EXECUTION_TOLERANCE",
    "POSITION_TOLERANCE_RAD",
    "ExecutionCheck",
    "check_executable",
    "require_executable",
]

logger = logging.getLogger(__name__)

#: Relative excess over a velocity or acceleration limit that the execution check
#: tolerates (1 % of the limit), and the widening of the consistency allowances.
EXECUTION_TOLERANCE: Final = 0.01
#: Largest excursion beyond a joint's position range, rad (0.006 deg: far above the
#: interpolant's own overshoot between 4 ms samples of a path inside the range, a few
#: microradians, far below anything a joint's end stop cares about).
POSITION_TOLERANCE_RAD: Final = 1e-4
#: Round-off floor of the consistency allowances, fraction of the limit.
_ROUND_OFF = 1e-9


@dataclass(frozen=True, eq=False)
class ExecutionCheck:
    """What :func:`check_executable` found (per joint, read-only arrays).

    Attributes
    ----------
    position_excess_rad : ndarray, shape (n,)
        Largest excursion of the interpolant beyond ``[lower, upper]``, rad (negative:
        the smallest distance to a position limit).
    velocity_ratio, acceleration_ratio : ndarray, shape (n,)
        Largest ``|qd| / velocity limit`` and ``|qdd| / acceleration limit`` of the
        interpolant (1: at the limit).
    velocity_gap_ratio : ndarray, shape (n,)
        Largest gap between the finite-difference mean velocity of a sample interval
        and the mean of its stored end velocities, over its allowance
        ``(1 + tolerance) A h / 4`` (<= 1: consistent).
    acceleration_gap_ratio : ndarray, shape (n,)
        The same for the mean acceleration, over ``2 (1 + tolerance) A``.
    tolerance : float
        Relative tolerance used (fraction of a limit).
    position_tolerance_rad : float
        Position tolerance used, rad.
    problems : tuple of str
        One message per violated quantity (the worst joint), disagreeing derivatives
        first; empty when executable.
    """

    position_excess_rad: np.ndarray
    velocity_ratio: np.ndarray
    acceleration_ratio: np.ndarray
    velocity_gap_ratio: np.ndarray
    acceleration_gap_ratio: np.ndarray
    tolerance: float
    position_tolerance_rad: float
    problems: tuple[str, ...]

    @property
    def executable(self) -> bool:
        """True when nothing exceeds its tolerance."""
        return not self.problems

    @property
    def within_limits(self) -> bool:
        """True when the interpolant meets every limit within its tolerance."""
        return bool(self.position_excess_rad.max() <= self.position_tolerance_rad
                    and self.worst_limit_ratio <= 1.0 + self.tolerance)

    @property
    def consistent(self) -> bool:
        """True when the stored derivatives agree with the positions."""
        return bool(max(self.velocity_gap_ratio.max(), self.acceleration_gap_ratio.max())
                    <= 1.0)

    @property
    def worst_limit_ratio(self) -> float:
        """Largest velocity or acceleration ratio over the joints."""
        return float(max(self.velocity_ratio.max(), self.acceleration_ratio.max()))

    def summary(self) -> dict[str, float | bool | list[str]]:
        """JSON-ready key figures: the worst value of each quantity and the problems."""
        return {"executable": self.executable,
                "position_excess_rad": float(self.position_excess_rad.max()),
                "velocity_ratio": float(self.velocity_ratio.max()),
                "acceleration_ratio": float(self.acceleration_ratio.max()),
                "velocity_gap_ratio": float(self.velocity_gap_ratio.max()),
                "acceleration_gap_ratio": float(self.acceleration_gap_ratio.max()),
                "problems": list(self.problems)}


def _where(traj: Trajectory, t: float) -> str:
    """``t = ... s (between samples k and k + 1)`` or ``(sample k)``, 0-based samples."""
    k = int(np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, len(traj) - 2))
    if np.isclose(t, traj.t[k], rtol=0.0, atol=1e-12):
        return f"t = {t:.6g} s (sample {k})"
    if np.isclose(t, traj.t[k + 1], rtol=0.0, atol=1e-12):
        return f"t = {t:.6g} s (sample {k + 1})"
    return f"t = {t:.6g} s (between samples {k} and {k + 1})"


def check_executable(trajectory: Trajectory, limits: JointLimits, *,
                     tolerance: float = EXECUTION_TOLERANCE,
                     position_tolerance_rad: float = POSITION_TOLERANCE_RAD,
                     name: str = "trajectory") -> ExecutionCheck:
    """Check the motion the robot executes for ``trajectory`` (see the module docstring).

    Parameters
    ----------
    trajectory : Trajectory
        Joint trajectory, ``n`` joints.
    limits : JointLimits
        Position (rad), velocity (rad/s) and acceleration (rad/s^2) limits of ``n``
        joints.
    tolerance : float, default ``EXECUTION_TOLERANCE``
        Relative excess over a velocity or acceleration limit tolerated (fraction of
        the limit, >= 0), and the widening of the consistency allowances.
    position_tolerance_rad : float, default ``POSITION_TOLERANCE_RAD``
        Excursion beyond a position limit tolerated, rad (>= 0).
    name : str, default "trajectory"
        What the messages call the trajectory (``"trajectories[3]"``).

    Returns
    -------
    ExecutionCheck
        The figures and, when some exceed their tolerance, one message per quantity.

    Raises
    ------
    ValidationError, ShapeError
        ``trajectory`` is not a Trajectory, has another number of joints than
        ``limits``, or a tolerance is negative.
    """
    if not isinstance(trajectory, Trajectory):
        raise ValidationError(f"{name} is a {type(trajectory).__name__}, not a Trajectory")
    if not isinstance(limits, JointLimits):
        raise ValidationError(f"limits is a {type(limits).__name__}, not a JointLimits")
    if trajectory.n_joints != limits.n:
        raise ShapeError(f"{name} has {trajectory.n_joints} joints; the limits describe "
                         f"{limits.n}")
    tol = check_positive("tolerance", tolerance, unit="(fraction of the limit)", strict=False)
    pos_tol = check_positive("position_tolerance_rad", position_tolerance_rad, unit="rad",
                             strict=False)
    tr, names = trajectory, limits.names
    problems: list[str] = []
    disagree: list[str] = []

    # 1. the interpolant against the limits
    found = tr.extrema_by_order((0, 1, 2))
    q_lo, tq_lo, q_hi, tq_hi = found[0]
    below, above = limits.lower - q_lo, q_hi - limits.upper
    excess = np.maximum(below, above)
    j = int(np.argmax(excess))
    if excess[j] > pos_tol:
        low = below[j] >= above[j]
        value, when = (q_lo[j], tq_lo[j]) if low else (q_hi[j], tq_hi[j])
        problems.append(
            f"{name}: joint {j + 1} ({names[j]}) reaches {value:.6g} rad at "
            f"{_where(tr, float(when))}, beyond its position limits "
            f"[{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] rad by {excess[j]:.3g} rad "
            f"(tolerance {pos_tol:g} rad)")
    ratios = {}
    for order, what, limit, unit in ((1, "velocity", limits.velocity, "rad/s"),
                                     (2, "acceleration", limits.acceleration, "rad/s^2")):
        lo, t_lo, hi, t_hi = found[order]
        peak = np.maximum(-lo, hi)
        ratio = peak / limit
        ratios[what] = ratio
        j = int(np.argmax(ratio))
        if ratio[j] > 1.0 + tol:
            value, when = (lo[j], t_lo[j]) if -lo[j] >= hi[j] else (hi[j], t_hi[j])
            problems.append(
                f"{name}: joint {j + 1} ({names[j]}) {what} reaches {value:.6g} {unit} at "
                f"{_where(tr, float(when))}, above its limit {limit[j]:.6g} {unit} by "
                f"{100 * (ratio[j] - 1):.3g} % (tolerance {100 * tol:g} %)")

    # 2. the stored derivatives against the finite differences of the interpolant
    h = np.diff(tr.t)[:, None]
    acc = limits.acceleration[None, :]
    gaps = {}
    for what, fd, mean, allow, unit in (
            ("velocity", np.diff(tr.q, axis=0) / h, 0.5 * (tr.qd[1:] + tr.qd[:-1]),
             (1.0 + tol) * acc * h / 4 + _ROUND_OFF * limits.velocity, "rad/s"),
            ("acceleration", np.diff(tr.qd, axis=0) / h, 0.5 * (tr.qdd[1:] + tr.qdd[:-1]),
             2.0 * (1.0 + tol) * acc + _ROUND_OFF * acc, "rad/s^2")):
        allow = np.broadcast_to(allow, fd.shape)
        gap = np.abs(fd - mean) / allow
        gaps[what] = gap.max(axis=0)
        if gap.max() > 1.0:
            k, j = (int(i) for i in np.unravel_index(int(np.argmax(gap)), gap.shape))
            stored = "qd" if what == "velocity" else "qdd"
            disagree.append(
                f"{name}: joint {j + 1} ({names[j]}) {stored} disagrees with the motion "
                f"between samples {k} and {k + 1} (t = {tr.t[k]:.6g} to {tr.t[k + 1]:.6g} "
                f"s): the mean {what} from the samples is {fd[k, j]:.6g} {unit}, the "
                f"mean of the stored {stored} {mean[k, j]:.6g} {unit}; a motion within "
                f"the acceleration limit allows {allow[k, j]:.3g} {unit} between them")
    report = ExecutionCheck(readonly(excess), readonly(ratios["velocity"]),
                            readonly(ratios["acceleration"]), readonly(gaps["velocity"]),
                            readonly(gaps["acceleration"]), tol, pos_tol,
                            tuple(disagree + problems))
    if report.problems:
        logger.debug("%s is not executable: %s", name, "; ".join(report.problems))
    return report


def require_executable(trajectory: Trajectory, limits: JointLimits, *,
                       tolerance: float = EXECUTION_TOLERANCE,
                       position_tolerance_rad: float = POSITION_TOLERANCE_RAD,
                       name: str = "trajectory") -> ExecutionCheck:
    """:func:`check_executable`, raising when the trajectory is not executable.

    Parameters
    ----------
    trajectory, limits, tolerance, position_tolerance_rad, name
        As in :func:`check_executable`.

    Returns
    -------
    ExecutionCheck
        The report of an executable trajectory.

    Raises
    ------
    ValidationError
        The stored velocities or accelerations disagree with the positions (the
        message names the joint, the samples, both values, the allowance and the
        unit; further problems are counted).
    JointLimitError
        The interpolant exceeds a limit by more than its tolerance (the message names
        the joint, the value, the time, the limit, the unit and the tolerance).
    """
    report = check_executable(trajectory, limits, tolerance=tolerance,
                              position_tolerance_rad=position_tolerance_rad, name=name)
    if report.problems:
        first = report.problems[0]
        more = len(report.problems) - 1
        message = first + (f" (and {more} more problem{'s' if more > 1 else ''})"
                           if more else "")
        raise (ValidationError if not report.consistent else JointLimitError)(message)
    return report
