"""Point-to-point joint moves: quintic (minimum-jerk) profiles, used by the planner
and by experiments.

``joint_quintic`` moves every joint from ``q_start`` to ``q_goal`` along
``s(τ) = 10 τ^3 - 15 τ^4 + 6 τ^5`` (τ = t / T), which starts and ends at rest with zero
acceleration. Its peak speed is ``15/8 |Δq| / T`` and its peak acceleration
``10 / sqrt(3) |Δq| / T^2``; :func:`quintic_duration` returns the shortest T that keeps
every joint within its velocity and acceleration limits ("full speed"), and a
``slowdown`` factor k stretches it to k T (speeds / k, accelerations / k^2).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from fosplan.core import JointLimits, Trajectory
from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ShapeError, ValidationError

__all__ = ["QUINTIC_PEAK_ACCELERATION", "QUINTIC_PEAK_SPEED", "joint_quintic", "quintic_duration"]

#: Peak of ds/dτ of the quintic profile.
QUINTIC_PEAK_SPEED: Final = 15.0 / 8.0
#: Peak of |d²s/dτ²| of the quintic profile (at τ = 1/2 ± sqrt(3)/6).
QUINTIC_PEAK_ACCELERATION: Final = 10.0 / math.sqrt(3.0)


def quintic_duration(q_start: np.ndarray, q_goal: np.ndarray, limits: JointLimits, *,
                     slowdown: float = 1.0) -> float:
    """Shortest duration of a quintic move within the limits, times ``slowdown``, s.

    Parameters
    ----------
    q_start, q_goal : ndarray, shape (n,)
        Joint positions, rad.
    limits : JointLimits
        Velocity (rad/s) and acceleration (rad/s^2) limits.
    slowdown : float, default 1
        Factor >= 1 applied to the full-speed duration.
    """
    q0 = as_array("q_start", q_start, (limits.n,), unit="rad")
    q1 = as_array("q_goal", q_goal, (limits.n,), unit="rad")
    k = check_positive("slowdown", slowdown, unit="")
    if k < 1:
        raise ValidationError.out_of_range("slowdown", k, lower=1.0)
    dq = np.abs(q1 - q0)
    if not dq.any():
        raise ValidationError("q_start equals q_goal: there is no move")
    t_v = QUINTIC_PEAK_SPEED * dq / limits.velocity
    t_a = np.sqrt(QUINTIC_PEAK_ACCELERATION * dq / limits.acceleration)
    return float(max(t_v.max(), t_a.max()) * k)


def joint_quintic(q_start: np.ndarray, q_goal: np.ndarray, duration_s: float, *,
                  rate_hz: float = 250.0, t0: float = 0.0) -> Trajectory:
    """A quintic joint move sampled at ``rate_hz`` (exact between samples).

    Parameters
    ----------
    q_start, q_goal : ndarray, shape (n,)
        Joint positions, rad.
    duration_s : float
        Duration T, s.
    rate_hz : float, default 250
        Sample rate of the returned trajectory, Hz (the quintic Hermite interpolant of
        :class:`~fosplan.core.Trajectory` reproduces the profile exactly).
    t0 : float, default 0
        Start time, s.
    """
    q0 = np.asarray(q_start, dtype=np.float64)
    q1 = np.asarray(q_goal, dtype=np.float64)
    if q0.ndim != 1 or q0.shape != q1.shape:
        raise ShapeError(f"q_start {q0.shape} and q_goal {q1.shape} must be equal 1-D shapes")
    T = check_positive("duration_s", duration_s, unit="s")
    rate = check_positive("rate_hz", rate_hz, unit="Hz")
    n = max(math.ceil(T * rate), 1) + 1
    tau = np.linspace(0.0, 1.0, n)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
    dq = q1 - q0
    return Trajectory(t0 + tau * T, q0 + np.outer(s, dq), np.outer(sd, dq), np.outer(sdd, dq))
