"""FOS-constrained re-timing along a fixed path: TOPP-RA with FOS cuts (cutting planes).

The geometric path ``q(s)`` stays as it is; only the time law ``s(t)`` changes. In
TOPP-RA's variables at a path position ``s`` -- ``x = sd^2`` and ``u = sdd`` -- the
joint motion is ``qd = q'(s) sqrt(x)``, ``qdd = q''(s) x + q'(s) u``, and the TCP
acceleration is *linear* in ``(x, u)``. A predicted FOS at a sample is therefore a
function ``F(x, u)`` of two numbers (plus, through Model 2, of the recent past). The
safe set ``{F >= F*}`` contains the origin (the package held still, checked before) and
is, for the loads-driven models of the paper, star-shaped around it. It is
approximated from outside by linear *cuts* ``n_x x + n_u u <= beta`` added to TOPP-RA
as a per-stage second-order constraint, re-linearised along the iterations (Kelley's
cutting-plane method on TOPP-RA's stage LPs):

1. Start from the time-optimal trajectory (joint limits only) and predict the FOS on
   its output samples (every ``dt``, the same samples that are returned).
2. For every sample and edge with ``F < F* + band``: the gradient ``g = dF/d(x, u)`` by
   two forward differences (one model call each, perturbing every sample at once), the
   FOS at rest ``F_0`` in the same pose, and the root ``lambda*`` of ``F(lambda z) =
   F* + margin`` on the ray from rest ``z = 0`` through the sample's ``z = (x, u)``,
   from the model ``1/F(lambda z) - 1/F_0 = c lambda^p`` fitted to ``F_0``, ``F(z)``
   and the directional derivative ``g . z`` (exact for ``p = 1``, loads linear in the
   acceleration, and for ``p = 2``, the analytic test models). The cut is the tangent
   ``-g . z' <= -g . (lambda* z)``: the level line through the estimated boundary
   point. It contains the origin, so TOPP-RA stays feasible (rest to rest is always
   possible). The cut is put on the TOPP-RA stage whose interval holds the sample
   (exactly: ``x = x_i + 2 u_i (s - s_i)`` inside the interval) and, approximately, on
   the neighbouring stages up to half-way to the next sample, so that a stage between
   two output samples is constrained too; with a model that looks back ``history_s``,
   also on the stages of that window (scaled along their own ray). On the first
   iteration every sample is also probed at full acceleration and full braking,
   ``(x, +-max|sdd|)``: the switching points of a bang-bang law move when it slows
   down, and a stage that cruises now may brake in the next iterate. Cuts with nearly
   parallel normals are merged per stage (the tightest kept, :class:`_Cuts`).
3. Re-run TOPP-RA with all cuts so far, round to ``dt``, check the joint limits
   densely (1 kHz and every output sample, with the uniform slow-down of
   :func:`~fosplan.planning.timing.time_optimal` if a limit is exceeded between grid
   points), predict the FOS again. Stop when every sample and edge has ``F >= F*``.
4. *Relaxation*: cuts placed on the way can be conservative (they were linearised far
   from the boundary, or spread over a look-back window). While more than
   ``relax_slack`` of the samples of the feasible law have no active constraint (no
   joint near a limit, FOS clearly above the target), the cuts are rebuilt from scratch
   at it (their roots now lie at or beyond it) and TOPP-RA re-run with a few
   corrections; the faster law is kept only if it is feasible too (at most
   ``relax_rounds`` times).

Guarantee: a SUCCESS result's FOS is the model's prediction on the returned samples
(not on the grid) and is >= ``threshold`` at every sample and edge; its joint velocity
and acceleration pass the dense check and the returned :class:`Trajectory` is checked
against the limits at every sample. Otherwise the status says why.
"""

from __future__ import annotations

import enum
import functools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fosplan.core._checks import check_positive, readonly
from fosplan.core.constants import PAPER_FOS_THRESHOLD
from fosplan.core.limits import JointLimits
from fosplan.core.trajectory import Trajectory
from fosplan.errors import JointLimitError, ShapeError, ValidationError
from fosplan.planning.fos import N_EDGES, FOSFunction, evaluate_fos, history_of, rest_fos
from fosplan.planning.timing import (
    DEFAULT_CHECK_RATE_HZ,
    GeometricPath,
    PathProfile,
    PathSample,
    TimingResult,
    check_limits,
    sample_profile,
    time_optimal,
)

__all__ = [
    "DEFAULT_MAX_DURATION_S",
    "RefineStatus",
    "RefinementOutcome",
    "RetimeIteration",
    "RetimeResult",
    "retime",
]

logger = logging.getLogger(__name__)

#: Longest refined time law, s (the slowest shipped conservative scaling, ×0.1 of τ4,
#: takes 5.5 s; a law 10 times longer is a crawl, not a transport).
DEFAULT_MAX_DURATION_S = 60.0

#: Relative finite-difference step on x = sd^2 and u = sdd (of their largest |value|).
_FD_REL_STEP = 1e-4
#: Range of the exponent p of the ray model 1/F - 1/F_0 = c lambda^p.
_P_RANGE = (0.5, 4.0)
#: Range of the ray root lambda* (a cut never asks for more than 1/0.02 slow-down in
#: one step, nor places a boundary beyond twice the current point).
_LAMBDA_RANGE = (0.02, 2.0)
#: Shrink factor of a cut whose linearisation is useless (FOS not falling with speed).
_FALLBACK_LAMBDA = 0.7
#: Correction iterations of one relaxation round.
_RELAX_CORRECTIONS = 4
#: A sample is limit-active when some joint is at this fraction of a limit.
_ACTIVE_RATIO = 0.97
#: ... and FOS-active when its FOS is within this of the cut target.
_ACTIVE_FOS = 0.02
#: Path positions at which the FOS at rest is evaluated (interpolated in between).
_REST_POINTS = 101


class RefineStatus(enum.Enum):
    """Outcome of an FOS refinement (:func:`retime`, :func:`~fosplan.planning.sqp.sqp`)."""

    #: FOS >= threshold at every output sample and edge, joint limits respected.
    SUCCESS = "success"
    #: The package cannot be held even at rest somewhere the refinement must pass.
    INFEASIBLE = "infeasible"
    #: The iterations ran out (or the solver failed) before FOS >= threshold.
    NOT_CONVERGED = "not_converged"


@dataclass(frozen=True)
class RetimeIteration:
    """One iteration of :func:`retime`.

    Attributes
    ----------
    duration_s : float
        Duration of the iterate, s.
    min_fos : float
        Smallest predicted FOS over its samples and edges.
    cuts : int
        FOS cuts in TOPP-RA when the iterate was computed.
    phase : str
        ``"initial"``, ``"cut"`` or ``"relax"``.
    """

    duration_s: float
    min_fos: float
    cuts: int
    phase: str


class RefinementOutcome:
    """Checks and properties shared by the results of both refinements (no fields).

    Subclasses are frozen dataclasses with ``status`` (:class:`RefineStatus`) and
    ``trajectory`` (Trajectory or None).
    """

    status: RefineStatus
    trajectory: Trajectory | None

    def __post_init__(self) -> None:
        if not isinstance(self.status, RefineStatus):
            raise ValidationError(
                f"status = {self.status!r} must be one of {[s.name for s in RefineStatus]}")
        if self.status is RefineStatus.SUCCESS and self.trajectory is None:
            raise ValidationError(f"a successful {type(self).__name__} needs a trajectory")

    @property
    def success(self) -> bool:
        """True when the FOS constraint is met."""
        return self.status is RefineStatus.SUCCESS

    @property
    def duration_s(self) -> float:
        """Duration of the trajectory, s (NaN without one)."""
        return math.nan if self.trajectory is None else self.trajectory.duration


@dataclass(frozen=True, eq=False)
class RetimeResult(RefinementOutcome):
    """Result of :func:`retime`.

    Attributes
    ----------
    status : RefineStatus
    reason : str
        What happened, with the numbers.
    trajectory : Trajectory or None
        SUCCESS: samples every ``dt``, at rest at both ends, checked against the limits,
        with the predicted FOS (T, 4) attached. NOT_CONVERGED: the best iterate (for
        inspection; its FOS is below the threshold somewhere). None when infeasible.
    profile : PathProfile or None
        The time law of ``trajectory``.
    min_fos : float
        Smallest FOS of ``trajectory`` over samples and edges (NaN without one).
    iterations : int
        TOPP-RA solves after the initial trajectory (cut and relax iterations).
    fos_evaluations : int
        Calls of the FOS function.
    history : tuple of RetimeIteration
        Every iterate, in order.
    compute_time_s : float
        Wall time, s.
    """

    status: RefineStatus
    reason: str
    trajectory: Trajectory | None
    profile: PathProfile | None
    min_fos: float
    iterations: int
    fos_evaluations: int
    history: tuple[RetimeIteration, ...] = ()
    compute_time_s: float = 0.0



# ------------------------------------------------------------------ toppra pieces


@functools.cache
def _toppra() -> Any:
    """Import toppra lazily (it imports matplotlib) and define the constraint classes."""
    import toppra.algorithm
    import toppra.constraint
    from toppra.constraint import DiscretizationType, LinearConstraint

    class FixedConstraint(LinearConstraint):
        """A linear constraint whose (already discretised) parameters are given."""

        def __init__(self, params: tuple[Any, ...], identical: bool, scheme: Any) -> None:
            super().__init__()
            self._params = params
            self.identical = identical
            self.set_discretization_type(scheme)

        def compute_constraint_params(self, path: Any, gridpoints: Any, *args: Any,
                                      **kwargs: Any) -> tuple[Any, ...]:
            return self._params

    class CutConstraint(LinearConstraint):
        """FOS cuts ``a_i u + b_i x <= beta_i`` per stage (collocation)."""

        def __init__(self, a: np.ndarray, b: np.ndarray, beta: np.ndarray) -> None:
            super().__init__()
            self._a, self._b, self._c = a, b, -beta
            k = a.shape[1]
            self._F = np.eye(k)
            self._g = np.zeros(k)
            self.identical = True
            self.set_discretization_type(DiscretizationType.Collocation)

        def compute_constraint_params(self, path: Any, gridpoints: Any, *args: Any,
                                      **kwargs: Any) -> tuple[Any, ...]:
            return self._a, self._b, self._c, self._F, self._g, None, None

    return toppra, FixedConstraint, CutConstraint


class _Cuts:
    """Per-stage FOS cuts ``a u + b x <= beta`` (``beta > 0``: every cut contains rest).

    Redundant cuts are pruned per stage by the direction of their normal: of the cuts
    whose normal ``(b xs, a us)`` (x and u scaled by their typical magnitudes) falls in
    one of ``sectors`` equal angular sectors, only the tightest (smallest ``beta`` per
    unit normal) is kept. The kept cuts approximate the intersection of all of them
    (the polar of the convex hull of the points ``normal / beta``) by at most
    ``sectors`` rows per stage, which keeps TOPP-RA's stage LPs small.
    """

    def __init__(self, n_stages: int, sectors: int, xs: float, us: float) -> None:
        self.n_stages = n_stages
        self.sectors = sectors
        self.xs, self.us = xs, us
        self._rows = np.zeros((0, 4))  # (stage, a, b, beta)

    def add(self, stage: np.ndarray, a: np.ndarray, b: np.ndarray, beta: np.ndarray) -> int:
        """Add cuts (arrays of equal length); returns how many were given."""
        if stage.size == 0:
            return 0
        self._rows = self._prune(np.vstack([self._rows,
                                            np.column_stack([stage, a, b, beta])]))
        return int(stage.size)

    def _prune(self, rows: np.ndarray) -> np.ndarray:
        stage = rows[:, 0].astype(np.int64)
        na, nb = rows[:, 1] * self.us, rows[:, 2] * self.xs
        norm = np.hypot(na, nb)
        ok = norm > 0
        rows, stage, na, nb, norm = rows[ok], stage[ok], na[ok], nb[ok], norm[ok]
        rel = rows[:, 3] / norm  # beta per unit scaled normal (distance of the line)
        sector = np.floor((np.arctan2(na, nb) + np.pi) / (2 * np.pi) * self.sectors)
        sector = np.minimum(sector.astype(np.int64), self.sectors - 1)
        key = stage * self.sectors + sector
        order = np.lexsort((rel, key))
        key = key[order]
        first = np.concatenate([[True], key[1:] != key[:-1]])
        return rows[order][first]

    @property
    def count(self) -> int:
        """Cuts held after pruning."""
        return int(self._rows.shape[0])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``a, b, beta`` of shape (n_stages + 1, k); padding rows read ``0 <= 1``."""
        rows = self._rows
        stage = rows[:, 0].astype(np.int64)
        order = np.argsort(stage, kind="stable")
        rows, stage = rows[order], stage[order]
        rank = np.arange(stage.shape[0]) - np.searchsorted(stage, stage, side="left")
        k = int(rank.max()) + 1 if rank.size else 1
        a = np.zeros((self.n_stages + 1, k))
        b = np.zeros((self.n_stages + 1, k))
        beta = np.ones((self.n_stages + 1, k))
        a[stage, rank], b[stage, rank], beta[stage, rank] = rows[:, 1], rows[:, 2], rows[:, 3]
        return a, b, beta


@dataclass
class _Iterate:
    """A timed candidate: profile, output samples, FOS (internal)."""

    profile: PathProfile
    sample: PathSample
    fos: np.ndarray
    trajectory: Trajectory | None = None
    min_fos: float = field(init=False)

    def __post_init__(self) -> None:
        self.min_fos = float(self.fos.min())

    @property
    def duration(self) -> float:
        return float(self.sample.t[-1])


class _Retimer:
    """State of one :func:`retime` call (internal)."""

    def __init__(self, path: GeometricPath, limits: JointLimits, fos: FOSFunction,
                 grid: np.ndarray, *, dt: float, threshold: float, margin: float,
                 band: float, history_s: float, check_rate_hz: float, rtol: float,
                 max_repairs: int, sectors: int, xs: float, us: float,
                 max_duration_s: float = math.inf) -> None:
        self.path, self.limits, self.fos = path, limits, fos
        self.max_duration_s = max_duration_s
        self.grid = grid
        self.dt, self.threshold, self.margin, self.band = dt, threshold, margin, band
        self.history_s = history_s
        self.check_rate_hz, self.rtol, self.max_repairs = check_rate_hz, rtol, max_repairs
        self.sectors = sectors
        self.xs, self.us = xs, us  # typical |x| (1/s^2) and |u| (1/s^2) of the path
        self.evaluations = 0
        self.solves = 0
        toppra, Fixed, _ = _toppra()
        base = [
            toppra.constraint.JointVelocityConstraint(
                np.column_stack([-limits.velocity, limits.velocity])),
            toppra.constraint.JointAccelerationConstraint(
                np.column_stack([-limits.acceleration, limits.acceleration]),
                discretization_scheme=toppra.constraint.DiscretizationType.Interpolation),
        ]
        # The joint-limit constraints do not change between solves: discretise once.
        self.base = [Fixed(c.compute_constraint_params(path, grid), c.identical,
                           c.get_discretization_type()) for c in base]
        s_rest = np.linspace(grid[0], grid[-1], _REST_POINTS)
        self.s_rest = s_rest
        # One model call for all poses (a stationary trajectory from the path start).
        self.f_rest = rest_fos(fos, path(s_rest, 0), path(s_rest[:1], 0)[0],
                               batch=True)  # (R, 4)
        self.evaluations += 1

    def slack_fraction(self, it: _Iterate, target: float) -> float:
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

    def new_cuts(self) -> _Cuts:
        return _Cuts(self.grid.shape[0] - 1, self.sectors, self.xs, self.us)

    # ------------------------------------------------------------ evaluation

    def evaluate(self, sample: PathSample) -> np.ndarray:
        self.evaluations += 1
        return evaluate_fos(self.fos, sample.t, sample.q, sample.qd, sample.qdd)

    def rest_at(self, s: np.ndarray) -> np.ndarray:
        """FOS at rest (K, 4) at path positions ``s``, interpolated."""
        return np.column_stack([np.interp(s, self.s_rest, self.f_rest[:, j])
                                for j in range(self.f_rest.shape[1])])

    def timed(self, raw: PathProfile) -> _Iterate | str:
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
        c = 1.0
        for _ in range(self.max_repairs + 1):
            n_steps = max(1, math.ceil(c * t_raw / self.dt - 1e-9))
            profile = raw.time_scaled(n_steps * self.dt / t_raw)
            times = np.arange(n_steps + 1) * self.dt
            times[-1] = profile.duration
            check = check_limits(self.path, profile, self.limits, rate_hz=self.check_rate_hz,
                                 times=times)
            if check.passes(self.rtol):
                break
            c = (n_steps * self.dt / t_raw) * check.time_scale_needed * (1.0 + 1e-9)
        else:
            return (f"the dense limit check still exceeds the limits by a ratio "
                    f"{check.worst_ratio:.6g} after {self.max_repairs} slow-downs")
        sample = sample_profile(self.path, profile, times)
        return _Iterate(profile, sample, self.evaluate(sample))

    def solve(self, cuts: _Cuts) -> PathProfile | str:
        """TOPP-RA with the joint limits and ``cuts``; a profile or why it failed."""
        toppra, _, Cut = _toppra()
        self.solves += 1
        constraints = list(self.base)
        if cuts.count:
            constraints.append(Cut(*cuts.arrays()))
        instance = toppra.algorithm.TOPPRA(constraints, self.path, gridpoints=self.grid,
                                           solver_wrapper="seidel",
                                           parametrizer="ParametrizeConstAccel")
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        code = instance.problem_data.return_code
        if code is not toppra.algorithm.ParameterizationReturnCode.Ok:
            return f"toppra returned {code.name} with {cuts.count} FOS cuts"
        sd = np.asarray(sd, dtype=np.float64)
        if not np.isfinite(sd).all():
            return "toppra returned non-finite path velocities"
        sd = np.maximum(sd, 0.0)
        sd[0] = sd[-1] = 0.0
        try:
            return PathProfile(self.grid, sd)
        except ValidationError as exc:
            return f"toppra's velocities are unusable: {exc}"

    # ------------------------------------------------------------ cuts

    def add_cuts(self, it: _Iterate, cuts: _Cuts, *, target: float,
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
            lam = _ray_root(f[p, j], f0[p, j], -(nx * X + nu * U), target)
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
            k = np.repeat(lo[p], span) + _ranges(span)
            r = np.repeat(np.arange(p.shape[0]), span)
            other = k != i[r]
            added += cuts.add(k[other], nu[r][other], nx[r][other], beta[r][other])
            if history and self.history_s > 0 and k_probe == 0:
                added += self._history_cuts(it, cuts, p, nx, nu, lam, f[p, j] < target,
                                            stage)
        return added

    def _history_cuts(self, it: _Iterate, cuts: _Cuts, p: np.ndarray, nx: np.ndarray,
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
        k = np.repeat(k0, span) + _ranges(span)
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


def _ranges(counts: np.ndarray) -> np.ndarray:
    """``concatenate([arange(c) for c in counts])``, vectorised."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ends = np.cumsum(counts)
    return np.arange(total) - np.repeat(ends - counts, counts)


def _ray_root(f1: np.ndarray, f0: np.ndarray, slope: np.ndarray,
              target: float) -> np.ndarray:
    """Root ``lambda*`` of ``F(lambda z) = target`` on the ray from rest through ``z``.

    Model ``1/F(lambda z) - 1/F_0 = c lambda^p`` matched to ``F(0) = f0``, ``F(z) = f1``
    and ``dF/dlambda (1) = slope`` (arrays of one shape). NaN where no cut is needed
    (the model's boundary lies beyond ``_LAMBDA_RANGE`` and the sample is safe).
    """
    lo, hi = _LAMBDA_RANGE
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        psi1 = 1.0 / f1 - 1.0 / f0
        dpsi1 = -slope / f1**2
        p = np.clip(dpsi1 / psi1, *_P_RANGE)
        lam = ((1.0 / target - 1.0 / f0) / psi1) ** (1.0 / p)
    # The FOS hardly falls with speed along the ray: a plain shrink when unsafe.
    flat = ~((psi1 > 1e-12) & (dpsi1 > 0.0))
    lam = np.where(flat, np.where(f1 < target, _FALLBACK_LAMBDA, np.nan), lam)
    lam = np.where(~flat & (lam >= hi) & (f1 >= target), np.nan, lam)
    # Cannot be held at rest here (with the margin): stop almost.
    lam = np.where(f0 <= target, lo, lam)
    return np.clip(lam, lo, hi)


def retime(
    path: GeometricPath,
    limits: JointLimits,
    fos: FOSFunction,
    *,
    threshold: float = PAPER_FOS_THRESHOLD,
    initial: TimingResult | None = None,
    initial_fos: np.ndarray | None = None,
    margin: float = 0.002,
    band: float = 0.05,
    max_iterations: int = 20,
    relax_rounds: int = 2,
    relax_slack: float = 0.05,
    grid_points: int | None = None,
    cut_sectors: int = 2048,
    check_rate_hz: float = DEFAULT_CHECK_RATE_HZ,
    rtol: float = 1e-6,
    max_repairs: int = 5,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
) -> RetimeResult:
    """Slow the time-optimal traversal of ``path`` down where the predicted FOS is too low.

    See the module docstring for the method. The path is not changed.

    Parameters
    ----------
    path : GeometricPath
        Joint path over ``s`` in [0, 1] (a :class:`~fosplan.planning.paths.JointPath`).
    limits : JointLimits
        Joint velocity (rad/s) and acceleration (rad/s^2) limits.
    fos : FOSFunction
        Predicted FOS (T, 4) of a joint trajectory.
    threshold : float, default 1.06
        Smallest FOS allowed at any sample and edge.
    initial : TimingResult, optional
        The time-optimal timing of ``path`` under ``limits`` (its grid, ``dt`` and
        samples are reused); computed with :func:`time_optimal` when omitted.
    initial_fos : ndarray, shape (T, 4), optional
        The FOS already predicted on ``initial``'s samples (saves one model call).
    margin : float, default 0.002
        Cuts aim at ``threshold + margin`` (absorbs the linearisation error, FOS).
    band : float, default 0.05
        Samples with FOS below ``threshold + margin + band`` get cuts (FOS).
    max_iterations : int, default 20
        Largest number of cut iterations (TOPP-RA solves) before giving up.
    relax_rounds : int, default 2
        Relaxation attempts once feasible (0: none).
    relax_slack : float, default 0.05
        Relax only while more than this fraction (in [0, 1]) of the samples has no
        active constraint.
    grid_points : int, optional
        TOPP-RA grid points, uniform in ``s`` (>= 3). Default: the grid of ``initial``.
    cut_sectors : int, default 2048
        Angular sectors of the cut pruning: per TOPP-RA stage, of the cuts whose normals
        fall in one sector only the tightest is kept (with many sectors only nearly
        parallel cuts merge).
    check_rate_hz, rtol, max_repairs
        The dense limit check, as in :func:`time_optimal`.
    max_duration_s : float, default ``DEFAULT_MAX_DURATION_S``
        Longest time law accepted, s: a longer one (the FOS cuts crawl where the
        package is held with almost no margin) ends the refinement NOT_CONVERGED with
        the slowest path position, instead of being sampled (its samples grow with it).

    Returns
    -------
    RetimeResult
        SUCCESS, INFEASIBLE (the package cannot be held at rest at some path position,
        so no slow-down can help) or NOT_CONVERGED (with the best iterate).

    Raises
    ------
    ValidationError
        Bad settings, a broken FOS function (wrong shape, NaN), an ``initial`` that
        did not succeed.
    """
    t_start = time.perf_counter()
    threshold = check_positive("threshold", threshold, unit="(FOS)")
    margin = check_positive("margin", margin, unit="(FOS)", strict=False)
    band = check_positive("band", band, unit="(FOS)", strict=False)
    relax_slack = check_positive("relax_slack", relax_slack, unit="(fraction)", strict=False)
    max_duration_s = check_positive("max_duration_s", max_duration_s, unit="s")
    if relax_slack > 1.0:
        raise ValidationError.out_of_range("relax_slack", relax_slack, lower=0.0, upper=1.0)
    for name, value, low in (("max_iterations", max_iterations, 1),
                             ("relax_rounds", relax_rounds, 0),
                             ("cut_sectors", cut_sectors, 4),
                             ("max_repairs", max_repairs, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValidationError(f"{name} = {value!r} must be an integer >= {low}")
    if not callable(fos):
        raise ValidationError(f"fos = {fos!r} is not callable as fos(t, q, qd, qdd)")
    if initial is None:
        initial = time_optimal(path, limits, check_rate_hz=check_rate_hz, rtol=rtol,
                               max_repairs=max_repairs)
    if not isinstance(initial, TimingResult):
        raise ValidationError(f"initial = {initial!r} must be a TimingResult")
    if not initial.success or initial.profile is None or initial.sample is None:
        raise ValidationError(f"initial timing did not succeed: {initial.reason}")

    if grid_points is None:
        grid = np.asarray(initial.profile.gridpoints)
    else:
        if isinstance(grid_points, bool) or not isinstance(grid_points, int) or grid_points < 3:
            raise ValidationError(f"grid_points = {grid_points!r} must be an integer >= 3")
        s0, s1 = (float(v) for v in path.path_interval)
        grid = np.linspace(s0, s1, grid_points)
    r = _Retimer(path, limits, fos, grid, dt=initial.dt, threshold=threshold, margin=margin,
                 band=band, history_s=history_of(fos), check_rate_hz=check_rate_hz,
                 rtol=rtol, max_repairs=max_repairs, sectors=cut_sectors,
                 xs=max(float(np.max(initial.sample.sd**2)), 1e-9),
                 us=max(float(np.max(np.abs(initial.sample.sdd))), 1e-9),
                 max_duration_s=max_duration_s)
    history: list[RetimeIteration] = []

    def done(status: RefineStatus, reason: str, best: _Iterate | None) -> RetimeResult:
        traj = None
        if best is not None:
            traj = (_to_trajectory(best, limits) if best.trajectory is None
                    else best.trajectory.with_fos(readonly(best.fos)))
            if traj is None and status is RefineStatus.SUCCESS:
                status, reason = (RefineStatus.NOT_CONVERGED,
                                  "the output samples exceed the joint limits")
        level = logging.DEBUG if status is RefineStatus.SUCCESS else logging.INFO
        logger.log(level, "retime: %s: %s", status.value, reason)
        return RetimeResult(status, reason, traj, None if best is None else best.profile,
                            math.nan if best is None else best.min_fos, r.solves,
                            r.evaluations, tuple(history), time.perf_counter() - t_start)

    rest_min = float(r.f_rest.min())
    if rest_min < threshold:
        k, j = np.unravel_index(int(np.argmin(r.f_rest)), r.f_rest.shape)
        return done(RefineStatus.INFEASIBLE,
                    f"the package cannot be held even at rest at path position s = "
                    f"{r.s_rest[k]:.3g}: FOS {r.f_rest[k, j]:.4g} < {threshold:g} on edge "
                    f"{j + 1}; slowing down cannot help", None)

    if initial_fos is None:
        first_fos = r.evaluate(initial.sample)
    else:
        first_fos = np.array(initial_fos, dtype=np.float64)
        if first_fos.shape != (initial.sample.t.shape[0], N_EDGES):
            raise ShapeError.expected("initial_fos", first_fos.shape,
                                      f"({initial.sample.t.shape[0]}, {N_EDGES})")
    first = _Iterate(initial.profile, initial.sample, first_fos, initial.trajectory)
    history.append(RetimeIteration(first.duration, first.min_fos, 0, "initial"))
    if first.min_fos >= threshold:
        return done(RefineStatus.SUCCESS,
                    f"the time-optimal trajectory already has FOS >= {threshold:g} "
                    f"(min {first.min_fos:.4g})", first)

    target = threshold + margin
    cuts = r.new_cuts()
    current, best_bad, feasible = first, first, None
    for k in range(max_iterations):
        r.add_cuts(current, cuts, target=target, extremes=k == 0)
        raw = r.solve(cuts)
        if isinstance(raw, str):
            return done(RefineStatus.NOT_CONVERGED, f"TOPP-RA failed: {raw}", best_bad)
        nxt = r.timed(raw)
        if isinstance(nxt, str):
            return done(RefineStatus.NOT_CONVERGED, nxt, best_bad)
        history.append(RetimeIteration(nxt.duration, nxt.min_fos, cuts.count, "cut"))
        logger.debug("retime iteration %d: %.4f s, min FOS %.5f, %d cuts", r.solves,
                     nxt.duration, nxt.min_fos, cuts.count)
        current = nxt
        if nxt.min_fos >= threshold:
            feasible = nxt
            break
        if nxt.min_fos > best_bad.min_fos:
            best_bad = nxt
    if feasible is None:
        return done(RefineStatus.NOT_CONVERGED,
                    f"refinement did not reach FOS >= {threshold:g} within {max_iterations} "
                    f"TOPP-RA iteration(s) (best min FOS {best_bad.min_fos:.4g})", best_bad)

    # Relaxation: while the feasible law has samples at which neither a joint limit
    # nor the FOS is active (it could go faster there), rebuild the cuts at it and keep
    # a faster feasible law.
    for _ in range(relax_rounds):
        slack = r.slack_fraction(feasible, target)
        if slack <= relax_slack:
            break
        logger.debug("retime: %.1f %% of the samples have slack; relaxing", 100 * slack)
        fresh = r.new_cuts()
        r.add_cuts(feasible, fresh, target=target, extremes=True, history=False)
        cand: _Iterate | str = feasible
        for _ in range(_RELAX_CORRECTIONS + 1):
            raw = r.solve(fresh)
            cand = r.timed(raw) if not isinstance(raw, str) else raw
            if isinstance(cand, str):
                break
            history.append(RetimeIteration(cand.duration, cand.min_fos, fresh.count, "relax"))
            if cand.min_fos >= threshold:
                break
            r.add_cuts(cand, fresh, target=target, history=False)
        if (isinstance(cand, str) or cand.min_fos < threshold
                or cand.duration >= feasible.duration - 0.5 * r.dt):
            break
        feasible = cand
    return done(RefineStatus.SUCCESS,
                f"FOS >= {threshold:g} at every sample and edge (min {feasible.min_fos:.4g}) "
                f"after {r.solves} TOPP-RA solves with FOS cuts: {feasible.duration:.4f} s "
                f"(time-optimal {first.duration:.4f} s, min FOS {first.min_fos:.4g})", feasible)


def _to_trajectory(it: _Iterate, limits: JointLimits) -> Trajectory | None:
    """The samples of ``it`` as a Trajectory checked against ``limits`` (None if they fail)."""
    smp = it.sample
    try:
        return Trajectory(smp.t, smp.q, smp.qd, smp.qdd, readonly(it.fos), limits)
    except JointLimitError as exc:  # the dense check passed; kept as a result anyway
        logger.warning("retime: output samples exceed the limits: %s", exc)
        return None
