"""What the FOS-constrained planner needs of a Factor-of-Safety predictor, and test models.

The planner (:mod:`fosplan.planning.planner`) never imports the concrete FOS model
(curvature → Model 1 → Model 2 → loads → Model 3 of the paper, ``fosplan.models``): it
is written against the small protocol :class:`FOSFunction`:

``fos(t, q, qd, qdd) -> ndarray (T, 4)``
    Predicted FOS at every sample and on each of the 4 package edges. The value at a
    sample may depend on the TCP motion at that sample and, through Model 2 (the
    oscillation amplitude), on the motion over the previous ``history_s`` seconds.

Two optional members refine what the planner can do with a model:

``at_rest(q[, q_reference]) -> ndarray (4,)``
    FOS of the package held still in the pose ``q``; ``q_reference``, when the method
    takes it, is the pose the package was picked up in (models that measure the tilt
    of the package from the start of the motion need it; the planner passes the path
    start). Used to tell an infeasible request ("the package cannot be held even at
    rest in the goal orientation") from one that only needs slowing down. Without it
    the planner evaluates the model on a stationary trajectory that starts in the
    path's first pose (zero joint velocity and acceleration) instead.
``history_s : float``
    How far back, s, the FOS at a sample depends on the motion (default
    :data:`DEFAULT_HISTORY_S`, the window of Model 2 in the paper). The SQP refinement
    uses it for the sparsity of its finite-difference Jacobian; the retime refinement
    spreads a slow-down over it.

Two analytic models whose safe sets are known in closed form serve as ground truth
for tests and benchmarks: :class:`AccelerationFOS` (FOS >= F* ⇔ |a_TCP| <= a_safe, the
same on every edge) and :class:`LateralLoadFOS` (per-edge bound on the lateral
specific load, gravity included, so that tilting the package matters at rest).
"""

from __future__ import annotations

import inspect
import logging
import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, TcpMotion
from fosplan.core._checks import as_array, check_positive, readonly
from fosplan.core.constants import N_EDGES, PAPER_FOS_THRESHOLD
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "DEFAULT_HISTORY_S",
    "N_EDGES",
    "AccelerationFOS",
    "FOSFunction",
    "LateralLoadFOS",
    "RestFOSFunction",
    "TcpModel",
    "evaluate_fos",
    "history_of",
    "rest_fos",
]

logger = logging.getLogger(__name__)

#: Assumed dependence window of a model that does not declare ``history_s``, s: the
#: 0.08 s of TCP motion that Model 2 (oscillation amplitude) looks back over.
DEFAULT_HISTORY_S = 0.08

#: Spacing of the poses of a stationary evaluation (:func:`rest_fos` without
#: ``at_rest``), s: far apart so that no pose sees another in its history.
_REST_SPACING_S = 1.0


@runtime_checkable
class FOSFunction(Protocol):
    """A Factor-of-Safety predictor along a joint trajectory.

    Implementations may also provide ``at_rest(q)`` (see :class:`RestFOSFunction`) and
    a float attribute ``history_s`` (s); both are optional.
    """

    def __call__(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                 qdd: np.ndarray) -> np.ndarray:
        """Predicted FOS per sample and edge.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Sample times, s, strictly increasing.
        q, qd, qdd : ndarray, shape (T, 7)
            Joint positions (rad), velocities (rad/s), accelerations (rad/s^2).

        Returns
        -------
        ndarray, shape (T, 4)
            FOS (dimensionless, 1 = failure) at every sample on each package edge.
        """
        ...


@runtime_checkable
class RestFOSFunction(FOSFunction, Protocol):
    """An :class:`FOSFunction` that also knows the FOS of the package held still."""

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS on each edge with the package held still in pose ``q``.

        Parameters
        ----------
        q : ndarray, shape (7,)
            Joint positions, rad.
        q_reference : ndarray, shape (7,), optional
            Pose the package was picked up in (the tilt reference). Implementations may
            omit this parameter.

        Returns
        -------
        ndarray, shape (4,)
        """
        ...


class TcpModel(Protocol):
    """What the analytic models need of a robot (``fosplan.robot.Robot``)."""

    def tcp_motion(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TcpMotion: ...


# ------------------------------------------------------------------ helpers


def history_of(fos: FOSFunction) -> float:
    """The dependence window ``fos.history_s`` (s), or :data:`DEFAULT_HISTORY_S`.

    Raises
    ------
    ValidationError
        ``history_s`` is present but not a finite number >= 0 s.
    """
    value = getattr(fos, "history_s", None)
    if value is None:
        return DEFAULT_HISTORY_S
    return check_positive("history_s", value, unit="s", strict=False)


def evaluate_fos(fos: FOSFunction, t: ArrayLike, q: ArrayLike, qd: ArrayLike,
                 qdd: ArrayLike) -> np.ndarray:
    """Call ``fos`` and check what it returns.

    Parameters
    ----------
    fos : FOSFunction
    t : array_like, shape (T,)
        s.
    q, qd, qdd : array_like, shape (T, n)
        rad, rad/s, rad/s^2.

    Returns
    -------
    ndarray, shape (T, 4)
        A fresh float64 array.

    Raises
    ------
    ShapeError, ValidationError
        The model returned another shape, or NaN / infinity (a broken model is an
        error, not an infeasible plan).
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.asarray(fos(t, np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64),
                         np.asarray(qdd, dtype=np.float64)), dtype=np.float64)
    if out.shape != (t.shape[0], N_EDGES):
        raise ShapeError.expected("the FOS function's result", out.shape,
                                  f"({t.shape[0]}, {N_EDGES}) (samples, edges)")
    bad = ~np.isfinite(out)
    if bad.any():
        k, j = (int(i) for i in np.argwhere(bad)[0])
        raise ValidationError(
            f"the FOS function returned {out[k, j]} at sample {k} (t = {t[k]:.6g} s), "
            f"edge {j + 1}; FOS values must be finite"
        )
    return np.array(out)


def rest_fos(fos: FOSFunction, q: ArrayLike, q_reference: ArrayLike | None = None, *,
             batch: bool = False) -> np.ndarray:
    """FOS of the package held still in each of the poses ``q``.

    Uses ``fos.at_rest`` when the model has it (passing ``q_reference`` when the
    method takes a second parameter) and ``batch`` is False; otherwise one call of
    ``fos`` on a stationary trajectory: ``q_reference`` (if given) and then the poses,
    ``_REST_SPACING_S`` apart, with zero joint velocity and acceleration, so the TCP
    does not move at any sample. ``batch=True`` is for many poses (one model call
    instead of one ``at_rest`` call per pose).

    Parameters
    ----------
    fos : FOSFunction
    q : array_like, shape (K, n)
        Poses, rad.
    q_reference : array_like, shape (n,), optional
        Pose the package was picked up in (the path start), rad.
    batch : bool, default False
        Evaluate the stationary trajectory even when the model has ``at_rest``.

    Returns
    -------
    ndarray, shape (K, 4)
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    ref = None if q_reference is None else np.asarray(q_reference, dtype=np.float64)
    at_rest = getattr(fos, "at_rest", None)
    if callable(at_rest) and not batch:
        with_ref = ref is not None and _takes_two(at_rest)
        rows = []
        for k, qk in enumerate(q):
            r = np.asarray(at_rest(qk, ref) if with_ref else at_rest(qk), dtype=np.float64)
            if r.shape != (N_EDGES,):
                raise ShapeError.expected("at_rest(q)", r.shape, f"({N_EDGES},)")
            if not np.isfinite(r).all():
                raise ValidationError(f"at_rest returned non-finite FOS {r.tolist()} for pose {k}")
            rows.append(r)
        return np.array(rows)
    poses = q if ref is None else np.vstack([ref[None, :], q])
    t = _REST_SPACING_S * np.arange(poses.shape[0], dtype=np.float64)
    zero = np.zeros_like(poses)
    out = evaluate_fos(fos, t, poses, zero, zero)
    return out if ref is None else out[1:]


def _takes_two(fn: object) -> bool:
    """True when ``fn`` accepts two positional arguments."""
    try:
        sig = inspect.signature(fn)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    try:
        sig.bind(None, None)
    except TypeError:
        return False
    return True


def _causal_window_max(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """``max x[k]`` over samples with ``t[i] - window_s <= t[k] <= t[i]``, per sample i.

    ``x`` has shape (T,) or (T, J); the maximum is taken per column.
    """
    if window_s <= 0 or t.shape[0] < 2:
        return x.copy()
    first = np.searchsorted(t, t - window_s - 1e-12, side="left")
    width = int((np.arange(t.shape[0]) - first).max()) + 1
    # Pad the front with -inf and take the maximum over the last `width` samples,
    # masking the ones older than the window (vectorised; O(T * width)).
    pad = np.concatenate([np.full((width - 1, *x.shape[1:]), -np.inf), x])
    win = np.lib.stride_tricks.sliding_window_view(pad, width, axis=0)  # (T, ..., width)
    age = np.arange(width - 1, -1, -1)  # samples back from i, per window column
    too_old = age[None, :] > (np.arange(t.shape[0]) - first)[:, None]  # (T, width)
    mask = too_old.reshape((t.shape[0], *(1,) * (x.ndim - 1), width))
    return np.where(mask, -np.inf, win).max(axis=-1)


# ------------------------------------------------------------------ analytic models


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
        t = as_array("t", t, (None,), unit="s")
        motion = self.robot.tcp_motion(q, qd, qdd)
        if len(motion) != t.shape[0]:
            raise ShapeError(f"t has {t.shape[0]} samples but q has {len(motion)}")
        r = np.linalg.norm(motion.linear_acceleration, axis=1)
        r = _causal_window_max(t, r, self.history_s)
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
    rest ``l_j = 9.81 m/s^2 · sin(tilt toward edge j)``: a package tilted further than
    ``asin(l_safe / 9.81)`` cannot be held even at rest.

    Parameters
    ----------
    robot : TcpModel
    l_scale : float
        Lateral specific load at which the FOS has halved, m/s^2 (> 0).
    fos_rest : float, default 1.5
        FOS of a level package at rest.
    edge_directions : array_like, shape (4, 3), optional
        Unit vectors toward the edges in TCP axes (default ``DEFAULT_EDGE_DIRECTIONS``).
    gravity : array_like, shape (3,), default (0, 0, -9.81)
        Gravity in the base frame, m/s^2.
    """

    history_s = 0.0

    def __init__(self, robot: TcpModel, l_scale: float, *, fos_rest: float = 1.5,
                 edge_directions: ArrayLike | None = None,
                 gravity: ArrayLike = (0.0, 0.0, -9.81)) -> None:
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
        t = as_array("t", t, (None,), unit="s")
        motion = self.robot.tcp_motion(q, qd, qdd)
        if len(motion) != t.shape[0]:
            raise ShapeError(f"t has {t.shape[0]} samples but q has {len(motion)}")
        return self._fos(self.lateral_load(motion))

    def at_rest(self, q: np.ndarray, q_reference: np.ndarray | None = None) -> np.ndarray:
        """FOS (4,) of the package held still in pose ``q`` (gravity only; the tilt is
        absolute, so ``q_reference`` is not used)."""
        q = np.asarray(q, dtype=np.float64).reshape(1, -1)
        zero = np.zeros_like(q)
        return self._fos(self.lateral_load(self.robot.tcp_motion(q, zero, zero)))[0]

    def __repr__(self) -> str:
        return f"LateralLoadFOS(l_scale={self.l_scale:g} m/s^2, fos_rest={self.fos_rest:g})"
