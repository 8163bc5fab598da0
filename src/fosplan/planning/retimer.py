"""The state of one FOS re-timing: TOPP-RA solves with cuts, timed iterates, cut placement.

:func:`~fosplan.planning.retime.retime` (the method is described there) drives a
:class:`Retimer`: it solves TOPP-RA with the joint limits and a
:class:`~fosplan.planning.cuts.CutSet`, rounds and checks the law
(:func:`~fosplan.planning.limit_check.fit_to_dt`), predicts the FOS on the output
samples (an :class:`Iterate`) and places new cuts where the FOS of an iterate is too
low.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.planning.cuts import CutSet, concat_ranges, ray_root
from fosplan.planning.fos import FOSFunction, evaluate_fos, rest_fos
from fosplan.planning.limit_check import fit_to_dt
from fosplan.planning.profile import GeometricPath, PathProfile, PathSample
from fosplan.planning.topp import (
    constraint_rows,
    cut_constraint,
    fixed_constraint,
    joint_limit_constraints,
    profile_from_velocities,
    return_codes,
    solve_rest_to_rest,
    solve_rows,
)

__all__ = ["Iterate", "Retimer"]

logger = logging.getLogger(__name__)

#: Relative finite-difference step on x = sd^2 and u = sdd (of their largest |value|).
_FD_REL_STEP = 1e-4
#: A sample is limit-active when some joint is at this fraction of a limit.
_ACTIVE_RATIO = 0.97
#: ... and FOS-active when its FOS is within this of the cut target.
_ACTIVE_FOS = 0.02
#: Path positions at which the FOS at rest is evaluated (interpolated in between).
_REST_POINTS = 101


@dataclass
class Iterate:
    """A timed candidate of the re-timing: profile, output samples, FOS.

    Attributes
    ----------
    profile : PathProfile
        The time law.
    sample : PathSample
        Its output samples (every ``dt``).
    fos : ndarray, shape (T, 4)
        Predicted FOS at the samples.
    trajectory : Trajectory or None
        The samples as a checked Trajectory, when one was built already.
    min_fos : float
        Smallest value of ``fos``.
    """

    profile: PathProfile
    sample: PathSample
    fos: np.ndarray
    trajectory: Trajectory | None = None
    min_fos: float = field(init=False)

    def __post_init__(self) -> None:
        self.min_fos = float(self.fos.min())

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.sample.t[-1])


class Retimer:
    """State of one :func:`~fosplan.planning.retime.retime` call.

    Parameters
    ----------
    path : GeometricPath
        The joint path (fixed).
    limits : JointLimits
        Joint velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        Predicted FOS (T, 4) of a joint trajectory.
    grid : ndarray, shape (N,)
        TOPP-RA grid points in ``s``.
    dt : float
        Output sample period, s.
    threshold, margin, band : float
        FOS threshold, the margin the cuts aim above it, and the band above the
        target within which samples get cuts (FOS).
    history_s : float
        How far the FOS model looks back, s.
    check_rate_hz, rtol, max_repairs
        The dense limit check (:func:`~fosplan.planning.limit_check.fit_to_dt`).
    sectors : int
        Angular sectors of the cut pruning (:class:`~fosplan.planning.cuts.CutSet`).
    xs, us : float
        Typical ``|x|`` and ``|u|`` of the path, 1/s^2.
    max_duration_s : float, default inf
        Longest time law that is sampled, s.
    solver : str, default "compiled"
        Solver of the TOPP-RA solves (:func:`~fosplan.planning.topp.solve_rest_to_rest`).

    Attributes
    ----------
    evaluations : int
        Calls of the FOS function so far.
    solves : int
        TOPP-RA solves so far.
    """

    def __init__(self, path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                 grid: np.ndarray, *, dt: float, threshold: float, margin: float,
                 band: float, history_s: float, check_rate_hz: float, rtol: float,
                 max_repairs: int, sectors: int, xs: float, us: float,
                 max_duration_s: float = math.inf, solver: str = "compiled") -> None:
        self.path, self.limits, self.fos = path, limits, fos
        self.max_duration_s = max_duration_s
        self.solver = solver
        self.grid = grid
        self.dt, self.threshold, self.margin, self.band = dt, threshold, margin, band
        self.history_s = history_s
        self.check_rate_hz, self.rtol, self.max_repairs = check_rate_hz, rtol, max_repairs
        self.sectors = sectors
        self.xs, self.us = xs, us  # typical |x| (1/s^2) and |u| (1/s^2) of the path
        self.evaluations = 0
        self.solves = 0
        # The joint-limit constraints do not change between solves: discretise once.
        self.base = [fixed_constraint(c, path, grid) for c in joint_limit_constraints(limits)]
        # the compiled solve reads their rows once; the cuts are appended per solve
        self._base_rows = (constraint_rows(self.base, path, grid) if solver == "compiled"
                           else None)
        s_rest = np.linspace(grid[0], grid[-1], _REST_POINTS)
        self.s_rest = s_rest
        # One model call for all poses (a stationary trajectory from the path start).
        self.f_rest = rest_fos(fos, path(s_rest, 0), path(s_rest[:1], 0)[0],
                               batch=True)  # (R, 4)
        self.evaluations += 1

    def slack_fraction(self, it: Iterate, target: float) -> float:
        """Fraction of the samples of ``it`` at which no constraint is active.

        A time-optimal law has some constraint active at (almost) every instant: a
        joint at ``_ACTIVE_RATIO`` of its velocity or acceleration limit, or the FOS
        within ``_ACTIVE_FOS`` of the target. Samples with neither could go faster.
        """
        smp = it.sample
        ratio = np.maximum(np.abs(smp.qd) / self.limits.velocity,
                           np.abs(smp.qdd) / self.limits.acceleration).max(axis=1)
        free = (ratio < _ACTIVE_RATIO) & (it.fos.min(axis=1) > target + _ACTIVE_FOS)
        return float(free[1:-1].mean()) if free.shape[0] > 2 else 0.0

    def new_cuts(self) -> CutSet:
        """An empty cut set on this grid."""
        return CutSet(self.grid.shape[0] - 1, self.sectors, self.xs, self.us)

    # ------------------------------------------------------------ evaluation

    def evaluate(self, sample: PathSample) -> np.ndarray:
        """Predicted FOS (T, 4) at the samples (one model call)."""
        self.evaluations += 1
        return evaluate_fos(self.fos, sample.t, sample.q, sample.qd, sample.qdd)

    def rest_at(self, s: np.ndarray) -> np.ndarray:
        """FOS at rest (K, 4) at path positions ``s``, interpolated."""
        return np.column_stack([np.interp(s, self.s_rest, self.f_rest[:, j])
                                for j in range(self.f_rest.shape[1])])

    def timed(self, raw: PathProfile) -> Iterate | str:
        """Round ``raw`` to dt, check the limits densely (slowing down), sample, predict."""
        t_raw = raw.duration
        if t_raw > self.max_duration_s:
            # a crawl where the FOS at rest is barely above the target; sampling it would
            # cost memory in proportion (800 000 samples for 3200 s)
            k = int(np.argmin(raw.sd[1:-1])) + 1 if raw.sd.shape[0] > 2 else 0
            return (f"the refined time law lasts {t_raw:.4g} s, more than max_duration_s = "
                    f"{self.max_duration_s:g} s (slowest at path position s = "
                    f"{raw.gridpoints[k]:.3g}, path velocity {raw.sd[k]:.3g} 1/s): the "
                    "package is held there with almost no margin above the threshold")
        fit = fit_to_dt(self.path, raw, self.limits, dt=self.dt, rate_hz=self.check_rate_hz,
                        rtol=self.rtol, max_repairs=self.max_repairs)
        if not fit.passed:
            why = (f"the dense limit check still exceeds the limits by a ratio "
                   f"{fit.check.worst_ratio:.6g}" if not fit.check.passes(self.rtol)
                   else "; ".join(fit.execution.problems)
                   or "the output samples exceed the limits")
            return f"{why} after {self.max_repairs} slow-downs"
        return Iterate(fit.profile, fit.sample, self.evaluate(fit.sample))

    def solve(self, cuts: CutSet) -> PathProfile | str:
        """TOPP-RA with the joint limits and ``cuts``; a profile or why it failed."""
        self.solves += 1
        if self._base_rows is not None:
            sd, code = solve_rows(self._base_rows, self.grid,
                                  cuts=cuts.arrays() if cuts.count else None)
        else:
            constraints = list(self.base)
            if cuts.count:
                constraints.append(cut_constraint(*cuts.arrays()))
            sd, code = solve_rest_to_rest(constraints, self.path, self.grid,
                                          solver_wrapper=self.solver)
        if code is not return_codes().Ok:
            return f"toppra returned {code.name} with {cuts.count} FOS cuts"
        return profile_from_velocities(self.grid, sd)

    # ------------------------------------------------------------ cuts

    def add_cuts(self, it: Iterate, cuts: CutSet, *, target: float,
                 extremes: bool = False, history: bool = True) -> int:
        """Add cuts for every sample and edge of ``it`` with FOS < ``target + band``.

        The probe is the sample's own state ``(x, u)``. With ``extremes``, also
        ``(x, +us)`` and ``(x, -us)`` (``us``: the largest path acceleration of the
        time-optimal trajectory): full acceleration and full braking at the sample's
        speed, so that a stage that cruises now but brakes in a later iterate (the
        switching points of a bang-bang law move when it slows down) is constrained
        from the start.
        """
        smp = it.sample
        s, x, u = smp.s, smp.sd**2, np.array(smp.sdd)
        dq, ddq = self.path(s, 1), self.path(s, 2)
        xs, us = self.xs, self.us
        hx, hu = _FD_REL_STEP * xs, _FD_REL_STEP * us

        def fos_at(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
            self.evaluations += 1
            qd = dq * np.sqrt(np.maximum(xx, 0.0))[:, None]
            qdd = ddq * xx[:, None] + dq * uu[:, None]
            return evaluate_fos(self.fos, smp.t, smp.q, qd, qdd)

        f0 = self.rest_at(s)
        grid = self.grid
        n_st = grid.shape[0] - 1
        stage = np.clip(np.searchsorted(grid, s, side="right") - 1, 0, n_st - 1)
        # Stages half-way to the neighbouring samples (no other sample is closer).
        gaps = np.diff(s) / 2
        lo = np.searchsorted(grid, s - np.concatenate([[0.0], gaps]), side="left")
        hi = np.minimum(np.searchsorted(grid, s + np.concatenate([gaps, [0.0]]),
                                        side="right"), n_st + 1)
        added = 0
        probes = [(u, it.fos)]
        if extremes:
            probes += [(np.full_like(u, us), None), (np.full_like(u, -us), None)]
        for k_probe, (uu, f) in enumerate(probes):
            if f is None:
                f = fos_at(x, uu)
            low = f < target + self.band
            if not low.any():
                continue
            gx = (fos_at(x + hx, uu) - f) / hx  # (T, 4), per unit x
            gu = (fos_at(x, uu + hu) - f) / hu
            p, j = np.nonzero(low)
            X, U = x[p], uu[p]
            nx, nu = -gx[p, j], -gu[p, j]
            lam = ray_root(f[p, j], f0[p, j], -(nx * X + nu * U), target)
            ok = np.isfinite(lam)
            # Where the linearisation says that slowing down does not help, shrink along
            # the sample's own ray instead (normal: the scaled ray).
            bad = nx * X + nu * U <= 0.0
            nx = np.where(bad, X / xs**2, nx)
            nu = np.where(bad, U / us**2, nu)
            ok &= nx * X + nu * U > 0.0
            p, j, X, U, nx, nu, lam = (v[ok] for v in (p, j, X, U, nx, nu, lam))
            norm = np.hypot(nx * xs, nu * us)
            nx, nu = nx / norm, nu / norm
            beta = lam * (nx * X + nu * U)
            i = stage[p]
            # Exact on the sample's own stage: x(s) = x_i + 2 u_i (s - s_i) there.
            added += cuts.add(i, nu + 2.0 * nx * (s[p] - grid[i]), nx, beta)
            # Approximate (same linearisation) on the neighbouring stages.
            span = hi[p] - lo[p]
            k = np.repeat(lo[p], span) + concat_ranges(span)
            r = np.repeat(np.arange(p.shape[0]), span)
            other = k != i[r]
            added += cuts.add(k[other], nu[r][other], nx[r][other], beta[r][other])
            if history and self.history_s > 0 and k_probe == 0:
                added += self._history_cuts(it, cuts, p, nx, nu, lam, f[p, j] < target,
                                            stage)
        return added

    def _history_cuts(self, it: Iterate, cuts: CutSet, p: np.ndarray, nx: np.ndarray,
                      nu: np.ndarray, lam: np.ndarray, unsafe: np.ndarray,
                      stage: np.ndarray) -> int:
        """Slow the stages of an unsafe sample's look-back window by the same factor.

        The model looks back ``history_s``: the FOS at a sample may be low because of
        the motion just before it. Those stages get the sample's cut, scaled along
        their own ray ``(x_k, u_k)`` by ``min(lambda*, 1)``.
        """
        t = it.sample.t
        back = np.searchsorted(t, t - self.history_s, side="left")
        sel = unsafe & (back[p] < p)
        if not sel.any():
            return 0
        p, nx, nu, lam = p[sel], nx[sel], nu[sel], lam[sel]
        k0, k1 = stage[back[p]], stage[p]
        span = k1 - k0
        k = np.repeat(k0, span) + concat_ranges(span)
        r = np.repeat(np.arange(p.shape[0]), span)
        prof = it.profile
        # The iterate's own profile may live on another grid (the initial one): use
        # its state at the stage's path position.
        s_k = self.grid[k]
        _, sd_k, sdd_k = prof.evaluate(np.interp(s_k, prof.gridpoints, prof.times))
        zk = nx[r] * sd_k**2 + nu[r] * sdd_k
        keep = zk > 0
        return cuts.add(k[keep], nu[r][keep], nx[r][keep],
                        (np.minimum(lam[r], 1.0) * zk)[keep])
