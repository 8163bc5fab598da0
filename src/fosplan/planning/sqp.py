"""FOS-constrained trajectory optimisation by sequential quadratic programming (GOMP-style).

Section V of the paper refines an FOS-violating trajectory "with a direct MPC-based
approach as discussed in [3]" (GOMP-ST, Avigal, Ichnowski et al.), the nonlinear FOS
constraint "linearised by a gradient-based method" and each step solved as a QP with
CVXPY. This module implements that refinement:

**Transcription** (as in GOMP). Knots ``i = 0..K`` at a fixed step ``h = knot_steps *
dt`` carry the decision variables ``q_i, qd_i, qdd_i`` (rad, rad/s, rad/s^2); the
acceleration is constant on each interval, so

    q_{i+1} = q_i + h qd_i + h^2/2 qdd_i,      qd_{i+1} = qd_i + h qdd_i

(linear equality constraints), and the output samples every ``dt`` are *linear* in the
knot variables of their interval. Joint position, velocity and acceleration limits are
bounds (velocities are piecewise linear and accelerations piecewise constant, so the
bounds at the knots hold everywhere; positions are checked between knots afterwards).
Start at rest at the path start; the horizon ``N <= K`` is set by pinning the knots
``i >= N`` at rest at the goal, so one problem serves every horizon.

**Staying on the path.** Each knot has a path parameter ``sigma_i`` (monotone, 0 at the
start, 1 from the horizon on), and the joints must stay within ``tube_rad`` of the
geometric path at it: ``|q_i - q(sigma_i)| <= tube_rad`` per joint, linearised about
the current ``sigma``. The robot may therefore re-time freely along the path and leave
it by at most ``tube_rad`` per joint (0.01 rad by default: up to about 1 cm and 1-2 deg
at the TCP on the shipped tasks); via points and the obstacle clearance of the task are
kept to that accuracy. (Chosen over a pull towards the
initial trajectory at the same normalised time, which would fix the shape of the time
law and fight the horizon reduction.)

**FOS constraint**, linearised at the current iterate ``x_k`` on every output sample
and edge: ``F(x_k) + G (x - x_k) + slack >= threshold + margin``, ``slack >= 0``
penalised in the objective (elastic mode: every QP is feasible). ``G`` is sparse: the
FOS at a sample depends on the knots of its interval and, through the model's
``history_s``, of the ``m = ceil(history_s / h)`` intervals before. It is computed by
forward differences with a colouring of the knots (knots ``i = g mod (m + 1)`` are
perturbed together, so each FOS evaluation perturbs one coordinate of every
``(m+1)``-th knot): ``21 (m + 1)`` model calls per linearisation instead of ``21 K``.

**QP**, built once as a CVXPY problem with ``cp.Parameter`` for the bounds (limits,
trust region, pins), the linearisation (``G`` a *sparse* parameter: a dense one per lag
took 31 s to compile) and the tube, re-solved with ``warm_start=True`` (Clarabel by
default, OSQP optional; see :func:`sqp`): minimise the squared jerk and acceleration
(scaled by the limits) plus ``penalty * sum(slack)`` subject to the above. A trust
region (a box on ``x - x_k`` in scaled units) grows on accepted steps and shrinks on
rejected ones; the merit is the objective plus ``penalty`` times the true FOS and tube
violations.

**Time minimisation** (as in GOMP): start from the time-optimal trajectory stretched
uniformly until its FOS holds, at the horizon ``N_0`` of its duration; solve; then
shorten the horizon while a solution exists whose re-evaluated FOS on the output
samples is >= threshold, and keep the shortest. GOMP removes one knot at a time; here
the horizon is bisected between the shortest feasible one and the time-optimal
duration less one knot (taken as infeasible), each new horizon warm-started from the
shortest feasible solution re-timed to it.

Every accepted horizon is re-integrated exactly (the accelerations corrected by the
minimum-norm change that lands at rest at the goal), sampled every ``dt``, checked
against the joint limits (every sample, and the position extremum between knots) and
its FOS predicted again on those samples: the returned trajectory is what was checked.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from fosplan.core._checks import check_positive, readonly
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ValidationError
from fosplan.planning.fos import FOSFunction, evaluate_fos, history_of, rest_fos
from fosplan.planning.retime import RefinementOutcome, RefineStatus
from fosplan.planning.timing import (
    GeometricPath,
    PathProfile,
    TimingResult,
    sample_profile,
    time_optimal,
)

__all__ = [
    "SQPHorizon",
    "SQPResult",
    "sqp",
]

logger = logging.getLogger(__name__)

#: Finite-difference steps: q (rad), and qd, qdd as fractions of their limits.
_FD_Q = 1e-5
_FD_REL = 1e-5
#: Trust-region box per unit radius: q (rad), sigma (path), qd and qdd (of the limit).
_TR_Q, _TR_SIGMA, _TR_V, _TR_A = 0.05, 0.05, 0.2, 0.5
#: Radius bounds and the acceptance thresholds of the ratio actual / predicted.
_R_MIN, _R_MAX = 1e-3, 4.0
_ACCEPT, _GROW = 0.1, 0.75
#: The limits are tightened by this relative amount in the QP (room for the solver's
#: tolerance and the end correction).
_LIMIT_SHRINK = 1e-4
#: Row target of an inactive FOS row (beyond the horizon).
_INACTIVE = -1e3
#: A horizon is abandoned when, after this many QP solves, its best min FOS is still
#: more than this below the threshold (its constraints are too far from consistent).
_ABANDON_AFTER, _ABANDON_GAP = 4, 0.05
#: Largest uniform stretch of the initial trajectory.
_MAX_STRETCH = 8.0


@dataclass(frozen=True)
class SQPHorizon:
    """One horizon of :func:`sqp`.

    Attributes
    ----------
    knots : int
        Horizon N (intervals of ``h``).
    duration_s : float
        ``N h``, s.
    success : bool
        A trajectory with FOS >= threshold and within the limits was found.
    iterations : int
        QP solves at this horizon.
    min_fos : float
        Best (largest) minimum FOS over the output samples and edges of the iterates
        at this horizon.
    reason : str
    """

    knots: int
    duration_s: float
    success: bool
    iterations: int
    min_fos: float
    reason: str


@dataclass(frozen=True, eq=False)
class SQPResult(RefinementOutcome):
    """Result of :func:`sqp`.

    Attributes
    ----------
    status : RefineStatus
    reason : str
    trajectory : Trajectory or None
        SUCCESS: the shortest feasible horizon's trajectory, samples every ``dt``,
        checked against the limits, with its predicted FOS (T, 4) attached.
    min_fos : float
        Smallest FOS of ``trajectory`` (NaN without one).
    knot_step_s : float
        ``h``, s.
    horizons : tuple of SQPHorizon
        Every horizon tried, in order.
    iterations : int
        QP solves in total.
    problem_builds : int
        CVXPY problems constructed (1: built once, re-solved with new parameters).
    fos_evaluations : int
        Calls of the FOS function.
    initial_stretch : float
        Uniform time scale applied to the time-optimal trajectory for the start.
    compute_time_s : float
        Wall time, s.
    """

    status: RefineStatus
    reason: str
    trajectory: Trajectory | None
    min_fos: float
    knot_step_s: float
    horizons: tuple[SQPHorizon, ...]
    iterations: int
    problem_builds: int
    fos_evaluations: int
    initial_stretch: float
    compute_time_s: float = 0.0



# ------------------------------------------------------------------ knot trajectories


class _Grid:
    """Knots, output samples and the maps between them (internal).

    Output sample ``p`` (time ``p dt``) lies in interval ``i = min(p // k, K)`` at the
    offset ``tau = (p - i k) dt``; its state is linear in the knot ``i``.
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


def _integrate(X: np.ndarray, N: int, h: float, q_goal: np.ndarray) -> np.ndarray:
    """Knots 0..N re-integrated from the start with the accelerations of ``X``.

    The accelerations of intervals ``0..N-1`` are changed by the minimum-norm amount
    (per joint) that lands exactly at rest at ``q_goal``: ``qd_N = h sum(a_i) = 0`` and
    ``q_N = q_0 + h^2 sum((N - i - 1/2) a_i) = q_goal``. The change is of the order of
    the QP's equality tolerance.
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


def _position_extrema(X: np.ndarray, N: int, h: float, n: int) -> np.ndarray:
    """Joint positions at the interior extrema of each interval's parabola (M, n) (NaN if none)."""
    q, v, a = X[:N, :n], X[:N, n:2 * n], X[:N, 2 * n:]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = -v / a
    inside = np.isfinite(tau) & (tau > 0) & (tau < h)
    ext = q + tau * v + 0.5 * tau**2 * a
    return np.where(inside, ext, np.nan)


# ------------------------------------------------------------------ the QP


class _QP:
    """The CVXPY problem, built once; parameters updated per solve (internal)."""

    #: Problems constructed in this process (``SQPResult.problem_builds`` is the count
    #: during one :func:`sqp` call).
    builds = 0

    def __init__(self, grid: _Grid, n_lags: int, *, penalty: float, tube_rad: float,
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


class _SQP:
    """State of one :func:`sqp` call (internal)."""

    def __init__(self, path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                 grid: _Grid, *, threshold: float, margin: float, tube_rad: float,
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
        self.qp = _QP(grid, self.lags, penalty=penalty, tube_rad=tube_rad,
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
        s = np.clip(sigma, 0.0, 1.0)
        c, d = self.path(s, 0), self.path(s, 1)
        self.qp.C.value = c - d * s[:, None]
        self.qp.D.value = d

    def set_bounds(self, X: np.ndarray, sigma: np.ndarray, N: int, radius: float) -> None:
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
        return self.qp.objective(X) + self.penalty * self.violation(X, sigma, N, F)

    # ------------------------------------------------------------ output

    def output(self, X: np.ndarray, N: int) -> tuple[Trajectory, np.ndarray] | str:
        """Re-integrated, limit-checked trajectory of horizon ``N`` and its FOS, or why not."""
        g, n, lim = self.grid, self.n, self.limits
        Y = _integrate(X, N, g.h, self.q_goal)
        ext = _position_extrema(Y, N, g.h, n)
        bad = np.isfinite(ext) & ((ext < lim.lower) | (ext > lim.upper))
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            return (f"joint {j + 1} leaves its position limits between knots {i} and "
                    f"{i + 1}: {ext[i, j]:.6g} rad outside [{lim.lower[j]:.6g}, "
                    f"{lim.upper[j]:.6g}] rad")
        t, q, qd, qdd = g.samples(Y, N)
        self.evaluations += 1
        F = evaluate_fos(self.fos, t, q, qd, qdd)
        try:
            traj = Trajectory(t, q, qd, qdd, readonly(F), lim)
        except JointLimitError as exc:
            return f"output samples exceed the limits: {exc}"
        return traj, F


def _stretched(path: GeometricPath, profile: PathProfile, fos: FOSFunction, dt: float,
               target: float) -> tuple[float, int]:
    """Smallest uniform stretch ``c`` (bisection) of ``profile`` with FOS >= ``target``.

    Returns ``(c, evaluations)``; ``c = inf`` when even ``_MAX_STRETCH`` is not enough.
    """
    evals = 0

    def ok(c: float) -> bool:
        nonlocal evals
        prof = profile.time_scaled(c)
        t = np.append(np.arange(0.0, prof.duration, dt), prof.duration)
        smp = sample_profile(path, prof, t)
        evals += 1
        return bool(evaluate_fos(fos, smp.t, smp.q, smp.qd, smp.qdd).min() >= target)

    if ok(1.0):
        return 1.0, evals
    hi = 1.5
    while not ok(hi):
        hi *= 1.5
        if hi > _MAX_STRETCH:
            return math.inf, evals
    lo = hi / 1.5
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi, evals


def _initial_knots(path: GeometricPath, profile: PathProfile, grid: _Grid, N: int,
                   n: int) -> tuple[np.ndarray, np.ndarray]:
    """Knot states and sigma of ``profile`` stretched to last exactly ``N h``."""
    prof = profile.time_scaled(N * grid.h / profile.duration)
    t = np.minimum(np.arange(grid.K + 2) * grid.h, prof.duration)
    smp = sample_profile(path, prof, t)
    X = np.zeros((grid.K + 1, 3 * n))
    X[:, :n] = smp.q[:-1]
    X[:, n:2 * n] = smp.qd[:-1]
    X[:, 2 * n:] = (smp.qd[1:] - smp.qd[:-1]) / grid.h  # velocity-consistent
    return X, np.array(smp.s[:-1])


def _rescaled(X: np.ndarray, sigma: np.ndarray, N_old: int, N_new: int, grid: _Grid,
              n: int) -> tuple[np.ndarray, np.ndarray]:
    """Knots of the horizon-``N_old`` solution re-timed to horizon ``N_new``.

    New knot ``i`` takes the old state at time ``i h N_old / N_new``, velocities times
    ``c = N_old / N_new`` and accelerations (velocity differences) accordingly.
    """
    c = N_old / N_new
    h = grid.h
    t_old = np.minimum(np.arange(grid.K + 2) * h * c, N_old * h)
    i = np.minimum((t_old / h).astype(np.int64), grid.K)
    tau = t_old - i * h
    q = X[i, :n] + tau[:, None] * X[i, n:2 * n] + 0.5 * tau[:, None] ** 2 * X[i, 2 * n:]
    v = c * (X[i, n:2 * n] + tau[:, None] * X[i, 2 * n:])
    Y = np.zeros_like(X)
    Y[:, :n], Y[:, n:2 * n] = q[:-1], v[:-1]
    Y[:, 2 * n:] = (v[1:] - v[:-1]) / h
    s = np.interp(t_old[:-1], np.arange(grid.K + 1) * h, sigma)
    return Y, s


def sqp(
    path: GeometricPath,
    limits: JointLimits,
    fos: FOSFunction,
    *,
    threshold: float = PAPER_FOS_THRESHOLD,
    initial: TimingResult | None = None,
    knot_steps: int = 5,
    margin: float = 0.003,
    tube_rad: float = 0.01,
    penalty: float = 100.0,
    max_iterations: int = 10,
    max_horizons: int = 12,
    solver: str = "CLARABEL",
) -> SQPResult:
    """Refine the time-optimal traversal of ``path`` by SQP until FOS >= threshold, shortest first.

    See the module docstring for the method.

    Parameters
    ----------
    path : GeometricPath
        Joint path over ``s`` in [0, 1] (a :class:`~fosplan.planning.paths.JointPath`).
    limits : JointLimits
        Joint position (rad), velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        Predicted FOS (T, 4) of a joint trajectory.
    threshold : float, default 1.06
        Smallest FOS allowed at any output sample and edge.
    initial : TimingResult, optional
        The time-optimal timing of ``path`` (its ``dt`` is the output sample period);
        computed with :func:`time_optimal` when omitted.
    knot_steps : int, default 5
        Output samples per knot interval: ``h = knot_steps * dt`` (20 ms at 4 ms).
    margin : float, default 0.003
        The linearised FOS rows aim at ``threshold + margin`` (FOS).
    tube_rad : float, default 0.01
        Largest deviation of any joint from the geometric path, rad.
    penalty : float, default 100
        Weight of the FOS slack (per unit FOS) against the smoothness objective.
    max_iterations : int, default 10
        QP solves per horizon before the horizon counts as infeasible (it is abandoned
        earlier when, after 4 solves, its min FOS is still 0.05 below the threshold).
    max_horizons : int, default 12
        Horizons tried in total.
    solver : {"CLARABEL", "OSQP"}, default "CLARABEL"
        CVXPY solver. Both are re-solved through CVXPY's solver cache
        (``warm_start=True``): OSQP restarts from the previous primal and dual solution,
        Clarabel (interior point: it cannot restart from an iterate) updates its data
        in place. Clarabel is the default: on these QPs OSQP needs more than 20000
        iterations for 1e-6 accuracy in most solves (measured on tau1), Clarabel about
        20 interior-point iterations.

    Returns
    -------
    SQPResult
        SUCCESS with the shortest feasible horizon; INFEASIBLE when the package cannot
        be held at rest at the start or goal; NOT_CONVERGED when not even the first
        horizon (the stretched time-optimal trajectory's) could be made feasible.

    Raises
    ------
    ValidationError
        Bad settings, a broken FOS function, a failed ``initial``.
    """
    t_start = time.perf_counter()
    threshold = check_positive("threshold", threshold, unit="(FOS)")
    margin = check_positive("margin", margin, unit="(FOS)", strict=False)
    tube_rad = check_positive("tube_rad", tube_rad, unit="rad")
    penalty = check_positive("penalty", penalty, unit="(per FOS)")
    for name, value, low in (("knot_steps", knot_steps, 1), ("max_iterations", max_iterations, 1),
                             ("max_horizons", max_horizons, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValidationError(f"{name} = {value!r} must be an integer >= {low}")
    if solver not in ("OSQP", "CLARABEL"):
        raise ValidationError(f"solver = {solver!r} must be 'OSQP' or 'CLARABEL'")
    if not callable(fos):
        raise ValidationError(f"fos = {fos!r} is not callable as fos(t, q, qd, qdd)")
    if initial is None:
        initial = time_optimal(path, limits)
    if not isinstance(initial, TimingResult):
        raise ValidationError(f"initial = {initial!r} must be a TimingResult")
    if not initial.success or initial.profile is None:
        raise ValidationError(f"initial timing did not succeed: {initial.reason}")
    dt = initial.dt
    h = knot_steps * dt
    evals = 0

    def result(status: RefineStatus, reason: str, traj: Trajectory | None = None,
               F: np.ndarray | None = None, horizons: tuple[SQPHorizon, ...] = (),
               solves: int = 0, builds: int = 0, stretch: float = math.nan) -> SQPResult:
        level = logging.DEBUG if status is RefineStatus.SUCCESS else logging.INFO
        logger.log(level, "sqp: %s: %s", status.value, reason)
        return SQPResult(status, reason, traj, math.nan if F is None else float(F.min()), h,
                         horizons, solves, builds, evals, stretch,
                         time.perf_counter() - t_start)

    q_ends = np.vstack([path(0.0, 0), path(1.0, 0)])
    rest = rest_fos(fos, q_ends, q_ends[0])
    evals += 1
    for k, where in ((0, "start"), (1, "goal")):
        if rest[k].min() < threshold:
            j = int(np.argmin(rest[k]))
            return result(RefineStatus.INFEASIBLE,
                          f"the package cannot be held even at rest in the {where} "
                          f"orientation: FOS {rest[k, j]:.4g} < {threshold:g} on edge {j + 1}")

    stretch, n_ev = _stretched(path, initial.profile, fos, dt, threshold + margin)
    evals += n_ev
    if not math.isfinite(stretch):
        return result(RefineStatus.NOT_CONVERGED,
                      f"even the time-optimal trajectory slowed {_MAX_STRETCH:g} times has "
                      f"FOS < {threshold + margin:g}: no feasible start for the SQP")
    N0 = max(2, math.ceil(stretch * initial.profile.duration / h - 1e-9))
    grid = _Grid(N0, knot_steps, dt, limits.n)
    builds_before = _QP.builds
    opt = _SQP(path, limits, fos, grid, threshold=threshold, margin=margin, tube_rad=tube_rad,
               penalty=penalty, solver=solver)
    n = limits.n
    X, sigma = _initial_knots(path, initial.profile, grid, N0, n)

    horizons: list[SQPHorizon] = []
    best: tuple[int, Trajectory, np.ndarray, np.ndarray, np.ndarray] | None = None

    def solve_horizon(X: np.ndarray, sigma: np.ndarray, N: int
                      ) -> tuple[np.ndarray, np.ndarray, Trajectory, np.ndarray] | None:
        """SQP at horizon N from (X, sigma); the feasible output or None."""
        radius = 1.0
        F = opt.fos_at(X, N)
        merit = opt.merit(X, sigma, N, F)
        W = opt.linearise(X, N, F)
        opt.set_linearisation(X, N, F, W)
        opt.set_tube(sigma)
        solves = 0
        best_min = float(F.min())
        reason = "no QP step accepted"
        output_note = ""
        if F.min() >= threshold:
            # the starting knots (a warm start re-timed to N) may meet the FOS already
            out = opt.output(X, N)
            if not isinstance(out, str) and out[1].min() >= threshold:
                horizons.append(SQPHorizon(N, N * h, True, 0, float(out[1].min()),
                                           "the starting iterate is feasible"))
                return X, sigma, out[0], out[1]
            output_note = (out if isinstance(out, str) else
                           f"re-integrated output has min FOS {out[1].min():.4g} < "
                           f"{threshold:g}")
        while solves < max_iterations:
            opt.set_bounds(X, sigma, N, radius)
            sol = opt.qp.solve((X, sigma))
            solves += 1
            if isinstance(sol, str):
                reason = sol
                if "infeasible" in sol and radius < _R_MAX:
                    # The hard constraints (dynamics, pins, tube) do not fit in the box:
                    # widen it (the FOS rows are elastic and never make a QP infeasible).
                    radius = min(4.0 * radius, _R_MAX)
                    continue
                radius *= 0.25
                if radius < _R_MIN:
                    break
                continue
            Xn, sn, slack = sol
            Fn = opt.fos_at(Xn, N)
            best_min = max(best_min, float(Fn.min()))
            merit_n = opt.merit(Xn, sn, N, Fn)
            model_n = opt.qp.objective(Xn) + penalty * float(slack[: Fn.size].sum())
            predicted = merit - model_n
            actual = merit - merit_n
            rho = actual / predicted if predicted > 1e-12 else (1.0 if actual >= 0 else -1.0)
            logger.debug("sqp N=%d iter %d: radius %.3g, merit %.6g -> %.6g (model %.6g), "
                         "rho %.3g, min FOS %.5f", N, solves, radius, merit, merit_n, model_n,
                         rho, Fn.min())
            if solves >= _ABANDON_AFTER and best_min < threshold - _ABANDON_GAP:
                reason = (f"abandoned: best min FOS {best_min:.4g} after {solves} QP solves, "
                          f"more than {_ABANDON_GAP:g} below {threshold:g}")
                break
            # At a fixed horizon the goal is feasibility: a step that meets the FOS
            # everywhere ends this horizon even when its merit ratio would reject it
            # (the smoothing objective may rise while the violation falls to zero).
            feasible_step = Fn.min() >= threshold
            if rho >= _ACCEPT or (actual >= 0 and predicted <= 1e-12) or feasible_step:
                X, sigma, F, merit = Xn, sn, Fn, merit_n
                if rho >= _GROW:
                    radius = min(2.0 * radius, _R_MAX)
                if F.min() >= threshold:
                    out = opt.output(X, N)
                    if not isinstance(out, str):
                        traj, Fo = out
                        if Fo.min() >= threshold:
                            horizons.append(SQPHorizon(N, N * h, True, solves, float(Fo.min()),
                                                       f"feasible after {solves} QP solves"))
                            return X, sigma, traj, Fo
                        reason = (f"re-integrated output has min FOS {Fo.min():.4g} < "
                                  f"{threshold:g}")
                    else:
                        reason = out
                    output_note = reason
                W = opt.linearise(X, N, F)
                opt.set_linearisation(X, N, F, W)
                opt.set_tube(sigma)
            else:
                radius *= 0.25
                if radius < _R_MIN:
                    reason = f"trust region collapsed (radius < {_R_MIN:g})"
                    break
        if reason == "no QP step accepted" and solves >= max_iterations:
            reason = f"best min FOS {best_min:.4g} < {threshold:g} after {solves} QP solves"
        if output_note and output_note != reason:
            # the knots met the FOS, the output samples between them did not
            reason += f"; an iterate meeting the FOS at the knots failed: {output_note}"
        horizons.append(SQPHorizon(N, N * h, False, solves, best_min, reason))
        return None

    # Horizon search. hi: shortest feasible horizon so far; lo: longest known (or
    # assumed) infeasible one. The time-optimal duration under the joint limits alone,
    # less one knot, is taken as infeasible: the FOS only adds constraints (the tube
    # lets the SQP deviate from the path by tube_rad, which cannot gain a whole knot on
    # these paths). Bisection between them, each horizon warm-started from the
    # shortest feasible solution re-timed to it (GOMP shortens by one knot at a time;
    # bisection needs log2(N_0 - N_lo) horizons instead of N_0 - N_lo).
    lo = max(1, math.floor(initial.profile.duration / h) - 1)
    N = N0
    for _ in range(max_horizons):
        out = solve_horizon(X, sigma, N)
        if out is not None:
            Xs, ss, traj, Fo = out
            best = (N, traj, Fo, Xs, ss)
        elif best is None:
            break
        else:
            lo = N
        N_b, _, _, Xs, ss = best
        if N_b - lo <= 1:
            break
        N = (lo + N_b) // 2
        X, sigma = _rescaled(Xs, ss, N_b, N, grid, n)
    evals += opt.evaluations
    solves = opt.qp.solves
    builds = _QP.builds - builds_before
    if best is None:
        last = horizons[-1] if horizons else None
        return result(RefineStatus.NOT_CONVERGED,
                      f"refinement did not reach FOS >= {threshold:g} within {max_iterations} "
                      f"QP iteration(s) at the initial horizon {N0 * h:.3f} s"
                      + (f" (best min FOS {last.min_fos:.4g}: {last.reason})" if last else ""),
                      horizons=tuple(horizons), solves=solves, builds=builds, stretch=stretch)
    N_b, traj, Fo, _, _ = best
    return result(RefineStatus.SUCCESS,
                  f"FOS >= {threshold:g} at every sample and edge (min {Fo.min():.4g}) at "
                  f"horizon {N_b} x {h * 1000:.0f} ms = {N_b * h:.4f} s after {solves} QP "
                  f"solves over {len(horizons)} horizons (start: time-optimal "
                  f"{initial.profile.duration:.4f} s stretched x{stretch:.3f})",
                  traj, Fo, tuple(horizons), solves, builds, stretch)
