"""Joint paths of transport tasks: the Cartesian path followed with inverse kinematics.

:func:`joint_path` follows the :class:`~fosplan.planning.curves.CartesianPath` of a
:class:`~fosplan.planning.task.TransportTask` with inverse kinematics, every solve
seeded by the previous solution so that the arm stays on one IK branch, and fits a C2
cubic spline ``q(s)`` through the solutions: a :class:`~fosplan.planning.curves.JointPath`.
A task that cannot be followed is a typed result (:class:`JointPathResult` with a
:class:`PathStatus`), not an exception.

The task type and files live in :mod:`fosplan.planning.task`, the path types in
:mod:`fosplan.planning.curves`; both are re-exported here.
"""

from __future__ import annotations

import enum
import logging
import math
import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from fosplan.core.checks import check_positive
from fosplan.errors import ValidationError
from fosplan.planning.curves import DEFAULT_ROTATION_LENGTH_M, CartesianPath, JointPath
from fosplan.planning.outcome import Outcome
from fosplan.planning.task import (
    POSITION_BOUND_M,
    TransportTask,
    list_tasks,
    load_task,
    resolve_task,
)
from fosplan.robot import Robot

__all__ = [
    "DEFAULT_ROTATION_LENGTH_M",
    "POSITION_BOUND_M",
    "CartesianPath",
    "JointPath",
    "JointPathResult",
    "PathStatus",
    "TransportTask",
    "joint_path",
    "list_tasks",
    "load_task",
    "resolve_task",
]

logger = logging.getLogger(__name__)


class PathStatus(enum.Enum):
    """Outcome of :func:`joint_path`."""

    #: Every pose of the Cartesian path was reached on one continuous IK branch.
    SUCCESS = "success"
    #: Inverse kinematics failed at some pose (out of reach or beyond joint limits).
    IK_FAILED = "ik_failed"
    #: The IK solution jumped (a branch change) between neighbouring poses, even after
    #: subdividing the step.
    JOINT_JUMP = "joint_jump"
    #: The joint spline leaves the position limits between knots.
    JOINT_LIMIT = "joint_limit"


@dataclass(frozen=True, eq=False)
class JointPathResult(Outcome):
    """Result of :func:`joint_path`: the path or a typed reason why there is none.

    Parameters
    ----------
    status : PathStatus
        SUCCESS or the kind of failure.
    reason : str
        Human-readable explanation.
    path : JointPath or None
        The joint path (SUCCESS only).
    s_reached : float
        Largest path parameter up to which the IK walk succeeded (1 on success).
    max_knot_step_rad : float
        Largest joint change between neighbouring knots, rad (NaN without knots).
    limit_margin_rad : float
        Smallest distance of the joint spline to a position limit on a dense sample
        of ``s``, rad (negative: outside). NaN when no spline was fitted.
    tcp_error_m, tcp_error_rad : float
        Largest TCP position (m) and orientation (rad) error of the spline against the
        Cartesian path, at the midpoints between knots. NaN when no spline was fitted.
    """

    STATUS_TYPE = PathStatus

    status: PathStatus
    reason: str
    path: JointPath | None
    s_reached: float
    max_knot_step_rad: float = math.nan
    limit_margin_rad: float = math.nan
    tcp_error_m: float = math.nan
    tcp_error_rad: float = math.nan

    def __post_init__(self) -> None:
        super().__post_init__()
        if (self.status is PathStatus.SUCCESS) != (self.path is not None):
            raise ValidationError("a JointPathResult has a path exactly when it succeeded")


@dataclass(frozen=True)
class _WalkFailure:
    """Why the IK walk stopped, and at which path parameter ``s``."""

    status: PathStatus
    reason: str
    s: float


def joint_path(
    robot: Robot,
    task: TransportTask | str | os.PathLike[str],
    *,
    q_seed: ArrayLike | None = None,
    max_step_m: float = 0.01,
    max_step_deg: float = 2.0,
    max_joint_step_deg: float = 5.0,
    max_subdivisions: int = 4,
    min_intervals: int = 20,
    rotation_length_m: float = DEFAULT_ROTATION_LENGTH_M,
    rng: np.random.Generator | int | None = None,
) -> JointPathResult:
    """Follow a task's Cartesian path with inverse kinematics and fit a C2 joint spline.

    1. The start pose is solved from ``q_seed`` (with the random restarts of
       :meth:`Robot.ik`, drawn from ``rng``).
    2. The path parameter is sampled uniformly, densely enough that the TCP moves at
       most ``max_step_m`` and turns at most ``max_step_deg`` between samples; each
       pose is solved from the previous solution without restarts, so the arm stays
       on one IK branch.
    3. A solve that fails, or whose joints move more than ``max_joint_step_deg`` from
       the previous sample, is retried on a halved step, up to ``max_subdivisions``
       times; if it still fails, the result is IK_FAILED or JOINT_JUMP.
    4. A cubic spline ``q(s)`` through the solutions gives the :class:`JointPath`; it is
       checked against the position limits on a dense sample (JOINT_LIMIT) and its TCP
       error against the Cartesian path is measured at the midpoints between knots.

    Parameters
    ----------
    robot : Robot
        Kinematics and joint limits.
    task : TransportTask, str or path-like
        A task, a shipped task name or a task JSON file (see :func:`resolve_task`).
    q_seed : array_like, shape (7,), optional
        Initial guess for the start pose, rad. Default: the IK default (the pick
        posture, TCP pointing down in front of the robot).
    max_step_m : float, default 0.01
        Largest TCP displacement between neighbouring IK samples, m.
    max_step_deg : float, default 2
        Largest TCP rotation between neighbouring IK samples, deg.
    max_joint_step_deg : float, default 5
        Largest change of any joint between neighbouring samples before the step is
        subdivided (and, at the finest subdivision, declared a jump), deg.
    max_subdivisions : int, default 4
        How many times a failing step may be halved.
    min_intervals : int, default 20
        Fewest intervals between IK samples.
    rotation_length_m : float, default ``DEFAULT_ROTATION_LENGTH_M``
        Knot spreading of the :class:`CartesianPath`, m/rad.
    rng : numpy.random.Generator or int, optional
        Random restarts of the start pose (see :meth:`Robot.ik`); None uses seed 0.

    Returns
    -------
    JointPathResult
        ``status`` SUCCESS with ``path``, or a typed failure with the path parameter
        reached and the reason. An unreachable task is a result, not an exception.

    Raises
    ------
    ValidationError, FileFormatError
        Invalid settings, an unknown task name, a broken task file.
    """
    task = resolve_task(task)
    max_step_m = check_positive("max_step_m", max_step_m, unit="m")
    max_step_rad = math.radians(check_positive("max_step_deg", max_step_deg, unit="deg"))
    max_joint_step = math.radians(
        check_positive("max_joint_step_deg", max_joint_step_deg, unit="deg"))
    for name, value, low in (("max_subdivisions", max_subdivisions, 0),
                             ("min_intervals", min_intervals, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValidationError(f"{name} = {value!r} must be an integer >= {low}")
    cart = CartesianPath(task, rotation_length_m)
    s_grid = _ik_samples(cart, max_step_m, max_step_rad, min_intervals)

    p0, R0 = cart.pose(0.0)
    start = robot.ik(p0, R0, q0=None if q_seed is None else np.asarray(q_seed, float), rng=rng)
    if not start.success:
        return JointPathResult(PathStatus.IK_FAILED,
                               f"task {task.name!r}: start pose unreachable: {start.reason}",
                               None, 0.0)
    walk = _IKWalk(robot, cart, max_joint_step, max_joint_step_deg, max_subdivisions)
    knots, fail = walk.run(np.array(start.q), s_grid)
    if fail is not None:
        logger.info("joint path of %s failed: %s", task.name, fail.reason)
        return JointPathResult(fail.status, f"task {task.name!r}: {fail.reason}", None,
                               knots[-1][0])
    return _fitted(robot, task.name, cart, knots)


def _ik_samples(cart: CartesianPath, max_step_m: float, max_step_rad: float,
                min_intervals: int) -> np.ndarray:
    """Path parameters of the IK samples, uniform in ``s`` (step 2 of :func:`joint_path`).

    Parameters
    ----------
    cart : CartesianPath
        The path to follow.
    max_step_m : float
        Largest TCP displacement between neighbouring samples, m.
    max_step_rad : float
        Largest TCP rotation between neighbouring samples, rad.
    min_intervals : int
        Fewest intervals.

    Returns
    -------
    ndarray, shape (M,)
        ``s`` from 0 to 1; the interval count comes from the largest pose rate along
        ``s`` on a dense finite sample of the rates, with 5 % to spare.
    """
    dense = np.linspace(0.0, 1.0, 2001)
    v, w = cart.rates(dense)
    rate = np.maximum(np.linalg.norm(v, axis=1) / max_step_m,
                      np.linalg.norm(w, axis=1) / max_step_rad)
    n_int = max(min_intervals, math.ceil(float(rate.max()) * 1.05))
    return np.linspace(0.0, 1.0, n_int + 1)


class _IKWalk:
    """The IK walk along a Cartesian path, each failed step halved.

    Steps 2 and 3 of :func:`joint_path`.

    Parameters
    ----------
    robot : Robot
        Kinematics.
    cart : CartesianPath
        The path to follow.
    max_joint_step : float
        Largest change of any joint between neighbouring samples, rad.
    max_joint_step_deg : float
        The same as given by the caller, deg (quoted in the failure message).
    max_subdivisions : int
        How many times a failing step may be halved.
    """

    def __init__(self, robot: Robot, cart: CartesianPath, max_joint_step: float,
                 max_joint_step_deg: float, max_subdivisions: int) -> None:
        self.robot, self.cart = robot, cart
        self.max_joint_step, self.max_joint_step_deg = max_joint_step, max_joint_step_deg
        self.max_subdivisions = max_subdivisions

    def solve(self, s_b: float, q_a: np.ndarray) -> np.ndarray | _WalkFailure:
        """Joint positions (rad) at ``s_b`` solved from ``q_a`` without restarts, or why not."""
        p, R = self.cart.pose(s_b)
        sol = self.robot.ik(p, R, q0=q_a, restarts=0)
        if not sol.success:
            return _WalkFailure(PathStatus.IK_FAILED, f"IK failed at s = {s_b:.6g}: "
                                f"{sol.reason}", s_b)
        dq = np.abs(sol.q - q_a)
        if dq.max() > self.max_joint_step:
            j = int(np.argmax(dq))
            return _WalkFailure(
                PathStatus.JOINT_JUMP,
                f"joint {j + 1} jumps by {math.degrees(dq[j]):.3g} deg at s = {s_b:.6g} "
                f"(more than max_joint_step_deg = {self.max_joint_step_deg:g} deg)", s_b)
        return np.array(sol.q)

    def walk(self, s_a: float, q_a: np.ndarray, s_b: float, depth: int
             ) -> tuple[list[tuple[float, np.ndarray]], _WalkFailure | None]:
        """Knots from ``(s_a, q_a)`` to ``s_b``: one solve, or halved steps on failure.

        Halving stops at ``depth = max_subdivisions``; the knots reached so far are
        returned with the failure.
        """
        q_b = self.solve(s_b, q_a)
        if not isinstance(q_b, _WalkFailure):
            return [(s_b, q_b)], None
        if depth >= self.max_subdivisions:
            return [], q_b
        s_m = 0.5 * (s_a + s_b)
        left, fail = self.walk(s_a, q_a, s_m, depth + 1)
        if fail is not None:
            return left, fail
        right, fail = self.walk(s_m, left[-1][1], s_b, depth + 1)
        return left + right, fail

    def run(self, q_start: np.ndarray, s_grid: np.ndarray
            ) -> tuple[list[tuple[float, np.ndarray]], _WalkFailure | None]:
        """Knots ``(s, q)`` from ``(0, q_start)`` through every ``s`` of ``s_grid[1:]``.

        Returns the knots reached and the failure that stopped the walk (None when it
        reached ``s = 1``).
        """
        knots: list[tuple[float, np.ndarray]] = [(0.0, q_start)]
        for s_b in s_grid[1:]:
            pieces, fail = self.walk(knots[-1][0], knots[-1][1], float(s_b), 0)
            knots.extend(pieces)
            if fail is not None:
                return knots, fail
        return knots, None


def _fitted(robot: Robot, task_name: str, cart: CartesianPath,
            knots: list[tuple[float, np.ndarray]]) -> JointPathResult:
    """The spline through the IK knots, checked (step 4 of :func:`joint_path`).

    Position limits on a dense sample (8 per knot interval: JOINT_LIMIT when the spline
    leaves them) and the TCP error against ``cart`` at the midpoints between knots.

    Parameters
    ----------
    robot : Robot
        Kinematics and joint limits.
    task_name : str
        Name of the task (for the path and the messages).
    cart : CartesianPath
        The path the knots were solved on.
    knots : list of (float, ndarray of shape (n,))
        Path parameter and joint positions (rad) of every knot, from ``s = 0`` to 1.

    Returns
    -------
    JointPathResult
        SUCCESS or JOINT_LIMIT, with the knot step, limit margin and TCP errors.
    """
    s_k = np.array([k[0] for k in knots])
    q_k = np.array([k[1] for k in knots])
    path = JointPath(s_k, q_k, task_name, cart)
    max_knot_step = float(np.abs(np.diff(q_k, axis=0)).max())

    lim = robot.limits
    s_dense = np.linspace(0.0, 1.0, 8 * (len(s_k) - 1) + 1)
    q_dense = path(s_dense)
    margin = float(np.minimum(q_dense - lim.lower, lim.upper - q_dense).min())
    mid = 0.5 * (s_k[1:] + s_k[:-1])
    p_fk, R_fk = robot.tcp_pose(path(mid))
    p_ref, R_ref = cart.pose(mid)
    err_m = float(np.linalg.norm(p_fk - p_ref, axis=1).max())
    err_rad = float(Rotation.from_matrix(np.einsum("kji,kjl->kil", R_ref, R_fk))
                    .magnitude().max())
    if margin < 0:
        k, j = np.unravel_index(int(np.argmin(np.minimum(q_dense - lim.lower,
                                                         lim.upper - q_dense))), q_dense.shape)
        return JointPathResult(
            PathStatus.JOINT_LIMIT,
            f"task {task_name!r}: the joint spline leaves the limits of joint {j + 1} "
            f"({lim.names[j]}) at s = {s_dense[k]:.6g}: {math.degrees(q_dense[k, j]):.4g} deg "
            f"outside [{math.degrees(lim.lower[j]):.4g}, {math.degrees(lim.upper[j]):.4g}] deg",
            None, 1.0, max_knot_step, margin, err_m, err_rad)
    reason = (f"task {task_name!r}: {len(s_k)} knots, largest joint step "
              f"{math.degrees(max_knot_step):.3g} deg, limit margin {math.degrees(margin):.3g} "
              f"deg, TCP error {err_m:.2e} m / {math.degrees(err_rad):.2e} deg")
    logger.debug("joint path: %s", reason)
    return JointPathResult(PathStatus.SUCCESS, reason, path, 1.0, max_knot_step, margin,
                           err_m, err_rad)
