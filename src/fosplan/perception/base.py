"""The base class of every curvature estimator, and the strip pipeline of Eq. 1.

This module owns the extension point of :mod:`fosplan.perception`:

* :class:`CurvatureEstimator` -- the abstract base class of all curvature
  estimators. It carries the scikit-learn parameter protocol (``get_params``,
  ``set_params``, a ``repr`` of the changed parameters) and the template methods
  :meth:`~CurvatureEstimator.estimate` / :meth:`~CurvatureEstimator.estimate_many`,
  which validate the parameters, the strip geometry, the grasp frames and the clouds,
  drop rows with non-finite coordinates and express every cloud in its grasp frame
  (:class:`LocalCloud`) before handing the frames to
  :meth:`~CurvatureEstimator._estimate_frames`.
* The default :meth:`~CurvatureEstimator._estimate_frames` is Eq. 1 on strips: it
  cuts the four strips of :class:`~fosplan.perception.grasp.StripGeometry`, assigns
  the statuses that need no fit, fits one line per strip through the abstract
  :meth:`~CurvatureEstimator._fit_line` (returning a :class:`LineFit`) and turns the
  slope ``k`` into ``θ_j = arctan(-k)`` with its delta-method standard error.
* :func:`line_fit_on_inliers` -- the least-squares refit a line fit usually ends with.

A strip estimator implements only :meth:`~CurvatureEstimator._fit_line`
(:class:`~fosplan.perception.strip.RobustStripEstimator`); an estimator that
evaluates Eq. 1 another way overrides :meth:`~CurvatureEstimator._estimate_frames`
(:class:`~fosplan.perception.surface.SurfaceFitEstimator`).
"""

from __future__ import annotations

import abc
import inspect
import logging
import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np

from fosplan.errors import ShapeError, ValidationError
from fosplan.perception import robust
from fosplan.perception.grasp import N_EDGES, GraspFrame, StripGeometry, as_grasp_frame
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature, EdgeStatus

__all__ = ["CurvatureEstimator", "LineFit", "LocalCloud", "line_fit_on_inliers"]

logger = logging.getLogger(__name__)


class LineFit(NamedTuple):
    """Result of the line fit of one strip, ``h = intercept + slope * w``."""

    slope: float
    """``dh/dw`` (dimensionless, m per m)."""
    slope_stderr: float
    """Standard error of ``slope``."""
    intercept: float
    """``h`` at ``w = 0``, m."""
    inliers: np.ndarray
    """Bool mask, shape (n,): the samples the final fit used."""
    converged: bool = True
    """False when the solver failed; the edge then gets status FIT_FAILED."""


def line_fit_on_inliers(w: np.ndarray, h: np.ndarray, inliers: np.ndarray) -> LineFit:
    """Least-squares refit of one strip on ``inliers``, with the classical standard error.

    Parameters
    ----------
    w, h : ndarray, shape (n,)
        Along-edge and vertical coordinates, m.
    inliers : ndarray of bool, shape (n,)
        Samples to use.

    Returns
    -------
    LineFit
        NaN slope if fewer than 3 inliers or no spread in ``w``.
    """
    f = robust.ols_line_fit(w[None, :], h[None, :], inliers[None, :])
    return LineFit(float(f.slope[0]), float(f.slope_stderr[0]), float(f.intercept[0]), inliers)


def _as_cloud(field: str, points: object) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{field} is not numeric: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ShapeError.expected(field, pts.shape, "(N, 3)")
    return pts


class LocalCloud(NamedTuple):
    """One frame's cloud in grasp coordinates, as the estimators receive it."""

    name: str
    """Name of the cloud in error messages: ``"points"``, or ``"clouds[i]"`` in a batch."""
    points: np.ndarray
    """Finite points in grasp coordinates, shape (N, 3), m; z up, away from the package."""
    n_dropped: int
    """Rows of the input cloud dropped because a coordinate was NaN or infinite."""


def _to_grasp_frame(name: str, points: object, grasp: GraspFrame) -> LocalCloud:
    """Validate one cloud, drop its non-finite rows and express it in ``grasp``."""
    pts = _as_cloud(name, points)
    finite = np.isfinite(pts).all(axis=1)
    n_drop = int(pts.shape[0] - np.count_nonzero(finite))
    if n_drop:
        pts = pts[finite]
        logger.debug("%s: dropped %d rows with non-finite coordinates", name, n_drop)
    return LocalCloud(name, grasp.to_local(pts), n_drop)


class _Pending(NamedTuple):
    frame: int
    edge: int
    w: np.ndarray
    h: np.ndarray


class CurvatureEstimator(abc.ABC):
    """Base class of every curvature estimator: parameters, input checks and Eq. 1 on strips.

    :meth:`estimate` and :meth:`estimate_many` are template methods: they validate
    the parameters (:meth:`_validate_params`), the strip geometry and the grasp
    frames, validate each cloud, drop rows with NaN or infinite coordinates (counted
    in :attr:`CurvatureEstimate.n_dropped`) and express the points in the grasp
    frame, then call :meth:`_estimate_frames`. Its default cuts the four strips of
    :class:`StripGeometry` and assigns the status of each edge; strip estimators
    implement only :meth:`_fit_line` (and may override :meth:`_fit_lines` to fit many
    strips in one vectorised call). An estimator that does not fit strips overrides
    :meth:`_estimate_frames` and :meth:`_validate_params` and stores its own
    parameters in its ``__init__``.

    Parameters are keyword-only, stored unchanged by ``__init__`` and validated at
    each estimate (scikit-learn convention), so :func:`sklearn.base.clone` works.

    Parameters
    ----------
    min_points : int, default 8
        Minimum number of strip points, and of inliers, for an angle (>= 3, so that
        the slope has a standard error). Marker clouds with a handful of markers per
        edge need a smaller value, e.g. 3 to 5.
    min_span_fraction : float, default 0.25
        The points (and inliers) must span at least this fraction of the strip
        length ``d_f - d_c`` along ``v_j``; otherwise the edge is DEGENERATE. In (0, 1].
    min_inlier_fraction : float, default 0.5
        A fit that keeps less than this fraction of the strip is TOO_FEW_INLIERS
        (a consensus of a minority is more likely a foreign surface). In (0, 1].
    wrong_side_tol : float, default 0.02
        Height above the grasp plane, m (>= 0). A strip with more than half of its
        points higher than this is WRONG_SIDE; a cloud lying entirely above it raises
        ValidationError. 20 mm is well above what an edge that curls up reaches near
        the cup.
    """

    def __init__(
        self,
        *,
        min_points: int = 8,
        min_span_fraction: float = 0.25,
        min_inlier_fraction: float = 0.5,
        wrong_side_tol: float = 0.02,
    ) -> None:
        self.min_points = min_points
        self.min_span_fraction = min_span_fraction
        self.min_inlier_fraction = min_inlier_fraction
        self.wrong_side_tol = wrong_side_tol

    # -- scikit-learn parameter protocol (without importing scikit-learn) -----------

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return sorted(p.name for p in sig.parameters.values() if p.kind is p.KEYWORD_ONLY)

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters by name (scikit-learn protocol; ``deep`` is unused)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> CurvatureEstimator:
        """Set constructor parameters by name; they are validated at the next estimate."""
        valid = self._param_names()
        for name, value in params.items():
            if name not in valid:
                raise ValidationError(
                    f"{name!r} is not a parameter of {type(self).__name__}; valid: {valid}"
                )
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        sig = inspect.signature(type(self).__init__)
        changed = []
        for name in self._param_names():
            value, default = getattr(self, name), sig.parameters[name].default
            if not (value is default or (type(value) is type(default) and value == default)):
                changed.append(f"{name}={value!r}")
        return f"{type(self).__name__}({', '.join(changed)})"

    # -- extension point -------------------------------------------------------------

    @abc.abstractmethod
    def _fit_line(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        """Fit ``h = intercept + slope * w`` to one strip.

        Parameters
        ----------
        w : ndarray, shape (n,)
            Along-edge coordinate ``p . v_j`` of the strip points, m, in
            ``[d_c, d_f]``; ``n >= min_points`` and the points span at least
            ``min_span_fraction`` of the strip.
        h : ndarray, shape (n,)
            Vertical coordinate ``p . z``, m.

        Returns
        -------
        LineFit
        """

    def _fit_lines(self, samples: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[LineFit]:
        """Fit many strips; the default calls :meth:`_fit_line` on each ``(w, h)``."""
        return [self._fit_line(w, h) for w, h in samples]

    def _validate_params(self) -> None:
        """Check the parameters (called by :meth:`estimate`, scikit-learn style)."""
        mp = self.min_points
        if not (isinstance(mp, numbers.Integral) and not isinstance(mp, bool) and mp >= 3):
            raise ValidationError(f"min_points = {mp!r} must be an integer >= 3")
        for name in ("min_span_fraction", "min_inlier_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and 0 < v <= 1):
                raise ValidationError(f"{name} = {v!r} is outside the valid range (0, 1]")
        tol = self.wrong_side_tol
        if not (isinstance(tol, numbers.Real) and math.isfinite(tol) and tol >= 0):
            raise ValidationError(f"wrong_side_tol = {tol!r} m must be a finite number >= 0 m")

    # -- template methods ------------------------------------------------------------

    def estimate(
        self, points: np.ndarray, grasp: GraspFrame | np.ndarray, strips: StripGeometry
    ) -> CurvatureEstimate:
        """Curvatures θ_1..θ_4 of one point cloud.

        Parameters
        ----------
        points : ndarray, shape (N, 3)
            Package surface points, m, in the frame of ``grasp``. Rows with a NaN or
            infinite coordinate are dropped and counted.
        grasp : GraspFrame or ndarray, shape (4, 4)
            Grasp centre and axes (z up), or the equivalent homogeneous pose.
        strips : StripGeometry
            ``d_c``, ``d_f``, yaw and half-width of the edge strips.

        Returns
        -------
        CurvatureEstimate
            Per-edge angles with statuses; check ``.all_ok`` or each ``.ok``.

        Raises
        ------
        ShapeError
            If ``points`` is not (N, 3) or ``grasp`` is neither a frame nor (4, 4).
        ValidationError
            If a parameter is invalid, or every point lies above the grasp plane by
            more than ``wrong_side_tol`` (a flipped frame).
        """
        return self.estimate_many([points], [as_grasp_frame("grasp", grasp)], strips)[0]

    def estimate_many(
        self,
        clouds: Sequence[np.ndarray] | np.ndarray,
        grasps: GraspFrame | np.ndarray | Sequence[GraspFrame | np.ndarray],
        strips: StripGeometry,
    ) -> list[CurvatureEstimate]:
        """Curvatures of many clouds (e.g. the frames of a motion-capture recording).

        All frames go to :meth:`_estimate_frames` in one call; in the strip pipeline
        all strips of all frames go to :meth:`_fit_lines` together, so estimators
        with a vectorised fit amortise their overhead over the frames.

        Parameters
        ----------
        clouds : sequence of ndarray, shape (N_i, 3), or ndarray, shape (F, N, 3)
            One cloud per frame, m. Missing markers may be NaN rows.
        grasps : GraspFrame, ndarray (4, 4), sequence of those, or ndarray (F, 4, 4)
            One grasp frame for all frames, or one per frame.
        strips : StripGeometry
            Strip geometry shared by all frames.

        Returns
        -------
        list of CurvatureEstimate
            One per frame, in order.
        """
        self._validate_params()
        if not isinstance(strips, StripGeometry):
            raise ValidationError(f"strips must be a StripGeometry, got {type(strips).__name__}")
        n_frames = len(clouds)
        frames = self._grasp_list(grasps, n_frames)
        single = n_frames == 1
        local = (
            _to_grasp_frame("points" if single else f"clouds[{i}]", clouds[i], frames[i])
            for i in range(n_frames)
        )
        return self._estimate_frames(local, strips)

    def _estimate_frames(
        self, frames: Iterable[LocalCloud], strips: StripGeometry
    ) -> list[CurvatureEstimate]:
        """Eq. 1 on the strips of every frame (the step an estimator may replace).

        Each frame is cut into the four strips of ``strips`` (statuses EMPTY_STRIP,
        TOO_FEW_POINTS, WRONG_SIDE and DEGENERATE need no fit); the remaining strips
        of all frames go to :meth:`_fit_lines` in one call, and each fit is judged
        (FIT_FAILED, TOO_FEW_INLIERS, DEGENERATE after the fit, or OK with
        ``θ_j = arctan(-k)``).

        Parameters
        ----------
        frames : iterable of LocalCloud
            The clouds in grasp coordinates, in frame order; consumed once, frame by
            frame, so that the first invalid frame raises first.
        strips : StripGeometry
            The strip geometry given to :meth:`estimate_many`.

        Returns
        -------
        list of CurvatureEstimate
            One per item of ``frames``, in their order.

        Raises
        ------
        ValidationError
            If every point of a frame lies above the grasp plane by more than
            ``wrong_side_tol`` (a flipped frame).
        """
        results: list[list[EdgeCurvature | None]] = []
        dropped: list[int] = []
        pending: list[_Pending] = []
        for i, cloud in enumerate(frames):
            edges, todo = self._cut_strips(cloud, strips, i)
            results.append(edges)
            dropped.append(cloud.n_dropped)
            pending.extend(todo)
        fits = self._fit_lines([(p.w, p.h) for p in pending]) if pending else []
        for p, fit in zip(pending, fits, strict=True):
            results[p.frame][p.edge - 1] = self._judge(p, fit, strips)
        out = []
        for edges, n_drop in zip(results, dropped, strict=True):
            out.append(CurvatureEstimate(tuple(e for e in edges if e is not None), n_drop))
        return out

    # -- internals -------------------------------------------------------------------

    @staticmethod
    def _grasp_list(grasps: object, n_frames: int) -> list[GraspFrame]:
        if isinstance(grasps, GraspFrame):
            return [grasps] * n_frames
        if isinstance(grasps, np.ndarray) and grasps.shape == (4, 4):
            g = as_grasp_frame("grasp", grasps)
            return [g] * n_frames
        if isinstance(grasps, np.ndarray) and grasps.ndim != 3:
            raise ShapeError.expected("grasps", grasps.shape, "(4, 4) or (F, 4, 4)")
        seq = list(grasps)  # type: ignore[call-overload]
        if len(seq) != n_frames:
            raise ShapeError(f"grasps has {len(seq)} frames, expected {n_frames} (one per cloud)")
        return [as_grasp_frame(f"grasps[{i}]", g) for i, g in enumerate(seq)]

    def _cut_strips(
        self, cloud: LocalCloud, strips: StripGeometry, frame: int
    ) -> tuple[list[EdgeCurvature | None], list[_Pending]]:
        q = cloud.points
        h_all = q[:, 2]
        tol = float(self.wrong_side_tol)
        if h_all.size and float(h_all.min()) > tol:
            raise ValidationError(
                f"{cloud.name}: all {h_all.size} points lie above the grasp plane (lowest at "
                f"h = {h_all.min():.4g} m > wrong_side_tol = {tol:g} m); the grasp z axis "
                "must point up, away from the package hanging below the cup"
            )
        xy = q[:, :2]
        w_all, sel = strips.select(xy)  # (N, 4) m, (N, 4) bool
        lengths = strips.length
        edges: list[EdgeCurvature | None] = []
        todo: list[_Pending] = []
        for j in range(N_EDGES):
            edge = j + 1
            idx = np.flatnonzero(sel[:, j])
            n_cand = int(idx.size)
            if n_cand == 0:
                edges.append(EdgeCurvature.failed(edge, EdgeStatus.EMPTY_STRIP, 0))
                continue
            if n_cand < self.min_points:
                edges.append(EdgeCurvature.failed(edge, EdgeStatus.TOO_FEW_POINTS, n_cand))
                continue
            w, h = w_all[idx, j], h_all[idx]
            if 2 * int(np.count_nonzero(h > tol)) > n_cand:  # most points above the plane
                edges.append(EdgeCurvature.failed(edge, EdgeStatus.WRONG_SIDE, n_cand))
                continue
            if float(w.max() - w.min()) < self.min_span_fraction * lengths[j]:
                edges.append(EdgeCurvature.failed(edge, EdgeStatus.DEGENERATE, n_cand))
                continue
            edges.append(None)
            todo.append(_Pending(frame, edge, w, h))
        return edges, todo

    def _judge(self, p: _Pending, fit: LineFit, strips: StripGeometry) -> EdgeCurvature:
        n_cand = int(p.w.size)
        inl = np.asarray(fit.inliers, dtype=bool)
        if inl.shape != (n_cand,):
            raise ShapeError.expected("LineFit.inliers", inl.shape, f"({n_cand},)")
        n_in = int(np.count_nonzero(inl))
        k, se = float(fit.slope), float(fit.slope_stderr)
        if not (fit.converged and math.isfinite(k) and math.isfinite(se)):
            return EdgeCurvature.failed(p.edge, EdgeStatus.FIT_FAILED, n_cand, n_in)
        if n_in < self.min_points or n_in < self.min_inlier_fraction * n_cand:
            return EdgeCurvature.failed(p.edge, EdgeStatus.TOO_FEW_INLIERS, n_cand, n_in)
        w_in = p.w[inl]
        if float(w_in.max() - w_in.min()) < self.min_span_fraction * strips.length[p.edge - 1]:
            return EdgeCurvature.failed(p.edge, EdgeStatus.DEGENERATE, n_cand, n_in)
        # Eq. 1 with the sag-positive sign: θ = arctan(-k); delta method for the error.
        theta = math.atan(-k)
        return EdgeCurvature(p.edge, theta, se / (1.0 + k * k), n_in, n_cand, EdgeStatus.OK)

