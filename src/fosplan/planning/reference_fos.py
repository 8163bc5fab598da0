"""Two analytic FOS models whose safe sets are known in closed form.

They implement :class:`~fosplan.planning.fos.FOSFunction` and serve as ground truth for
the planner's tests and benchmarks: :class:`AccelerationFOS` (FOS >= F* exactly when
|a_TCP| <= a_safe, the same on every edge) and :class:`LateralLoadFOS` (a per-edge bound
on the lateral specific load, gravity included, so that tilting the package matters at
rest).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, TcpMotion
from fosplan.core.checks import as_array, check_positive, readonly
from fosplan.core.constants import GRAVITY_BASE, N_EDGES, PAPER_FOS_THRESHOLD
from fosplan.errors import ShapeError, ValidationError
from fosplan.planning.fos import TcpModel, causal_window_max

__all__ = ["AccelerationFOS", "LateralLoadFOS"]


def _timed_motion(robot: TcpModel, t: ArrayLike, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray) -> tuple[np.ndarray, TcpMotion]:
    """Sample times (T,) and the TCP motion at them; their lengths must agree."""
    times = as_array("t", t, (None,), unit="s")
    motion = robot.tcp_motion(q, qd, qdd)
    if len(motion) != times.shape[0]:
        raise ShapeError(f"t has {times.shape[0]} samples but q has {len(motion)}")
    return times, motion


class AccelerationFOS:
    """Analytic FOS from the magnitude of the TCP acceleration, the same on every edge.

    ``FOS = fos_rest / (1 + (r / a_scale)^2)`` with ``r = |a_TCP|`` the classical linear
    acceleration of the TCP point (m/s^2), or its largest value over the previous
    ``history_s`` seconds. The safe set is known in closed form: for a threshold
    ``F* < fos_rest``,

        FOS >= F*  ⇔  r <= a_safe(F*) = a_scale · sqrt(fos_rest / F* - 1),

    so a planner's output can be checked against ``a_safe`` directly. With
    ``fos_rest < F*`` the package cannot be held at all (not even at rest).

    Parameters
    ----------
    robot : TcpModel
        Kinematics (``fosplan.robot.Robot``).
    a_scale : float
        Acceleration at which the FOS has halved, m/s^2 (> 0).
    fos_rest : float, default 1.5
        FOS at rest (> 0).
    history_s : float, default 0
        Window of the running maximum of ``r``, s (>= 0): with ``history_s > 0`` the
        FOS at a sample depends on the previous ``history_s`` seconds, like Model 2 of
        the paper; the safe set is unchanged (every sample is in its own window).
    """

    def __init__(self, robot: TcpModel, a_scale: float, *, fos_rest: float = 1.5,
                 history_s: float = 0.0) -> None:
        if not callable(getattr(robot, "tcp_motion", None)):
            raise ValidationError(f"robot = {robot!r} has no tcp_motion(q, qd, qdd)")
        self.robot = robot
        self.a_scale = check_positive("a_scale", a_scale, unit="m/s^2")
        self.fos_rest = check_positive("fos_rest", fos_rest, unit="(FOS)")
        self.history_s = check_positive("history_s", history_s, unit="s", strict=False)

    @classmethod
    def with_safe_limit(cls, robot: TcpModel, a_safe: float, *,
                        threshold: float = PAPER_FOS_THRESHOLD, fos_rest: float = 1.5,
                        history_s: float = 0.0) -> AccelerationFOS:
        """The model whose FOS equals ``threshold`` exactly at ``|a_TCP| = a_safe``.

        Parameters
        ----------
        a_safe : float
            m/s^2 (> 0).
        threshold : float, default 1.06
            Must be below ``fos_rest``.

        Raises
        ------
        ValidationError
            ``threshold >= fos_rest`` (no acceleration is safe).
        """
        a_safe = check_positive("a_safe", a_safe, unit="m/s^2")
        threshold = check_positive("threshold", threshold, unit="(FOS)")
        fos_rest = check_positive("fos_rest", fos_rest, unit="(FOS)")
        if threshold >= fos_rest:
            raise ValidationError(
                f"threshold = {threshold:g} must be below fos_rest = {fos_rest:g}: otherwise "
                "no acceleration is safe and a_safe has no meaning"
            )
        return cls(robot, a_safe / math.sqrt(fos_rest / threshold - 1.0), fos_rest=fos_rest,
                   history_s=history_s)

    def safe_acceleration(self, threshold: float) -> float:
        """``a_safe(threshold)``, m/s^2: the largest |a_TCP| with FOS >= threshold (0 if none)."""
        threshold = check_positive("threshold", threshold, unit="(FOS)")
        if threshold > self.fos_rest:
            return 0.0
        return self.a_scale * math.sqrt(self.fos_rest / threshold - 1.0)

    def _fos(self, r: np.ndarray) -> np.ndarray:
        return self.fos_rest / (1.0 + (r / self.a_scale) ** 2)

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        """FOS (T, 4) at samples ``t`` (s) of ``q, qd, qdd`` (T, 7); see the class doc."""
        t, motion = _timed_motion(self.robot, t, q, qd, qdd)
        r = np.linalg.norm(motion.linear_acceleration, axis=1)
        r = causal_window_max(t, r, self.history_s)
        return np.repeat(self._fos(r)[:, None], N_EDGES, axis=1)

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """``fos_rest`` on every edge (the TCP does not accelerate), shape (4,)."""
        return np.full(N_EDGES, self.fos_rest)

    def __repr__(self) -> str:
        return (f"AccelerationFOS(a_scale={self.a_scale:g} m/s^2, fos_rest={self.fos_rest:g}, "
                f"history_s={self.history_s:g} s)")


class LateralLoadFOS:
    """Analytic per-edge FOS from the lateral specific load, gravity included.

    The specific pseudo load (the load of Eq. 9 of the paper per unit package mass) in
    TCP axes is ``f = R^T (g - a_TCP)`` (m/s^2); its component toward edge ``j`` is
    ``l_j = f · v_j`` (``v_j``: edge directions in TCP axes). Then

        FOS_j = fos_rest / (1 + (max(0, l_j) / l_scale)^2),

    so ``FOS_j >= F*`` ⇔ ``l_j <= l_safe(F*) = l_scale · sqrt(fos_rest / F* - 1)``. At
    rest ``l_j = g · sin(tilt toward edge j)``: a package tilted further than
    ``asin(l_safe / g)`` cannot be held even at rest.

    Parameters
    ----------
    robot : TcpModel
    l_scale : float
        Lateral specific load at which the FOS has halved, m/s^2 (> 0).
    fos_rest : float, default 1.5
        FOS of a level package at rest.
    edge_directions : array_like, shape (4, 3), optional
        Unit vectors toward the edges in TCP axes (default ``DEFAULT_EDGE_DIRECTIONS``).
    gravity : array_like, shape (3,), default (0, 0, -9.80665)
        Gravity in the base frame, m/s^2.
    """

    history_s = 0.0

    def __init__(self, robot: TcpModel, l_scale: float, *, fos_rest: float = 1.5,
                 edge_directions: ArrayLike | None = None,
                 gravity: ArrayLike = GRAVITY_BASE) -> None:
        if not callable(getattr(robot, "tcp_motion", None)):
            raise ValidationError(f"robot = {robot!r} has no tcp_motion(q, qd, qdd)")
        self.robot = robot
        self.l_scale = check_positive("l_scale", l_scale, unit="m/s^2")
        self.fos_rest = check_positive("fos_rest", fos_rest, unit="(FOS)")
        dirs = DEFAULT_EDGE_DIRECTIONS if edge_directions is None else edge_directions
        self.edge_directions = as_array("edge_directions", dirs, (N_EDGES, 3))
        self.gravity = as_array("gravity", gravity, (3,), unit="m/s^2")

    def safe_load(self, threshold: float) -> float:
        """``l_safe(threshold)``, m/s^2 (0 when ``threshold > fos_rest``)."""
        threshold = check_positive("threshold", threshold, unit="(FOS)")
        if threshold > self.fos_rest:
            return 0.0
        return self.l_scale * math.sqrt(self.fos_rest / threshold - 1.0)

    def lateral_load(self, motion: TcpMotion) -> np.ndarray:
        """Specific lateral loads ``l_j`` (T, 4), m/s^2, of a TCP motion."""
        f_world = self.gravity[None, :] - motion.linear_acceleration
        f_tcp = np.einsum("tij,ti->tj", motion.rotation, f_world)  # R^T f
        return readonly(f_tcp @ self.edge_directions.T)

    def _fos(self, lateral: np.ndarray) -> np.ndarray:
        return self.fos_rest / (1.0 + (np.maximum(lateral, 0.0) / self.l_scale) ** 2)

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        """FOS (T, 4) at samples ``t`` (s) of ``q, qd, qdd`` (T, 7); see the class doc."""
        t, motion = _timed_motion(self.robot, t, q, qd, qdd)
        return self._fos(self.lateral_load(motion))

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS (4,) of the package held still in pose ``q`` (gravity only; the tilt is
        absolute, so ``q_reference`` is not used)."""
        q = np.asarray(q, dtype=np.float64).reshape(1, -1)
        zero = np.zeros_like(q)
        return self._fos(self.lateral_load(self.robot.tcp_motion(q, zero, zero)))[0]

    def __repr__(self) -> str:
        return f"LateralLoadFOS(l_scale={self.l_scale:g} m/s^2, fos_rest={self.fos_rest:g})"
