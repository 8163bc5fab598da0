"""Execution of a trajectory by the cell: the tool's motion at the frames, and a run's result.

A transport starts and ends at rest; the cell samples the TCP motion of a joint
trajectory at the MoCap frames and holds the last pose for the settling time
(:func:`frame_motion`), and drives the swing with the stacked motions of a batch
(:func:`stack_drive`). A run returns its :class:`~fosplan.data.Recording`, exactly what
a real cell would record, and the testbed's ground truth (:class:`RunTruth`), together
an :class:`Execution`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from fosplan.core import TcpMotion, Trajectory
from fosplan.core.constants import GRAVITY_BASE as CORE_GRAVITY_BASE
from fosplan.data.recording import Recording
from fosplan.errors import ShapeError, ValidationError
from fosplan.robot import Robot
from fosplan.testbed.pendulum import ToolDrive
from fosplan.testbed.pickup import Pickup

__all__ = [
    "GRAVITY_BASE",
    "REST_TOLERANCE_RAD_S",
    "Execution",
    "FrameMotion",
    "RunTruth",
    "frame_motion",
    "stack_drive",
]

logger = logging.getLogger(__name__)

#: Largest joint speed accepted at the first and last sample of a trajectory, rad/s:
#: a transport starts and ends at rest.
REST_TOLERANCE_RAD_S: Final = 1e-3
#: Gravity in the robot base frame (z up), m/s^2.
GRAVITY_BASE: Final = np.array(CORE_GRAVITY_BASE)


@dataclass(frozen=True, eq=False)
class RunTruth:
    """What only the testbed knows of one run (arrays at the MoCap frames, read-only).

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s (those of the recording).
    curvature : ndarray, shape (T, 4)
        Noise-free θ_j, rad (computed after the drop as if still attached).
    swing : ndarray, shape (T, 2)
        Swing angles (a, b) towards TCP x and y, rad.
    demand : ndarray, shape (T,)
        Overall demand/capacity ratio at the frames (drops are decided on these).
    wrench : ndarray, shape (T, 6)
        Noise-free force (N) and moment (N·m) of the package on the gripper, TCP axes.
    cup_peak_ratio : ndarray, shape (n_cups,)
        Largest lip-opening ratio of each cup while attached.
    friction_peak_ratio : float
        Largest group friction ratio while attached.
    peak_demand : float
        Largest overall ratio while attached.
    peak_time_s : float
        When it occurred, s.
    capacity_factors : ndarray, shape (n_cups,)
        The run's capacity factors ``(1 + ε_run)(1 + ε_i)``.
    drop_cause : str or None
        ``"cup k"`` (1-based) or ``"friction"``: which limit opened first in the dwell
        that ended in the drop; None when the package held.
    nominal_demand : ndarray, shape (T,)
        The overall demand/capacity ratio at the frames with the run's capacity factors
        set to 1 (no run-to-run or cup-to-cup vacuum variation): the noise-free demand,
        computed as if the package stayed attached.
    held_peak_demand : float
        Largest level that ``nominal_demand`` keeps for a whole dwell window (the
        largest over frames k of the smallest ratio in frames k - n_dwell .. k, the
        window the drop rule D1 uses): the demand the drop rule actually sees.
    margin : float
        ``1 / held_peak_demand``: the run's true Factor of Safety (> 1 holds with the
        nominal vacuum, < 1 drops). For evaluation only; the method layer never reads it.
    """

    t: np.ndarray
    curvature: np.ndarray
    swing: np.ndarray
    demand: np.ndarray
    wrench: np.ndarray
    cup_peak_ratio: np.ndarray
    friction_peak_ratio: float
    peak_demand: float
    peak_time_s: float
    capacity_factors: np.ndarray
    drop_cause: str | None
    nominal_demand: np.ndarray
    held_peak_demand: float
    margin: float


@dataclass(frozen=True, eq=False)
class Execution:
    """A run's recording and its ground truth."""

    recording: Recording
    truth: RunTruth
    pickup: Pickup


@dataclass(frozen=True, eq=False)
class FrameMotion:
    """TCP motion of one trajectory at the MoCap frames (K frames incl. settling).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Frame times, s.
    tcp : TcpMotion
        TCP motion in the base frame at the frames (held at the last pose, at rest,
        after the trajectory ends).
    gravity : ndarray, shape (K, 3)
        Gravity in tool axes, ``R^T g_base``, m/s^2.
    linear_acceleration : ndarray, shape (K, 3)
        TCP acceleration in tool axes, m/s^2.
    angular_velocity : ndarray, shape (K, 3)
        Tool angular velocity in tool axes, rad/s.
    angular_acceleration : ndarray, shape (K, 3)
        Tool angular acceleration in tool axes, rad/s^2.
    """

    t: np.ndarray
    tcp: TcpMotion
    gravity: np.ndarray
    linear_acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray


def frame_motion(robot: Robot, tr: Trajectory, rate_hz: float, settle_s: float,
                 i: int = 0) -> FrameMotion:
    """TCP motion of a trajectory at the MoCap frames, then held for the settling time.

    Parameters
    ----------
    robot : Robot
        Kinematics of the arm that executes ``tr``.
    tr : Trajectory
        Joint trajectory, starting and ending at rest (joint speeds at most
        :data:`REST_TOLERANCE_RAD_S`).
    rate_hz : float
        MoCap frame rate, Hz.
    settle_s : float
        Recording time after the trajectory ends, s.
    i : int, default 0
        Index of ``tr`` in its batch (named in error messages).

    Returns
    -------
    FrameMotion
        Frames ``t0 + k / rate`` up to ``t1 + settle_s``.
    """
    if tr.n_joints != robot.n_joints:
        raise ShapeError(f"trajectories[{i}] has {tr.n_joints} joints; the robot has "
                         f"{robot.n_joints}")
    for k, where in ((0, "first"), (-1, "last")):
        v = float(np.abs(tr.qd[k]).max())
        if v > REST_TOLERANCE_RAD_S:
            raise ValidationError(
                f"trajectories[{i}]: joint speed {v:.4g} rad/s at the {where} sample; a "
                f"transport must start and end at rest (<= {REST_TOLERANCE_RAD_S:g} rad/s)")
    t0, t1 = float(tr.t[0]), float(tr.t[-1])
    n_frames = math.floor((t1 - t0 + settle_s) * rate_hz + 1e-9) + 1
    t = t0 + np.arange(n_frames) / rate_hz
    n_in = int(np.searchsorted(t, t1 + 1e-12, side="right"))
    q, qd, qdd = tr.sample(np.append(t[:n_in], t1))
    tm = robot.tcp_motion(q, qd, qdd)
    hold = n_frames - n_in

    def held(a: np.ndarray, zero: bool) -> np.ndarray:
        tail = np.zeros((hold, *a.shape[1:])) if zero else np.repeat(a[-1:], hold, axis=0)
        return np.concatenate([a[:n_in], tail])

    rot = held(tm.rotation, False)
    tcp = TcpMotion(held(tm.position, False), rot, held(tm.linear_velocity, True),
                    held(tm.angular_velocity, True), held(tm.linear_acceleration, True),
                    held(tm.angular_acceleration, True))
    to_tool = lambda v: np.einsum("kji,kj->ki", rot, v)  # noqa: E731 - R^T v
    return FrameMotion(t=t, tcp=tcp, gravity=np.einsum("kji,j->ki", rot, GRAVITY_BASE),
                       linear_acceleration=to_tool(tcp.linear_acceleration),
                       angular_velocity=to_tool(tcp.angular_velocity),
                       angular_acceleration=to_tool(tcp.angular_acceleration))


def stack_drive(motions: Sequence[FrameMotion], rate_hz: float) -> ToolDrive:
    """The tool drive of a batch: B frame motions padded to the longest.

    Parameters
    ----------
    motions : sequence of FrameMotion, length B
        Motions of the B experiments, K_b frames each.
    rate_hz : float
        Their frame rate, Hz.

    Returns
    -------
    ToolDrive
        Shape (B, K, 3) with K = max K_b; each experiment's last frame holds after its
        end.
    """
    B = len(motions)
    K = max(len(m.t) for m in motions)

    def pad(get: str) -> np.ndarray:
        out = np.empty((B, K, 3))
        for b, m in enumerate(motions):
            a = getattr(m, get)
            out[b, : len(a)] = a
            out[b, len(a):] = a[-1]
        return out

    return ToolDrive(rate_hz, pad("gravity"), pad("linear_acceleration"),
                     pad("angular_velocity"), pad("angular_acceleration"))
