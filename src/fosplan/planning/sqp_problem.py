"""The SQP's transcription and its quadratic program, assembled from an iterate.

Knots ``i = 0..K`` at a fixed step ``h`` carry ``q_i, qd_i, qdd_i`` (rad, rad/s,
rad/s^2) with the acceleration constant on each interval (:class:`KnotGrid` maps
them to the output samples every ``dt``; :func:`integrate_knots` re-integrates them
exactly). :class:`KnotQP` is the CVXPY problem, built once with parameters for the
bounds, the linearised FOS rows and the path tube; :class:`SQPProblem` sets those
parameters from the current iterate (coloured finite-difference Jacobian of the FOS,
trust-region box, tube), evaluates the merit and produces the checked output. The
method and the solve loop are in :mod:`fosplan.planning.sqp`.
"""

from __future__ import annotations

import logging
import math
import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp

from fosplan.core.checks import readonly
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError
from fosplan.planning.fos import FOSFunction, evaluate_fos, history_of
from fosplan.planning.limit_check import (
    DEFAULT_PHASE_STEPS,
    SMOOTHING_PERIODS,
    LimitCheck,
    check_executed,
)
from fosplan.planning.profile import GeometricPath

__all__ = [
    "KnotGrid",
    "KnotQP",
    "SQPProblem",
    "integrate_knots",
    "position_extrema",
]

logger = logging.getLogger(__name__)

#: Finite-difference steps: q (rad), and qd, qdd as fractions of their limits.
_FD_Q = 1e-5
_FD_REL = 1e-5
#: Trust-region box per unit radius: q (rad), sigma (path), qd and qdd (of the limit).
_TR_Q, _TR_SIGMA, _TR_V, _TR_A = 0.05, 0.05, 0.2, 0.5
#: The limits are tightened by this relative amount in the QP (room for the solver's
#: tolerance and the end correction).
_LIMIT_SHRINK = 1e-4
#: Row target of an inactive FOS row (beyond the horizon).
_INACTIVE = -1e3
#: Uniform slow-downs of a horizon's output until the executed motion passes.
_MAX_REPAIRS = 3


# ------------------------------------------------------------------ knot trajectories


class KnotGrid:
    """Knots, output samples and the maps between them.

    Output sample ``p`` (time ``p dt``) lies in interval ``i = min(p // k, K)`` at the
    offset ``tau = (p - i k) dt``; its state is linear in the knot ``i``.

    Parameters
    ----------
    n_knots : int
        ``K``: knot intervals of the largest horizon.
    k : int
        Output samples per knot interval.
    dt : float
        Output sample period, s (the knot step is ``h = k dt``).
    n : int
        Joints.
    """

    def __init__(self, n_knots: int, k: int, dt: float, n: int) -> None:
        self.K, self.k, self.dt, self.n = n_knots, k, dt, n
        self.h = k * dt
        self.P = n_knots * k + 1  # output samples on the largest horizon
        p = np.arange(self.P)
        self.interval = np.minimum(p // k, n_knots)
        self.tau = (p - self.interval * k) * dt

    def samples(self, X: np.ndarray, N: int) -> tuple[np.ndarray, ...]:
        """Times and q, qd, qdd at the output samples of horizon ``N`` (0..N h)."""
        P = N * self.k + 1
        i, tau = self.interval[:P], self.tau[:P, None]
        n = self.n
        q, v, a = X[i, :n], X[i, n:2 * n], X[i, 2 * n:]
        return (np.arange(P) * self.dt, q + tau * v + 0.5 * tau**2 * a, v + tau * a,
                np.array(a))

    def smoothed_samples(self, X: np.ndarray, N: int, periods: int, window_s: float
                         ) -> tuple[np.ndarray, ...]:
        """Samples every ``dt`` of horizon ``N``'s motion, slowed and smoothed, ``periods`` long.

        The knot motion (constant accelerations between knots ``h`` apart, at rest
        before the start and after knot ``N``) runs ``c = (periods dt - w) / (N h)``
        times slower (velocities divided by ``c``, accelerations by ``c^2``) and is
        averaged over a sliding window ``w = window_s``: ``q~(t) = (1/w) int_{t-w}^{t}
        q``, so ``q~' = (q(t) - q(t - w)) / w`` and ``q~'' = (q'(t) - q'(t - w)) / w``
        (the mean acceleration: it ramps over ``w`` where the knots' jumps, and never
        exceeds their extremes). The motion lasts ``c N h + w = periods dt``.

        Returns
        -------
        t : ndarray, shape (periods + 1,)
            Times, s.
        q, qd, qdd : ndarray, shape (periods + 1, n)
            rad, rad/s, rad/s^2.
        """
        n = self.n
        c = (periods * self.dt - window_s) / (N * self.h)
        hk = c * self.h
        Q, V, A = X[:N + 1, :n], X[:N + 1, n:2 * n] / c, X[:N + 1, 2 * n:] / c**2
        A = np.vstack([A[:N], np.zeros((1, n))])  # at rest from knot N on
        # int_0^{knot i} q, closed form per interval
        P = np.vstack([np.zeros((1, n)), np.cumsum(Q[:N] * hk + V[:N] * hk**2 / 2
                                                   + A[:N] * hk**3 / 6, axis=0)])
        end = N * hk

        def at(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """Integral of q from 0, q and q' at times ``tt`` (rest outside [0, N hk])."""
            tc = np.clip(tt, 0.0, end)
            i = np.minimum(np.floor(tc / hk).astype(int), N)
            d = (tc - i * hk)[:, None]
            q = Q[i] + d * V[i] + 0.5 * d**2 * A[i]
            integral = (P[i] + Q[i] * d + V[i] * d**2 / 2 + A[i] * d**3 / 6
                        + Q[0] * np.minimum(tt, 0.0)[:, None]
                        + Q[N] * np.maximum(tt - end, 0.0)[:, None])
            return integral, q, V[i] + d * A[i]

        t = np.arange(periods + 1) * self.dt
        i1, q1, v1 = at(t)
        i0, q0, v0 = at(t - window_s)
        return t, (i1 - i0) / window_s, (q1 - q0) / window_s, (v1 - v0) / window_s


def integrate_knots(X: np.ndarray, N: int, h: float, q_goal: np.ndarray) -> np.ndarray:
    """Knots 0..N re-integrated from the start with the accelerations of ``X``.

    The accelerations of intervals ``0..N-1`` are changed by the minimum-norm amount
    (per joint) that lands exactly at rest at ``q_goal``: ``qd_N = h sum(a_i) = 0`` and
    ``q_N = q_0 + h^2 sum((N - i - 1/2) a_i) = q_goal``. The change is of the order of
    the QP's equality tolerance.

    Parameters
    ----------
    X : ndarray, shape (K + 1, 3n)
        Knot states ``q, qd, qdd`` (rad, rad/s, rad/s^2); knot 0 gives the start.
    N : int
        Horizon (knot intervals), ``N <= K``.
    h : float
        Knot step, s.
    q_goal : ndarray, shape (n,)
        Goal joint positions, rad.

    Returns
    -------
    ndarray, shape (N + 1, 3n)
        The re-integrated knots, at rest at ``q_goal`` at knot ``N``.
    """
    n = q_goal.shape[0]
    q0 = X[0, :n]
    A = np.array(X[:N, 2 * n:])
    C = np.vstack([np.full(N, h), h**2 * (N - np.arange(N) - 0.5)])  # (2, N)
    e = np.vstack([-(C[0] @ A), q_goal - q0 - C[1] @ A])  # (2, n) residuals
    A += C.T @ np.linalg.solve(C @ C.T, e)
    out = np.zeros((N + 1, 3 * n))
    out[0, :n] = q0
    for i in range(N):
        out[i, 2 * n:] = A[i]
        out[i + 1, :n] = out[i, :n] + h * out[i, n:2 * n] + 0.5 * h**2 * A[i]
        out[i + 1, n:2 * n] = out[i, n:2 * n] + h * A[i]
    out[N, :n] = q_goal
    out[N, n:] = 0.0
    return out


def position_extrema(X: np.ndarray, N: int, h: float, n: int) -> np.ndarray:
    """Joint positions at the interior extrema of each interval's parabola, rad.

    Parameters
    ----------
    X : ndarray, shape (K + 1, 3n)
        Knot states ``q, qd, qdd`` (rad, rad/s, rad/s^2).
    N : int
        Horizon (knot intervals).
    h : float
        Knot step, s.
    n : int
        Joints.

    Returns
    -------
    ndarray, shape (N, n)
        Position at the velocity zero inside interval ``i`` for joint ``j``; NaN where
        the velocity does not change sign inside the interval.
    """
    q, v, a = X[:N, :n], X[:N, n:2 * n], X[:N, 2 * n:]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = -v / a
    inside = np.isfinite(tau) & (tau > 0) & (tau < h)
    ext = q + tau * v + 0.5 * tau**2 * a
    return np.where(inside, ext, np.nan)


def _samples_within(qd: np.ndarray, qdd: np.ndarray, limits: JointLimits) -> bool:
    """True when every sample's velocity and acceleration is within the limits (to the
    ``1e-6`` of :meth:`JointLimits.check`)."""
    return bool((np.abs(qd) <= limits.velocity * (1 + 1e-6)).all()
                and (np.abs(qdd) <= limits.acceleration * (1 + 1e-6)).all())


# ------------------------------------------------------------------ the QP


class KnotQP:
    """The CVXPY problem, built once; parameters updated per solve.

    Parameters
    ----------
    grid : KnotGrid
        Knots and output samples.
    n_lags : int
        Knot intervals an FOS row depends on (its own and the look-back window).
    penalty : float
        Weight of the FOS slack (per unit FOS).
    tube_rad : float
        Largest deviation of any joint from the linearised path, rad.
    acceleration : ndarray, shape (n,)
        Joint acceleration limits, rad/s^2 (scale of the objective).
    solver : {"CLARABEL", "OSQP"}
        CVXPY solver.
    """

    #: Problems constructed in this process (``SQPResult.problem_builds`` is the count
    #: during one :func:`~fosplan.planning.sqp.sqp` call).
    builds = 0

    def __init__(self, grid: KnotGrid, n_lags: int, *, penalty: float, tube_rad: float,
                 acceleration: np.ndarray, solver: str) -> None:
        import cvxpy as cp  # heavy: only when the SQP is used

        type(self).builds += 1
        self.cp = cp
        K, n = grid.K, grid.n
        R = grid.P * 4
        self.R, self.n_lags = R, n_lags
        self.solver = solver
        X = cp.Variable((K + 1, 3 * n), name="x")
        sigma = cp.Variable(K + 1, name="sigma")
        slack = cp.Variable(R, nonneg=True, name="slack")
        self.X, self.sigma, self.slack = X, sigma, slack
        self.lb = cp.Parameter((K + 1, 3 * n), name="lb")
        self.ub = cp.Parameter((K + 1, 3 * n), name="ub")
        self.slb = cp.Parameter(K + 1, name="sigma_lb")
        self.sub = cp.Parameter(K + 1, name="sigma_ub")
        self.fc = cp.Parameter(R, name="fos_const")
        self.target = cp.Parameter(R, name="fos_target")
        # Sparse Jacobian of the FOS rows (sample p, edge j) w.r.t. the knot variables
        # (row-major flattening of X): row (p, j) depends on knots interval[p] - lag,
        # lag = 0..n_lags-1. A sparse parameter keeps the DPP compilation small.
        rows_interval = np.repeat(grid.interval, 4)
        rr, cc = [], []
        for lag in range(n_lags):
            knot = rows_interval - lag
            ok = np.flatnonzero(knot >= 0)
            rr.append(np.repeat(ok, 3 * n))
            cc.append(np.repeat(knot[ok], 3 * n) * (3 * n)
                       + np.tile(np.arange(3 * n), ok.size))
        rows, cols = np.concatenate(rr), np.concatenate(cc)
        order = np.lexsort((cols, rows))
        self.g_rows, self.g_cols = rows[order], cols[order]
        self.g_lag = np.concatenate([np.full(r.size, lag) for lag, r in enumerate(rr)])[order]
        self.G = cp.Parameter((R, (K + 1) * 3 * n), name="fos_jacobian",
                              sparsity=(self.g_rows, self.g_cols))
        self.C = cp.Parameter((K + 1, n), name="tube_centre")
        self.D = cp.Parameter((K + 1, n), name="tube_tangent")
        h = grid.h
        Q, V, A = X[:, :n], X[:, n:2 * n], X[:, 2 * n:]
        cons = [
            Q[1:] == Q[:-1] + h * V[:-1] + 0.5 * h**2 * A[:-1],
            V[1:] == V[:-1] + h * A[:-1],
            X >= self.lb, X <= self.ub,
            sigma >= self.slb, sigma <= self.sub,
            sigma[1:] >= sigma[:-1],
        ]
        dev = Q - self.C - cp.multiply(self.D, cp.reshape(sigma, (K + 1, 1), order="C"))
        cons += [dev <= tube_rad, dev >= -tube_rad]
        cons.append(self.G @ cp.vec(X, order="C") + self.fc + slack >= self.target)
        scale = 1.0 / acceleration
        jerk = cp.multiply(A[1:] - A[:-1], scale[None, :])
        acc = cp.multiply(A, scale[None, :])
        self.objective_expr = (cp.sum_squares(jerk) + 0.1 * cp.sum_squares(acc)) / K
        self.problem = cp.Problem(cp.Minimize(self.objective_expr + penalty * cp.sum(slack)),
                                  cons)
        self.scale = scale
        self.penalty = penalty
        self.solves = 0

    def objective(self, X: np.ndarray) -> float:
        """The smoothness objective at knots ``X`` (the same as in the QP)."""
        n = X.shape[1] // 3
        A = X[:, 2 * n:] * self.scale[None, :]
        return float((np.sum((A[1:] - A[:-1]) ** 2) + 0.1 * np.sum(A**2)) / (X.shape[0] - 1))

    def solve(self, warm: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray] | str:
        """Solve with the current parameters; (X, sigma, slack) or why it failed.

        ``warm`` (the current iterate) is set as the variables' value; the solvers are
        warm-started by CVXPY's solver cache (``warm_start=True``) from their previous
        solve of this same problem.
        """
        cp = self.cp
        self.X.value, self.sigma.value = warm
        self.solves += 1
        if self.solver == "OSQP":
            opts: dict[str, Any] = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 20000,
                                    "polish": True}
        else:  # no presolve, so that CVXPY may update the cached solver's data in place
            opts = {"presolve_enable": False}
        try:
            with warnings.catch_warnings():
                # CVXPY reads the sparse parameter's .value itself when it stuffs the data
                warnings.filterwarnings("ignore", message="Reading from a sparse CVXPY",
                                        category=RuntimeWarning)
                self.problem.solve(solver=self.solver, warm_start=True, **opts)
        except cp.error.SolverError as exc:
            return f"QP solver failed: {exc}"
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return f"QP status {self.problem.status}"
        return (np.array(self.X.value), np.array(self.sigma.value), np.array(self.slack.value))


# ------------------------------------------------------------------ the SQP


class SQPProblem:
    """The SQP problem of one :func:`~fosplan.planning.sqp.sqp` call on a knot grid.

    Parameters
    ----------
    path : GeometricPath
        The geometric path (start, goal and the tube centre).
    limits : JointLimits
        Joint position (rad), velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        Predicted FOS (T, 4) of a joint trajectory.
    grid : KnotGrid
        Knots and output samples.
    threshold : float
        Smallest FOS allowed.
    margin : float
        The linearised FOS rows aim at ``threshold + margin``.
    tube_rad : float
        Largest deviation of any joint from the path, rad.
    penalty : float
        Weight of the FOS slack and of the violations in the merit.
    solver : {"CLARABEL", "OSQP"}
        CVXPY solver.

    Attributes
    ----------
    evaluations : int
        Calls of the FOS function so far.
    """

    def __init__(self, path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                 grid: KnotGrid, *, threshold: float, margin: float, tube_rad: float,
                 penalty: float, solver: str) -> None:
        self.path, self.limits, self.fos, self.grid = path, limits, fos, grid
        self.threshold, self.target = threshold, threshold + margin
        self.tube_rad, self.penalty = tube_rad, penalty
        n = limits.n
        self.n = n
        self.q_start = np.asarray(path(0.0, 0), dtype=np.float64)
        self.q_goal = np.asarray(path(1.0, 0), dtype=np.float64)
        self.history_s = history_of(fos)
        self.lags = math.ceil(self.history_s / grid.h - 1e-9) + 1
        shrink = 1.0 - _LIMIT_SHRINK
        mid, half = 0.5 * (limits.upper + limits.lower), 0.5 * (limits.upper - limits.lower)
        self.lim_lo = np.concatenate([mid - shrink * half, -shrink * limits.velocity,
                                      -shrink * limits.acceleration])
        self.lim_hi = np.concatenate([mid + shrink * half, shrink * limits.velocity,
                                      shrink * limits.acceleration])
        self.tr = np.concatenate([np.full(n, _TR_Q), _TR_V * limits.velocity,
                                  _TR_A * limits.acceleration])
        self.fd = np.concatenate([np.full(n, _FD_Q), _FD_REL * limits.velocity,
                                  _FD_REL * limits.acceleration])
        self.qp = KnotQP(grid, self.lags, penalty=penalty, tube_rad=tube_rad,
                      acceleration=limits.acceleration, solver=solver)
        self.evaluations = 0

    # ------------------------------------------------------------ FOS

    def fos_at(self, X: np.ndarray, N: int) -> np.ndarray:
        """FOS (P_N, 4) at the output samples of horizon ``N`` of knots ``X``."""
        self.evaluations += 1
        t, q, qd, qdd = self.grid.samples(X, N)
        return evaluate_fos(self.fos, t, q, qd, qdd)

    def linearise(self, X: np.ndarray, N: int, F: np.ndarray) -> list[np.ndarray]:
        """FD Jacobian blocks ``W[lag]`` (R, 3n) of the FOS rows w.r.t. knot ``interval - lag``.

        Coloured forward differences: knots ``i = g mod L`` (``L = lags``) are perturbed
        together in one coordinate; the FOS at a sample sees at most one of them in
        its window ``interval - L + 1 .. interval``.
        """
        g = self.grid
        L = self.lags
        P = F.shape[0]
        interval = g.interval[:P]
        W = [np.zeros((g.P, 4, 3 * self.n)) for _ in range(L)]
        knots = np.arange(N + 1)
        for colour in range(L):
            members = knots[knots % L == colour]
            lag = (interval - colour) % L  # lag of the perturbed knot seen by each sample
            for c in range(3 * self.n):
                Xp = np.array(X)
                Xp[members, c] += self.fd[c]
                D = (self.fos_at(Xp, N) - F) / self.fd[c]  # (P, 4)
                for ell in range(L):
                    sel = lag == ell
                    W[ell][:P][sel, :, c] = D[sel]
        return [w.reshape(g.P * 4, 3 * self.n) for w in W]

    # ------------------------------------------------------------ parameters

    def relinearise(self, X: np.ndarray, sigma: np.ndarray, N: int, F: np.ndarray) -> None:
        """Linearise the FOS rows at knots ``X`` (FOS ``F``) and centre the tube at ``sigma``."""
        W = self.linearise(X, N, F)
        self.set_linearisation(X, N, F, W)
        self.set_tube(sigma)

    def set_linearisation(self, X: np.ndarray, N: int, F: np.ndarray,
                          W: list[np.ndarray]) -> None:
        """Set ``F(x_k) + G (x - x_k)`` in the QP from the blocks ``W[lag]`` (R, 3n)."""
        g, qp = self.grid, self.qp
        n3 = 3 * self.n
        data = np.stack(W)[qp.g_lag, qp.g_rows, qp.g_cols % n3]
        G = sp.coo_array((data, (qp.g_rows, qp.g_cols)), shape=qp.G.shape)
        const = np.zeros(g.P * 4)
        const[: F.size] = F.ravel()
        const -= G @ X.ravel()
        qp.G.value_sparse = G
        qp.fc.value = const
        target = np.full(g.P * 4, _INACTIVE)
        target[: F.size] = self.target
        qp.target.value = target

    def set_tube(self, sigma: np.ndarray) -> None:
        """Tube rows about the path linearised at the path parameters ``sigma`` (K + 1,)."""
        s = np.clip(sigma, 0.0, 1.0)
        c, d = self.path(s, 0), self.path(s, 1)
        self.qp.C.value = c - d * s[:, None]
        self.qp.D.value = d

    def set_bounds(self, X: np.ndarray, sigma: np.ndarray, N: int, radius: float) -> None:
        """Bounds: limits, the trust-region box of ``radius`` about ``(X, sigma)``, pins.

        Start at rest at the path start; from knot ``N`` on, at rest at the goal.
        """
        n = self.n
        lb = np.clip(X - radius * self.tr, self.lim_lo, self.lim_hi)
        ub = np.clip(X + radius * self.tr, self.lim_lo, self.lim_hi)
        lb[0, :n] = ub[0, :n] = self.q_start  # start at rest (qdd_0 free)
        lb[0, n:2 * n] = ub[0, n:2 * n] = 0.0
        lb[N:, :] = ub[N:, :] = 0.0  # at rest at the goal from the horizon on
        lb[N:, :n] = ub[N:, :n] = self.q_goal
        self.qp.lb.value, self.qp.ub.value = lb, ub
        slb = np.clip(sigma - radius * _TR_SIGMA, 0.0, 1.0)
        sub = np.clip(sigma + radius * _TR_SIGMA, 0.0, 1.0)
        slb[0] = sub[0] = 0.0
        slb[N:] = sub[N:] = 1.0
        self.qp.slb.value, self.qp.sub.value = slb, sub

    # ------------------------------------------------------------ merit

    def violation(self, X: np.ndarray, sigma: np.ndarray, N: int, F: np.ndarray) -> float:
        """Penalised constraint violation: FOS below target, tube, dynamics (scaled)."""
        n, h = self.n, self.grid.h
        fos_v = float(np.maximum(self.target - F, 0.0).sum())
        dev = np.abs(X[:N + 1, :n] - self.path(np.clip(sigma[:N + 1], 0, 1), 0))
        tube_v = float(np.maximum(dev - self.tube_rad, 0.0).sum()) / self.tube_rad
        Q, V, A = X[:, :n], X[:, n:2 * n], X[:, 2 * n:]
        dyn = (np.abs(Q[1:] - Q[:-1] - h * V[:-1] - 0.5 * h**2 * A[:-1]).sum() / _FD_Q
               + np.abs(V[1:] - V[:-1] - h * A[:-1]).sum() / (h * self.limits.acceleration.min()))
        return fos_v + tube_v + 1e-3 * float(dyn)

    def merit(self, X: np.ndarray, sigma: np.ndarray, N: int, F: np.ndarray) -> float:
        """The objective plus ``penalty`` times :meth:`violation`."""
        return self.qp.objective(X) + self.penalty * self.violation(X, sigma, N, F)

    # ------------------------------------------------------------ output

    def executable_samples(self, Y: np.ndarray, N: int) -> tuple[np.ndarray, ...] | str:
        """The samples of knots ``Y`` at horizon ``N`` whose executed motion passes, or why not.

        The output samples are at the knots' own pace if the motion the robot executes
        through them (their quintic Hermite interpolant) passes the execution check
        (:func:`~fosplan.planning.limit_check.check_executed`); otherwise the motion is
        slowed by one output period at a time (the knots' acceleration jumps then fall
        elsewhere between the samples), ``DEFAULT_PHASE_STEPS`` times, and then
        uniformly by the largest slow-down the check asked for, at most
        ``_MAX_REPAIRS`` times, as :func:`~fosplan.planning.limit_check.fit_to_dt`
        does for a TOPP-RA law.

        Returns
        -------
        tuple of ndarray or str
            ``(t, q, qd, qdd)`` (s, rad, rad/s, rad/s^2) or the last check's problems.
        """
        g, lim = self.grid, self.limits
        window = SMOOTHING_PERIODS * g.dt
        base = N * g.k  # periods of the knot motion itself
        periods = base + SMOOTHING_PERIODS
        problems: tuple[str, ...] = ()
        for _ in range(_MAX_REPAIRS + 1):
            need = float(periods)
            for p in range(periods, periods + DEFAULT_PHASE_STEPS):
                t, q, qd, qdd = g.smoothed_samples(Y, N, p, window)
                report = check_executed(Trajectory(t, q, qd, qdd), lim)
                if report.executable and _samples_within(qd, qdd, lim):
                    return t, q, qd, qdd
                problems = report.problems or ("the output samples exceed the limits",)
                # the ratios aim at the limit itself; a position, which no ratio
                # measures, gets 1 %
                step = LimitCheck.from_execution(report, t.shape[0]).time_scale_needed
                if step <= 1.0:
                    step = 1.01
                # the slow-down applies to the knot motion, not to the window
                need = max(need, base * step + SMOOTHING_PERIODS)
            periods = max(periods + DEFAULT_PHASE_STEPS, math.ceil(need - 1e-9))
        return "; ".join(problems)

    def output(self, X: np.ndarray, N: int) -> tuple[Trajectory, np.ndarray] | str:
        """Re-integrated, limit-checked trajectory of horizon ``N`` and its FOS, or why not."""
        g, n, lim = self.grid, self.n, self.limits
        Y = integrate_knots(X, N, g.h, self.q_goal)
        ext = position_extrema(Y, N, g.h, n)
        bad = np.isfinite(ext) & ((ext < lim.lower) | (ext > lim.upper))
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            return (f"joint {j + 1} leaves its position limits between knots {i} and "
                    f"{i + 1}: {ext[i, j]:.6g} rad outside [{lim.lower[j]:.6g}, "
                    f"{lim.upper[j]:.6g}] rad")
        found = self.executable_samples(Y, N)
        if isinstance(found, str):
            return found
        t, q, qd, qdd = found
        self.evaluations += 1
        F = evaluate_fos(self.fos, t, q, qd, qdd)
        try:
            traj = Trajectory(t, q, qd, qdd, readonly(F), lim)
        except JointLimitError as exc:
            return f"output samples exceed the limits: {exc}"
        return traj, F
