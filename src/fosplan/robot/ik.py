"""Inverse kinematics of the TCP: damped least squares with adaptive damping.

The solver minimises ``|e(q)|^2`` with the pose error (base frame)

    e = [p_target - p(q);  log3(R_target R(q)^T)]      (m, rad)

by Levenberg-Marquardt steps in task space,

    dq = J^T (J J^T + lambda I)^-1 e,

with ``J`` the LOCAL_WORLD_ALIGNED TCP Jacobian, so that a 7-joint arm never needs the
inverse of the rank-deficient ``J^T J``. The damping ``lambda`` adapts to the gain ratio
(actual over predicted decrease) following Nielsen's rule (K. Madsen, H. B. Nielsen,
O. Tingleff, "Methods for Non-Linear Least Squares Problems", 2nd ed., 2004, Sec. 3.2).
Joint limits: every step is projected onto the position box, and joints at a bound whose
step points outward are frozen for that step (active set).
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fosplan.core.checks import readonly
from fosplan.errors import ShapeError, ValidationError

__all__ = ["IKResult", "IKStatus", "solve_ik"]

logger = logging.getLogger(__name__)

PoseJacobian = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

# Stop an attempt when the damping exceeds this multiple of its starting value: the step
# is then negligible and the attempt sits in a local minimum.
_DAMPING_RATIO_MAX = 1e12
# Stop when this many consecutive accepted steps each reduce the cost by less than
# _SLOW_DECREASE of itself (linear crawl into a local minimum).
_SLOW_STEPS = 8
_SLOW_DECREASE = 1e-6
# A joint closer than this to a bound counts as "at the bound", rad.
_AT_BOUND_RAD = 1e-12


class IKStatus(enum.Enum):
    """Outcome of an inverse-kinematics solve."""

    #: The pose is reached within both tolerances.
    SUCCESS = "success"
    #: The target position is farther from the shoulder than the arm can reach.
    UNREACHABLE = "unreachable"
    #: The iteration budget ran out while the best attempt was still progressing.
    MAX_ITERATIONS = "max_iterations"
    #: Every attempt stopped in a local minimum with a residual error; the pose is most
    #: likely outside the workspace reachable within the joint limits.
    STALLED = "stalled"


@dataclass(frozen=True, eq=False)
class IKResult:
    """Result of :meth:`fosplan.robot.Robot.ik`.

    Parameters
    ----------
    status : IKStatus
        SUCCESS or the kind of failure.
    q : ndarray, shape (n,)
        Best joint positions found, rad, inside the position limits (read-only).
    position_error_m : float
        ``|p_target - p(q)|``, m.
    rotation_error_rad : float
        Angle of ``R_target R(q)^T``, rad.
    iterations : int
        Trial steps over all attempts.
    attempts : int
        Number of starts tried (1 + random restarts used; 0 if rejected up front).
    reason : str
        Human-readable explanation of the status.
    """

    status: IKStatus
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    attempts: int
    reason: str

    def __post_init__(self) -> None:
        if not isinstance(self.status, IKStatus):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in IKStatus]}"
            )
        q = np.asarray(self.q, dtype=np.float64)
        if q.ndim != 1:
            raise ShapeError.expected("q", q.shape, "(n,)")
        object.__setattr__(self, "q", readonly(q))
        for name in ("position_error_m", "rotation_error_rad"):
            value = float(getattr(self, name))
            if not value >= 0:
                raise ValidationError(f"{name} = {value:g} must be >= 0")
            object.__setattr__(self, name, value)
        for name in ("iterations", "attempts"):
            value = int(getattr(self, name))
            if value < 0:
                raise ValidationError(f"{name} = {value} must be >= 0")
            object.__setattr__(self, name, value)

    @property
    def success(self) -> bool:
        """True when the pose was reached within both tolerances."""
        return self.status is IKStatus.SUCCESS


@dataclass(frozen=True)
class _Attempt:
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    cost: float
    iterations: int
    outcome: str  # "converged", "max_iter" or "stalled"


def _pose_error(
    p: np.ndarray, R: np.ndarray, p_target: np.ndarray, r_target: np.ndarray
) -> np.ndarray:
    """Pose error ``[p_target - p; log3(R_target R^T)]``, shape (6,), m and rad."""
    e = np.empty(6)
    e[:3] = p_target - p
    e[3:] = pin.log3(r_target @ R.T)
    return e


def _levenberg_marquardt(
    pose_jacobian: PoseJacobian,
    p_target: np.ndarray,
    r_target: np.ndarray,
    q_init: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iter: int,
    tol_pos: float,
    tol_rot: float,
) -> _Attempt:
    """One projected Levenberg-Marquardt descent from ``q_init``."""
    n = q_init.shape[0]
    eye6 = np.eye(6)
    q = np.clip(q_init, lower, upper)
    p, R, J = pose_jacobian(q)
    e = _pose_error(p, R, p_target, r_target)
    cost = float(e @ e)
    # Initial damping: 1e-3 of the mean diagonal of J J^T (Madsen et al. use the maximum).
    lam = 1e-3 * max(float(np.einsum("ij,ij->", J, J)) / 6.0, 1e-12)
    lam_max = lam * _DAMPING_RATIO_MAX
    nu = 2.0
    slow = 0
    outcome = "max_iter"
    it = 0
    while True:
        ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if ep <= tol_pos and er <= tol_rot:
            outcome = "converged"
            break
        if it >= max_iter:
            break
        it += 1
        # Task-space damped least squares, freezing joints pushed against a bound.
        at_lower = q <= lower + _AT_BOUND_RAD
        at_upper = q >= upper - _AT_BOUND_RAD
        frozen = np.zeros(n, dtype=bool)
        Jf = J
        for _ in range(n):
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam * eye6, e)
            blocked = ((at_lower & (dq < 0)) | (at_upper & (dq > 0))) & ~frozen
            if not blocked.any():
                break
            frozen |= blocked
            Jf = J * ~frozen
        q_new = np.clip(q + dq, lower, upper)
        h = q_new - q
        r = e - J @ h
        predicted = cost - float(r @ r)
        p_new, R_new, J_new = pose_jacobian(q_new)
        e_new = _pose_error(p_new, R_new, p_target, r_target)
        cost_new = float(e_new @ e_new)
        actual = cost - cost_new
        if predicted > 0 and actual > 0:
            rho = actual / predicted
            slow = slow + 1 if actual < _SLOW_DECREASE * cost else 0
            q, J, e, cost = q_new, J_new, e_new, cost_new
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)  # Nielsen's update
            nu = 2.0
            if slow >= _SLOW_STEPS:
                outcome = "stalled"
                break
        else:
            lam *= nu
            nu *= 2.0
            if lam > lam_max:
                outcome = "stalled"
                break
    ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    return _Attempt(q, ep, er, cost, it, outcome)


def solve_ik(
    pose_jacobian: PoseJacobian,
    p_target: np.ndarray,
    r_target: np.ndarray,
    *,
    lower: np.ndarray,
    upper: np.ndarray,
    q_start: np.ndarray,
    rng: np.random.Generator,
    max_iter: int,
    tol_pos: float,
    tol_rot: float,
    restarts: int,
    distance_m: float,
    reach_m: float,
) -> IKResult:
    """Solve for joint positions reaching a TCP pose (validated inputs).

    Parameters
    ----------
    pose_jacobian : callable
        ``q (n,) -> (position (3,) m, rotation (3, 3), J (6, n))`` of the TCP.
    p_target : ndarray, shape (3,)
        Target position, m.
    r_target : ndarray, shape (3, 3)
        Target rotation (exactly orthonormal).
    lower, upper : ndarray, shape (n,)
        Position limits, rad.
    q_start : ndarray, shape (n,)
        First initial guess, rad, inside the limits.
    rng : numpy.random.Generator
        Draws the restart configurations, uniform inside the limits.
    max_iter : int
        Iteration budget per attempt.
    tol_pos, tol_rot : float
        Tolerances, m and rad.
    restarts : int
        Random restarts after the first attempt.
    distance_m, reach_m : float
        Distance of the target from the shoulder and the arm's reach, m: a target
        beyond the reach is reported UNREACHABLE without iterating.

    Returns
    -------
    IKResult
    """
    if distance_m > reach_m + tol_pos:
        p, R, _ = pose_jacobian(q_start)
        e = _pose_error(p, R, p_target, r_target)
        return IKResult(
            status=IKStatus.UNREACHABLE,
            q=q_start,
            position_error_m=float(np.linalg.norm(e[:3])),
            rotation_error_rad=float(np.linalg.norm(e[3:])),
            iterations=0,
            attempts=0,
            reason=(
                f"target position is {distance_m:.6g} m from the shoulder (joint 2 axis), "
                f"beyond the reach of {reach_m:.6g} m"
            ),
        )
    best = _levenberg_marquardt(
        pose_jacobian, p_target, r_target, q_start, lower, upper, max_iter, tol_pos, tol_rot
    )
    iterations = best.iterations
    attempts = 1
    while best.outcome != "converged" and attempts <= restarts:
        q_init = rng.uniform(lower, upper)
        attempt = _levenberg_marquardt(
            pose_jacobian, p_target, r_target, q_init, lower, upper, max_iter, tol_pos, tol_rot
        )
        iterations += attempt.iterations
        attempts += 1
        logger.debug(
            "ik attempt %d: %s after %d iterations, errors %.3g m, %.3g rad",
            attempts,
            attempt.outcome,
            attempt.iterations,
            attempt.position_error_m,
            attempt.rotation_error_rad,
        )
        if attempt.cost < best.cost or attempt.outcome == "converged":
            best = attempt
    errors = (
        f"position error {best.position_error_m:.3g} m (tolerance {tol_pos:g} m), "
        f"rotation error {best.rotation_error_rad:.3g} rad (tolerance {tol_rot:g} rad)"
    )
    if best.outcome == "converged":
        status = IKStatus.SUCCESS
        reason = f"converged in attempt {attempts} of {restarts + 1}: {errors}"
    elif best.outcome == "max_iter":
        status = IKStatus.MAX_ITERATIONS
        reason = (
            f"no attempt of {attempts} converged within max_iter = {max_iter} iterations; "
            f"best {errors}"
        )
    else:
        status = IKStatus.STALLED
        reason = (
            f"all {attempts} attempts stopped in local minima; best {errors}; the pose is "
            "probably outside the workspace reachable within the joint limits"
        )
    return IKResult(
        status=status,
        q=best.q,
        position_error_m=best.position_error_m,
        rotation_error_rad=best.rotation_error_rad,
        iterations=iterations,
        attempts=attempts,
        reason=reason,
    )
