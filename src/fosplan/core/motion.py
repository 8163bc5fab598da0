"""Cartesian motion of the tool centre point (TCP) along a trajectory, and the one rule
that says when a package carried by it hangs in static equilibrium."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fosplan.core.checks import as_array

__all__ = ["QUASI_STATIC_HOLD_S", "QUASI_STATIC_MAX_ANGULAR_SPEED",
           "QUASI_STATIC_MAX_LINEAR_ACC", "TcpMotion", "quasi_static_frames"]

#: Largest TCP linear acceleration of a quasi-static frame, m/s^2.
QUASI_STATIC_MAX_LINEAR_ACC = 0.3
#: Largest TCP angular speed of a quasi-static frame, rad/s.
QUASI_STATIC_MAX_ANGULAR_SPEED = 0.6
#: How long the motion must have been calm before a frame counts, s.
QUASI_STATIC_HOLD_S = 0.25


@dataclass(frozen=True, eq=False)
class TcpMotion:
    """TCP pose, velocity and acceleration at ``T`` samples, all in the robot base frame.

    Parameters
    ----------
    position : ndarray, shape (T, 3)
        TCP origin, m.
    rotation : ndarray, shape (T, 3, 3)
        TCP orientation; columns are the TCP axes expressed in the base frame.
    linear_velocity : ndarray, shape (T, 3)
        Velocity of the TCP origin, m/s.
    angular_velocity : ndarray, shape (T, 3)
        rad/s.
    linear_acceleration : ndarray, shape (T, 3)
        Classical (second time derivative of position) acceleration, m/s^2.
    angular_acceleration : ndarray, shape (T, 3)
        rad/s^2.
    """

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
    angular_acceleration: np.ndarray

    def __post_init__(self) -> None:
        pos = as_array("position", self.position, (None, 3), unit="m")
        n = pos.shape[0]
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "rotation", as_array("rotation", self.rotation, (n, 3, 3)))
        for name, unit in (
            ("linear_velocity", "m/s"),
            ("angular_velocity", "rad/s"),
            ("linear_acceleration", "m/s^2"),
            ("angular_acceleration", "rad/s^2"),
        ):
            object.__setattr__(self, name, as_array(name, getattr(self, name), (n, 3), unit=unit))

    def __len__(self) -> int:
        return int(self.position.shape[0])


def quasi_static_frames(
    t: np.ndarray,
    linear_acceleration: np.ndarray,
    angular_velocity: np.ndarray,
    *,
    max_linear_acc: float = QUASI_STATIC_MAX_LINEAR_ACC,
    max_angular_speed: float = QUASI_STATIC_MAX_ANGULAR_SPEED,
    hold_s: float = QUASI_STATIC_HOLD_S,
) -> np.ndarray:
    """Frames where a carried package hangs in (near) static equilibrium.

    A frame is quasi-static when the TCP's linear acceleration stays below
    ``max_linear_acc`` and its angular speed below ``max_angular_speed`` throughout the
    preceding ``hold_s`` seconds, so that swing excited earlier has decayed. Slow,
    steady motion counts: a package carried at constant velocity or rolled slowly hangs
    as at rest. (Angular *acceleration* is not used: differentiated twice from marker
    poses it is dominated by noise.) Real MoCap runs and testbed recordings both select
    their Model 1 frames with this rule.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s, non-decreasing.
    linear_acceleration : ndarray, shape (T, 3)
        TCP linear acceleration, m/s^2.
    angular_velocity : ndarray, shape (T, 3)
        TCP angular velocity, rad/s.
    max_linear_acc, max_angular_speed, hold_s : float
        m/s^2, rad/s, s.

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    tt = as_array("t", t, (None,), unit="s")
    n = tt.shape[0]
    acc = as_array("linear_acceleration", linear_acceleration, (n, 3), unit="m/s^2")
    omega = as_array("angular_velocity", angular_velocity, (n, 3), unit="rad/s")
    if n == 0:
        return np.zeros(0, dtype=bool)
    calm = ((np.linalg.norm(acc, axis=1) < max_linear_acc)
            & (np.linalg.norm(omega, axis=1) < max_angular_speed))
    # the calm run containing frame i starts just after the last non-calm frame <= i
    idx = np.arange(n)
    last_bad = np.maximum.accumulate(np.where(calm, -1, idx))
    run_start = tt[np.minimum(last_bad + 1, n - 1)]
    return calm & (tt - run_start >= hold_s)
