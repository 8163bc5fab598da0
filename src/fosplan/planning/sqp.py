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
minimum-norm change that lands at rest at the goal), averaged over a sliding window of
8 ms (the robot runs the quintic interpolant through the output samples, which cannot
follow the knots' acceleration jumps; the output lasts 8 ms longer than the horizon),
sampled every ``dt``, checked against the joint limits (every sample, the position
extremum between knots, and the executed motion through the samples within 0.1 %,
slowed down if needed) and its FOS predicted again on those samples: the returned
trajectory is what was checked.

The transcription, the QP and its assembly from an iterate are in
:mod:`fosplan.planning.sqp_problem`; this module owns the start, the trust-region
iterations at one horizon and the horizon search. The result types are in
:mod:`fosplan.planning.refinement` (re-exported here).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from fosplan.core.checks import check_positive
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import ValidationError
from fosplan.planning.fos import FOSFunction, evaluate_fos, rest_fos
from fosplan.planning.profile import GeometricPath, PathProfile, sample_profile
from fosplan.planning.refinement import RefineStatus, SQPHorizon, SQPResult, checked_start
from fosplan.planning.sqp_problem import KnotGrid, KnotQP, SQPProblem
from fosplan.planning.timing import TimingResult

__all__ = [
    "SQPHorizon",
    "SQPResult",
    "sqp",
]

logger = logging.getLogger(__name__)

#: Trust-region radius bounds and the acceptance thresholds of the ratio actual /
#: predicted.
_R_MIN, _R_MAX = 1e-3, 4.0
_ACCEPT, _GROW = 0.1, 0.75
#: A horizon is abandoned when, after this many QP solves, its best min FOS is still
#: more than this below the threshold (its constraints are too far from consistent).
_ABANDON_AFTER, _ABANDON_GAP = 4, 0.05
#: Largest uniform stretch of the initial trajectory.
_MAX_STRETCH = 8.0


# ------------------------------------------------------------------ the start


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


def _initial_knots(path: GeometricPath, profile: PathProfile, grid: KnotGrid, N: int,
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


def _rescaled(X: np.ndarray, sigma: np.ndarray, N_old: int, N_new: int, grid: KnotGrid,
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


def _unheld_end(path: GeometricPath, fos: FOSFunction, threshold: float) -> str | None:
    """Why the package cannot be held at rest at the path's start or goal (None if it can).

    One model call: the FOS at rest in both end poses.
    """
    q_ends = np.vstack([path(0.0, 0), path(1.0, 0)])
    rest = rest_fos(fos, q_ends, q_ends[0])
    for k, where in ((0, "start"), (1, "goal")):
        if rest[k].min() < threshold:
            j = int(np.argmin(rest[k]))
            return (f"the package cannot be held even at rest in the {where} "
                    f"orientation: FOS {rest[k, j]:.4g} < {threshold:g} on edge {j + 1}")
    return None


# ------------------------------------------------------------------ one horizon


@dataclass(frozen=True, eq=False)
class _Solution:
    """A feasible horizon: knots, their path parameters and the checked output."""

    N: int
    X: np.ndarray
    sigma: np.ndarray
    traj: Trajectory
    F: np.ndarray


@dataclass(eq=False)
class _TrustRegion:
    """The iterate and trust region of the SQP at one horizon.

    Attributes
    ----------
    X, sigma : ndarray
        Current knots (K + 1, 3n) and their path parameters (K + 1,).
    F : ndarray, shape (P_N, 4)
        FOS of ``X`` at the output samples.
    merit : float
        Merit of the current iterate.
    best_min : float
        Largest min FOS of the iterates so far.
    radius : float
        Trust-region radius (scaled units).
    solves : int
        QP solves at this horizon.
    reason : str
        Why the last step failed (the horizon's reason when it fails).
    output_note : str
        Why the last iterate meeting the FOS at the knots failed on its output samples.
    """

    X: np.ndarray
    sigma: np.ndarray
    F: np.ndarray
    merit: float
    best_min: float
    radius: float = 1.0
    solves: int = 0
    reason: str = "no QP step accepted"
    output_note: str = ""

    def solver_failed(self, why: str) -> bool:
        """React to a failed QP solve; False when the horizon should stop.

        The hard constraints (dynamics, pins, tube) may not fit in the box: an
        infeasible QP widens it (the FOS rows are elastic and never make a QP
        infeasible); any other failure shrinks it.
        """
        self.reason = why
        if "infeasible" in why and self.radius < _R_MAX:
            self.radius = min(4.0 * self.radius, _R_MAX)
            return True
        self.radius *= 0.25
        return self.radius >= _R_MIN

    def failed(self, N: int, h: float, threshold: float, max_iterations: int) -> SQPHorizon:
        """The record of horizon ``N`` (``N h`` s) when no feasible output was found."""
        reason = self.reason
        if reason == "no QP step accepted" and self.solves >= max_iterations:
            reason = (f"best min FOS {self.best_min:.4g} < {threshold:g} after "
                      f"{self.solves} QP solves")
        if self.output_note and self.output_note != reason:
            # the knots met the FOS, the output samples between them did not
            reason += f"; an iterate meeting the FOS at the knots failed: {self.output_note}"
        return SQPHorizon(N, N * h, False, self.solves, self.best_min, reason)


def _feasible_output(opt: SQPProblem, X: np.ndarray, N: int
                     ) -> tuple[Trajectory, np.ndarray] | str:
    """The checked output of knots ``X`` at horizon ``N`` and its FOS, if it is feasible.

    Returns the trajectory and its FOS (T, 4) when its re-evaluated FOS is >= the
    threshold, otherwise why not.
    """
    out = opt.output(X, N)
    if isinstance(out, str):
        return out
    if out[1].min() >= opt.threshold:
        return out
    return f"re-integrated output has min FOS {out[1].min():.4g} < {opt.threshold:g}"


def _take_step(opt: SQPProblem, tr: _TrustRegion, N: int,
               sol: tuple[np.ndarray, np.ndarray, np.ndarray]) -> _Solution | bool:
    """Judge the QP step ``sol = (X, sigma, slack)``: accept or reject it, adapt the radius.

    Returns the feasible solution when an accepted step's output meets the FOS,
    otherwise whether the iterations at this horizon go on.
    """
    threshold = opt.threshold
    Xn, sn, slack = sol
    Fn = opt.fos_at(Xn, N)
    tr.best_min = max(tr.best_min, float(Fn.min()))
    merit_n = opt.merit(Xn, sn, N, Fn)
    model_n = opt.qp.objective(Xn) + opt.penalty * float(slack[: Fn.size].sum())
    predicted = tr.merit - model_n
    actual = tr.merit - merit_n
    rho = actual / predicted if predicted > 1e-12 else (1.0 if actual >= 0 else -1.0)
    logger.debug("sqp N=%d iter %d: radius %.3g, merit %.6g -> %.6g (model %.6g), "
                 "rho %.3g, min FOS %.5f", N, tr.solves, tr.radius, tr.merit, merit_n, model_n,
                 rho, Fn.min())
    if tr.solves >= _ABANDON_AFTER and tr.best_min < threshold - _ABANDON_GAP:
        tr.reason = (f"abandoned: best min FOS {tr.best_min:.4g} after {tr.solves} QP solves, "
                     f"more than {_ABANDON_GAP:g} below {threshold:g}")
        return False
    # At a fixed horizon the goal is feasibility: a step that meets the FOS
    # everywhere ends this horizon even when its merit ratio would reject it
    # (the smoothing objective may rise while the violation falls to zero).
    feasible_step = Fn.min() >= threshold
    if rho >= _ACCEPT or (actual >= 0 and predicted <= 1e-12) or feasible_step:
        tr.X, tr.sigma, tr.F, tr.merit = Xn, sn, Fn, merit_n
        if rho >= _GROW:
            tr.radius = min(2.0 * tr.radius, _R_MAX)
        if tr.F.min() >= threshold:
            out = _feasible_output(opt, tr.X, N)
            if not isinstance(out, str):
                return _Solution(N, tr.X, tr.sigma, *out)
            tr.reason = out
            tr.output_note = out
        opt.relinearise(tr.X, tr.sigma, N, tr.F)
        return True
    tr.radius *= 0.25
    if tr.radius < _R_MIN:
        tr.reason = f"trust region collapsed (radius < {_R_MIN:g})"
        return False
    return True


def _solve_horizon(opt: SQPProblem, X: np.ndarray, sigma: np.ndarray, N: int, *,
                   max_iterations: int) -> tuple[_Solution | None, SQPHorizon]:
    """SQP at horizon ``N`` from ``(X, sigma)``: the feasible output (or None) and its record.

    The starting knots (a warm start re-timed to ``N``) may meet the FOS already;
    otherwise trust-region QP steps, at most ``max_iterations``.
    """
    threshold, h = opt.threshold, opt.grid.h
    F = opt.fos_at(X, N)
    tr = _TrustRegion(X, sigma, F, opt.merit(X, sigma, N, F), float(F.min()))
    opt.relinearise(X, sigma, N, F)
    if F.min() >= threshold:
        out = _feasible_output(opt, X, N)
        if not isinstance(out, str):
            return (_Solution(N, X, sigma, *out),
                    SQPHorizon(N, N * h, True, 0, float(out[1].min()),
                               "the starting iterate is feasible"))
        tr.output_note = out
    while tr.solves < max_iterations:
        opt.set_bounds(tr.X, tr.sigma, N, tr.radius)
        sol = opt.qp.solve((tr.X, tr.sigma))
        tr.solves += 1
        go_on = tr.solver_failed(sol) if isinstance(sol, str) else _take_step(opt, tr, N, sol)
        if isinstance(go_on, _Solution):
            return go_on, SQPHorizon(N, N * h, True, tr.solves, float(go_on.F.min()),
                                     f"feasible after {tr.solves} QP solves")
        if not go_on:
            break
    return None, tr.failed(N, h, threshold, max_iterations)


# ------------------------------------------------------------------ the horizon search


def _horizon_search(opt: SQPProblem, X: np.ndarray, sigma: np.ndarray, N0: int, lo: int, *,
                    max_horizons: int, max_iterations: int
                    ) -> tuple[_Solution | None, list[SQPHorizon]]:
    """Bisect the horizon between ``lo`` (infeasible) and the shortest feasible one.

    hi: shortest feasible horizon so far; lo: longest known (or assumed) infeasible
    one. The time-optimal duration under the joint limits alone, less one knot, is
    taken as infeasible: the FOS only adds constraints (the tube lets the SQP deviate
    from the path by tube_rad, which cannot gain a whole knot on these paths).
    Bisection between them, each horizon warm-started from the shortest feasible
    solution re-timed to it (GOMP shortens by one knot at a time; bisection needs
    log2(N_0 - N_lo) horizons instead of N_0 - N_lo).

    Returns
    -------
    best : _Solution or None
        The shortest feasible horizon; None when the first one (``N0``) failed.
    horizons : list of SQPHorizon
        Every horizon tried, in order.
    """
    horizons: list[SQPHorizon] = []
    best: _Solution | None = None
    N = N0
    for _ in range(max_horizons):
        out, horizon = _solve_horizon(opt, X, sigma, N, max_iterations=max_iterations)
        horizons.append(horizon)
        if out is not None:
            best = out
        elif best is None:
            break
        else:
            lo = N
        if best.N - lo <= 1:
            break
        N = (lo + best.N) // 2
        X, sigma = _rescaled(best.X, best.sigma, best.N, N, opt.grid, opt.n)
    return best, horizons


# ------------------------------------------------------------------ sqp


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
        Joint path over ``s`` in [0, 1] (a :class:`~fosplan.planning.curves.JointPath`).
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
    initial = checked_start(path, limits, fos, initial, need_sample=False)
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

    unheld = _unheld_end(path, fos, threshold)
    evals += 1
    if unheld is not None:
        return result(RefineStatus.INFEASIBLE, unheld)

    # The start: the time-optimal trajectory stretched until its FOS holds.
    stretch, n_ev = _stretched(path, initial.profile, fos, dt, threshold + margin)
    evals += n_ev
    if not math.isfinite(stretch):
        return result(RefineStatus.NOT_CONVERGED,
                      f"even the time-optimal trajectory slowed {_MAX_STRETCH:g} times has "
                      f"FOS < {threshold + margin:g}: no feasible start for the SQP")
    N0 = max(2, math.ceil(stretch * initial.profile.duration / h - 1e-9))
    grid = KnotGrid(N0, knot_steps, dt, limits.n)
    builds_before = KnotQP.builds
    opt = SQPProblem(path, limits, fos, grid, threshold=threshold, margin=margin,
                     tube_rad=tube_rad, penalty=penalty, solver=solver)
    X, sigma = _initial_knots(path, initial.profile, grid, N0, limits.n)

    # The horizon search, from N0 down to the time-optimal duration less one knot.
    lo = max(1, math.floor(initial.profile.duration / h) - 1)
    best, horizons = _horizon_search(opt, X, sigma, N0, lo, max_horizons=max_horizons,
                                     max_iterations=max_iterations)
    evals += opt.evaluations
    solves = opt.qp.solves
    builds = KnotQP.builds - builds_before
    if best is None:
        last = horizons[-1] if horizons else None
        return result(RefineStatus.NOT_CONVERGED,
                      f"refinement did not reach FOS >= {threshold:g} within {max_iterations} "
                      f"QP iteration(s) at the initial horizon {N0 * h:.3f} s"
                      + (f" (best min FOS {last.min_fos:.4g}: {last.reason})" if last else ""),
                      horizons=tuple(horizons), solves=solves, builds=builds, stretch=stretch)
    N_b, traj, Fo = best.N, best.traj, best.F
    return result(RefineStatus.SUCCESS,
                  f"FOS >= {threshold:g} at every sample and edge (min {Fo.min():.4g}) at "
                  f"horizon {N_b} x {h * 1000:.0f} ms = {N_b * h:.4f} s after {solves} QP "
                  f"solves over {len(horizons)} horizons (start: time-optimal "
                  f"{initial.profile.duration:.4f} s stretched x{stretch:.3f})",
                  traj, Fo, tuple(horizons), solves, builds, stretch)
