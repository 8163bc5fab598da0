"""Simple timed joint motions used as baselines and test inputs."""

from __future__ import annotations

import numpy as np

from fosplan.core import JointLimits, Trajectory
from fosplan.core.checks import as_array
from fosplan.core.moves import joint_quintic, quintic_duration
from fosplan.errors import ValidationError

__all__ = ["min_jerk_duration", "min_jerk_move"]


def min_jerk_duration(q0: np.ndarray, q1: np.ndarray, limits: JointLimits,
                      scale: float = 1.0) -> float:
    """Shortest duration of a minimum-jerk move from ``q0`` to ``q1`` within scaled limits.

    For every joint the peak velocity is 15/8 |Δq| / T and the peak acceleration
    10√3/3 |Δq| / T²; the duration is the smallest T that keeps both within the
    velocity and acceleration limits multiplied by ``scale`` (in (0, 1]).

    Returns
    -------
    float
        Duration, s.
    """
    return quintic_duration(q0, q1, limits.scaled(scale))


def min_jerk_move(
    q0: np.ndarray,
    q1: np.ndarray,
    limits: JointLimits,
    *,
    scale: float = 1.0,
    duration: float | None = None,
    n_samples: int = 201,
) -> Trajectory:
    """A straight joint-space move with the minimum-jerk (quintic) time law, checked.

    Parameters
    ----------
    q0, q1 : ndarray, shape (n,)
        Start and goal joint positions, rad, within ``limits``.
    limits : JointLimits
        Robot limits; the move is checked against them.
    scale : float, default 1
        Velocity and acceleration limits are multiplied by this factor in (0, 1].
    duration : float, optional
        Duration, s; the shortest one allowed by the scaled limits when omitted.
        A duration shorter than that raises.
    n_samples : int, default 201
        Samples of the returned trajectory (the time law is exact at each).

    Returns
    -------
    Trajectory
        Samples at rest at both ends, carrying ``limits`` (so every sample is checked).
    """
    a = as_array("q0", q0, (limits.n,), unit="rad")
    b = as_array("q1", q1, (limits.n,), unit="rad")
    limits.check(a[None])
    limits.check(b[None])
    t_min = min_jerk_duration(a, b, limits, scale)
    duration = t_min if duration is None else float(duration)
    if not np.isfinite(duration) or duration < t_min * (1 - 1e-9):
        raise ValidationError(
            f"duration = {duration:.6g} s is shorter than the {t_min:.6g} s the joint limits "
            f"scaled by {scale:g} allow"
        )
    if int(n_samples) < 2:
        raise ValidationError(f"n_samples = {n_samples} must be >= 2")
    tr = joint_quintic(a, b, duration, rate_hz=(int(n_samples) - 1) / duration)
    return Trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits=limits)
