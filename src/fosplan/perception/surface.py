"""Eq. 1 on a robust smooth surface fitted to a sparse cloud (motion-capture markers).

With a few dozen unlabelled markers that come and go, cutting each edge's strip or
sector out of the raw cloud makes θ jump whenever a marker at the rim of a region
appears or disappears. Fitting one smooth surface to *all* markers of a frame and
then applying Eq. 1 to the surface keeps θ continuous in time.

The surface is a quadratic in the grasp plane, ``h(x, y) = c · [1, x, y, x², xy, y²]``,
fitted by Huber-weighted iteratively reweighted least squares (residual scale from
the median absolute deviation of the first, unweighted fit) to the points beyond
the cup (``sqrt(x² + y²) >= d_c``). Along edge j the profile through the grasp
centre is ``h(w v_j) = a_j w² + b_j w + c_0``, and the least-squares line through a
quadratic sampled uniformly on ``[d_c, d_f]`` has the slope of its tangent at the
midpoint: ``k_j = b_j + a_j (d_c + d_f)`` (the residual of a parabola about that
line is odd about the midpoint). So θ_j = arctan(-k_j), with the standard error of
``k_j`` from the coefficient covariance by the delta method.

This module owns :class:`SurfaceFitEstimator`, a
:class:`~fosplan.perception.base.CurvatureEstimator` that replaces the strip stage of
the base class (:meth:`~fosplan.perception.base.CurvatureEstimator._estimate_frames`)
by the surface fit; parameter protocol and input checks are the base class's.

The frames of a batch are fitted together: their points are padded into
``(F, N_max)`` stacks with a validity mask and the IRLS runs on stacked 6 x 6 normal
equations, each frame keeping its own residual scale, convergence and failure
(:meth:`SurfaceFitEstimator._fit_many`). The frame-by-frame fit
(:meth:`SurfaceFitEstimator._fit`, :meth:`SurfaceFitEstimator._estimate_frames_one_by_one`)
is kept as the reference the batched one reproduces to round-off.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Iterator

import numpy as np

from fosplan.errors import ValidationError
from fosplan.perception.base import CurvatureEstimator, LineFit, LocalCloud
from fosplan.perception.grasp import N_EDGES, StripGeometry
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature, EdgeStatus

__all__ = ["SurfaceFitEstimator"]

logger = logging.getLogger(__name__)

#: Frames fitted together in one batch: bounds the padded stacks (a few MB for the
#: few dozen markers of a MoCap frame).
FIT_BATCH_FRAMES = 4096

#: Most padded points (frames times the largest frame) in one batch.
FIT_BATCH_POINTS = 1 << 17

#: IRLS stops for a frame when no coefficient moves by more than this (units of h).
_CONVERGED = 1e-10

#: A residual scale at or below this (m) is an exact fit: no reweighting.
_EXACT_SCALE = 1e-12


class SurfaceFitEstimator(CurvatureEstimator):
    """Edge curvatures from a robust quadratic surface through every point of a frame.

    :meth:`~CurvatureEstimator.estimate` and :meth:`~CurvatureEstimator.estimate_many`
    are the base class's: clouds in the frame of the grasp, NaN rows dropped and
    counted, one grasp frame for all clouds or one per cloud. Of the strip geometry
    only ``d_c``, ``d_f`` and the edge directions are used (each edge's region is
    the quarter sector ``|across| <= along`` at radial distance ``>= d_c``;
    ``half_width`` and ``sector_half_angle_rad`` are unused).

    Parameters
    ----------
    min_points : int
        Fewest points beyond the cup for a surface fit (at least 7 for 6
        coefficients and a residual scale).
    min_edge_points : int
        Fewest points in an edge's quarter sector: the surface is not trusted where
        it has nothing to hold on to.
    min_reach_fraction : float
        The farthest point of the sector must lie at least this fraction of the way
        from ``d_c`` to ``d_f``, or the edge is DEGENERATE (the fit would extrapolate).
    epsilon : float
        Huber threshold in units of the residual scale (1.35: 95 % efficiency).
    n_iter : int
        IRLS iterations.
    """

    def __init__(
        self,
        *,
        min_points: int = 8,
        min_edge_points: int = 2,
        min_reach_fraction: float = 0.5,
        epsilon: float = 1.35,
        n_iter: int = 8,
    ) -> None:
        self.min_points = min_points
        self.min_edge_points = min_edge_points
        self.min_reach_fraction = min_reach_fraction
        self.epsilon = epsilon
        self.n_iter = n_iter

    def _validate_params(self) -> None:
        """Check the parameters (called by :meth:`~CurvatureEstimator.estimate_many`)."""
        if int(self.min_points) < 7:
            raise ValidationError(f"min_points = {self.min_points} must be >= 7")
        if not 0 <= float(self.min_reach_fraction) <= 1:
            raise ValidationError(
                f"min_reach_fraction = {self.min_reach_fraction:g} is outside [0, 1]"
            )
        if float(self.epsilon) <= 1:
            raise ValidationError(f"epsilon = {self.epsilon:g} must be > 1")

    def _fit(self, xy: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Huber IRLS surface fit of one frame: the reference of :meth:`_fit_many`.

        Parameters
        ----------
        xy : ndarray, shape (n, 2)
            Grasp-plane coordinates of the points beyond the cup, m.
        h : ndarray, shape (n,)
            Their heights, m.

        Returns
        -------
        (coef, cov) or None
            Coefficients of ``[1, x, y, x², xy, y²]``, shape (6,), and their
            covariance ``sigma² (Aᵀ W A)⁻¹``, shape (6, 6), with ``sigma²`` the
            weighted residual variance on ``n - 6`` degrees of freedom; None when a
            normal matrix is singular (the points do not span the plane).
        """
        x, y = xy[:, 0], xy[:, 1]
        a = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
        wts = np.ones(h.size)
        coef = None
        scale = None
        for _ in range(int(self.n_iter)):
            aw = a * wts[:, None]
            try:  # 6 x 6 weighted normal equations: well conditioned on centimetre data
                new = np.linalg.solve(aw.T @ a, aw.T @ h)
            except np.linalg.LinAlgError:
                return None
            converged = coef is not None and float(np.abs(new - coef).max()) < _CONVERGED
            coef = new
            if converged:
                break
            r = h - a @ coef
            if scale is None:  # residual scale fixed from the first (least-squares) fit
                scale = 1.4826 * float(np.median(np.abs(r - np.median(r))))
            if scale <= _EXACT_SCALE:
                break
            u = np.abs(r) / (float(self.epsilon) * scale)
            wts = np.where(u <= 1, 1.0, 1.0 / np.maximum(u, 1e-12))
        if coef is None:
            return None
        r = h - a @ coef
        dof = h.size - a.shape[1]
        sigma2 = float((wts * r * r).sum() / max(dof, 1))
        try:
            cov = sigma2 * np.linalg.inv((a * wts[:, None]).T @ a)
        except np.linalg.LinAlgError:
            return None
        return coef, cov

    def _fit_line(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        """Not used: Eq. 1 is evaluated on the fitted surface, not on a strip of points.

        Raises
        ------
        NotImplementedError
            Always; this estimator replaces the strip stage (:meth:`_estimate_frames`).
        """
        raise NotImplementedError(
            f"{type(self).__name__} fits one surface per frame, not a line per strip"
        )

    def _estimate_frames(
        self, frames: Iterable[LocalCloud], strips: StripGeometry
    ) -> list[CurvatureEstimate]:
        """Eq. 1 on the surface fitted to each frame, many frames per batched fit.

        The frames are consumed in order, then cut into consecutive batches of at
        most :data:`FIT_BATCH_FRAMES` frames and :data:`FIT_BATCH_POINTS` padded
        points (:meth:`_estimate_batch`). The result equals that of
        :meth:`_estimate_frames_one_by_one` up to round-off.

        Parameters
        ----------
        frames : iterable of LocalCloud
            Finite points of each frame in grasp coordinates, m.
        strips : StripGeometry
            ``d_c``, ``d_f`` and the edge directions.

        Returns
        -------
        list of CurvatureEstimate
            One per frame. An edge is EMPTY_STRIP without points in its sector,
            TOO_FEW_POINTS when the surface fit has fewer than ``min_points`` points
            beyond the cup or the sector has fewer than ``min_edge_points``,
            FIT_FAILED when there are enough points but the surface cannot be fitted
            (they do not span the plane, e.g. all on one line), and DEGENERATE when
            the sector does not reach ``min_reach_fraction`` of the way to ``d_f``.
        """
        clouds = list(frames)
        counts = [int(c.points.shape[0]) for c in clouds]
        out: list[CurvatureEstimate] = []
        batches = list(_batches(counts, FIT_BATCH_FRAMES, FIT_BATCH_POINTS))
        for start, stop in batches:
            out.extend(self._estimate_batch(clouds[start:stop], strips))
        logger.debug("surface fit: %d frames in %d batches", len(clouds), len(batches))
        return out

    def _estimate_batch(
        self, clouds: list[LocalCloud], strips: StripGeometry
    ) -> list[CurvatureEstimate]:
        """Pad one batch of frames into stacks, fit them together, build the results.

        Parameters
        ----------
        clouds : list of LocalCloud
            The frames of the batch, in grasp coordinates, m.
        strips : StripGeometry
            ``d_c``, ``d_f`` and the edge directions.

        Returns
        -------
        list of CurvatureEstimate
            One per cloud, in order.
        """
        counts = np.array([c.points.shape[0] for c in clouds], dtype=np.int64)
        n_max = int(counts.max()) if counts.size else 0
        valid = np.arange(n_max) < counts[:, None]  # (F, N_max)
        pts = np.zeros((len(clouds), n_max, 3))
        if n_max:
            pts[valid] = np.concatenate([c.points for c in clouds])  # row-major fill
        theta, stderr, n_sec, code = self._edges_many(pts, valid, strips)
        theta_l, stderr_l = theta.tolist(), stderr.tolist()
        n_l, code_l = n_sec.tolist(), code.tolist()
        out = []
        for i, cloud in enumerate(clouds):
            edges = []
            for j in range(N_EDGES):
                status, n = _STATUS_CODES[code_l[i][j]], n_l[i][j]
                if status is EdgeStatus.OK:
                    edges.append(EdgeCurvature(j + 1, theta_l[i][j], stderr_l[i][j], n, n, status))
                else:
                    edges.append(EdgeCurvature.failed(j + 1, status, n))
            out.append(CurvatureEstimate(tuple(edges), cloud.n_dropped))
        return out

    def _edges_many(
        self, pts: np.ndarray, valid: np.ndarray, strips: StripGeometry
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Edge angles, errors, counts and statuses of a padded stack of frames.

        Parameters
        ----------
        pts : ndarray, shape (F, N_max, 3)
            Points of each frame in grasp coordinates, m; rows past a frame's own
            count are padding (any finite value, e.g. zeros).
        valid : ndarray of bool, shape (F, N_max)
            Which rows of ``pts`` are points.
        strips : StripGeometry
            ``d_c``, ``d_f`` and the edge directions.

        Returns
        -------
        theta : ndarray, shape (F, 4)
            θ_j, rad; NaN unless the edge is OK.
        stderr : ndarray, shape (F, 4)
            Standard error of θ_j, rad; NaN unless the edge is OK.
        n_sector : ndarray of int, shape (F, 4)
            Points in each edge's quarter sector.
        code : ndarray of int, shape (F, 4)
            Index of each edge's status in :data:`_STATUS_CODES`.
        """
        n_frames = pts.shape[0]
        dirs = strips.directions[:, :2]  # (4, 2)
        d_c, d_f = strips.d_c, strips.d_f
        xy, h = pts[..., :2], pts[..., 2]
        r = np.hypot(xy[..., 0], xy[..., 1])  # (F, N), m
        beyond = valid & (r >= d_c.min())
        along = xy @ dirs.T  # (F, N, 4)
        across = np.abs(xy @ np.c_[-dirs[:, 1], dirs[:, 0]].T)
        in_sector = valid[..., None] & (along > 0) & (across <= along) & (r[..., None] >= d_c)
        n_sec = in_sector.sum(axis=1)  # (F, 4)
        reach = np.where(in_sector, r[..., None], -np.inf).max(axis=1, initial=-np.inf)
        enough = beyond.sum(axis=1) >= self.min_points
        coef = np.full((n_frames, 6), np.nan)
        cov = np.full((n_frames, 6, 6), np.nan)
        fitted = np.zeros(n_frames, dtype=bool)
        idx = np.flatnonzero(enough)
        if idx.size:
            coef[idx], cov[idx], fitted[idx] = self._fit_many(xy[idx], h[idx], beyond[idx])
        # elementwise products and sums of six rather than matrix products: the rounding
        # of a BLAS product can depend on how many frames the stack holds
        g = self._slope_rows(strips)
        k = (coef[:, None, :] * g).sum(axis=-1)  # (F, 4)
        gc = (g[None, :, :, None] * cov[:, None, :, :]).sum(axis=2)  # (F, 4, 6)
        se_k = np.sqrt(np.maximum((gc * g).sum(axis=-1), 0.0))

        few = n_sec < self.min_edge_points
        short = reach < d_c + self.min_reach_fraction * (d_f - d_c)
        no_fit = few | ~fitted[:, None]
        code = np.select(
            [n_sec == 0, no_fit & enough[:, None] & ~few, no_fit, short],
            [_EMPTY, _FAILED, _TOO_FEW, _DEGENERATE],
            _OK,
        )
        ok = code == _OK
        theta = np.where(ok, np.arctan(-k), np.nan)
        stderr = np.where(ok, se_k / (1 + k * k), np.nan)
        return theta, stderr, n_sec, code

    def _fit_many(
        self, xy: np.ndarray, h: np.ndarray, mask: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_fit` on a stack of frames at once (batched IRLS).

        Every frame follows the steps of :meth:`_fit` on its own masked points: its
        residual scale comes from the median absolute deviation of its first,
        unweighted fit; it stops reweighting when its coefficients move by less than
        1e-10, or at once when its scale is at most 1e-12 (an exact fit); a singular
        normal matrix fails that frame only.

        Parameters
        ----------
        xy : ndarray, shape (F, N, 2)
            Grasp-plane coordinates, m.
        h : ndarray, shape (F, N)
            Heights, m.
        mask : ndarray of bool, shape (F, N)
            The points each frame's fit uses (at least one per frame); the other
            rows, finite, are ignored.

        Returns
        -------
        coef : ndarray, shape (F, 6)
            Coefficients of ``[1, x, y, x², xy, y²]`` (NaN where the fit failed).
        cov : ndarray, shape (F, 6, 6)
            Their covariance ``sigma² (Aᵀ W A)⁻¹`` on ``n - 6`` degrees of freedom
            (NaN where the fit failed).
        ok : ndarray of bool, shape (F,)
            False where :meth:`_fit` returns None.
        """
        n_frames = mask.shape[0]
        m = mask.astype(np.float64)
        x, y = xy[..., 0], xy[..., 1]
        a = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1) * m[..., None]
        hm = h * m  # rows off the mask are zero in a and h: they add nothing below
        wts = m.copy()
        coef = np.full((n_frames, 6), np.nan)
        scale = np.zeros(n_frames)
        ok = np.full(n_frames, int(self.n_iter) >= 1)
        active = np.arange(n_frames)
        for it in range(int(self.n_iter)):
            if not active.size:
                break
            a_act = a[active]
            awt = (a_act * wts[active, :, None]).transpose(0, 2, 1)  # (k, 6, N)
            new, good = _solve_each(awt @ a_act, awt @ hm[active, :, None])
            ok[active[~good]] = False
            if it:  # converged: that frame stops with the weights of this solve
                go = good & ~(np.abs(new - coef[active]).max(axis=1) < _CONVERGED)
            else:
                go = good
            coef[active[good]] = new[good]
            active, a_act = active[go], a_act[go]
            r = hm[active] - (a_act * coef[active, None, :]).sum(axis=-1)
            if it == 0:  # residual scale fixed from the first (least-squares) fit
                scale[active] = 1.4826 * _masked_median(
                    np.abs(r - _masked_median(r, mask[active])[:, None]), mask[active])
            keep = ~(scale[active] <= _EXACT_SCALE)
            active, r = active[keep], r[keep]
            u = np.abs(r) / (float(self.epsilon) * scale[active, None])
            wts[active] = np.where(u <= 1, 1.0, 1.0 / np.maximum(u, 1e-12)) * m[active]
        cov = np.full((n_frames, 6, 6), np.nan)
        idx = np.flatnonzero(ok)
        if idx.size:
            a_ok, w_ok = a[idx], wts[idx]
            r = hm[idx] - (a_ok * coef[idx, None, :]).sum(axis=-1)
            dof = mask[idx].sum(axis=1) - a.shape[-1]
            sigma2 = (w_ok * r * r).sum(axis=1) / np.maximum(dof, 1)
            inv, good = _inv_each((a_ok * w_ok[..., None]).transpose(0, 2, 1) @ a_ok)
            cov[idx] = sigma2[:, None, None] * inv
            ok[idx[~good]] = False
        coef[~ok] = np.nan
        cov[~ok] = np.nan
        return coef, cov, ok

    @staticmethod
    def _slope_rows(strips: StripGeometry) -> np.ndarray:
        """``k_j = g_j · c``: the slope of Eq. 1 along each edge as a row of coefficients.

        Returns
        -------
        ndarray, shape (4, 6)
            ``g_j = [0, v_x, v_y, v_x² m_j, v_x v_y m_j, v_y² m_j]`` with
            ``m_j = d_c,j + d_f,j`` (m) and ``v_j`` the edge direction.
        """
        dirs = strips.directions[:, :2]  # (4, 2)
        g = np.zeros((N_EDGES, 6))
        g[:, 1], g[:, 2] = dirs[:, 0], dirs[:, 1]
        mid2 = strips.d_c + strips.d_f
        g[:, 3] = dirs[:, 0] ** 2 * mid2
        g[:, 4] = dirs[:, 0] * dirs[:, 1] * mid2
        g[:, 5] = dirs[:, 1] ** 2 * mid2
        return g

    def _estimate_frames_one_by_one(
        self, frames: Iterable[LocalCloud], strips: StripGeometry
    ) -> list[CurvatureEstimate]:
        """Frame-by-frame reference of :meth:`_estimate_frames` (one :meth:`_fit` per frame).

        Slow (a Python loop with up to ``n_iter`` 6 x 6 solves per frame); kept as the
        definition the batched path is checked against.

        Parameters
        ----------
        frames : iterable of LocalCloud
            Finite points of each frame in grasp coordinates, m.
        strips : StripGeometry
            ``d_c``, ``d_f`` and the edge directions.

        Returns
        -------
        list of CurvatureEstimate
            One per frame, with the statuses of :meth:`_estimate_frames`.
        """
        dirs = strips.directions[:, :2]  # (4, 2)
        d_c, d_f = strips.d_c, strips.d_f
        # slope of the profile along v_j as a linear function of the coefficients
        g = self._slope_rows(strips)
        out = []
        for cloud in frames:
            q = cloud.points
            xy, h = q[:, :2], q[:, 2]
            r = np.hypot(xy[:, 0], xy[:, 1])
            beyond = r >= d_c.min()
            along = xy @ dirs.T  # (N, 4)
            across = np.abs(xy @ np.c_[-dirs[:, 1], dirs[:, 0]].T)
            in_sector = (along > 0) & (across <= along) & (r[:, None] >= d_c)
            n_sec = in_sector.sum(axis=0)
            enough = int(beyond.sum()) >= self.min_points
            fit = self._fit(xy[beyond], h[beyond]) if enough else None
            edges = []
            for j in range(N_EDGES):
                e = j + 1
                if n_sec[j] == 0:
                    edges.append(EdgeCurvature.failed(e, EdgeStatus.EMPTY_STRIP, 0))
                    continue
                if fit is None or n_sec[j] < self.min_edge_points:
                    # enough points but a singular surface (e.g. all on one line)
                    status = (EdgeStatus.FIT_FAILED if enough and n_sec[j] >= self.min_edge_points
                              else EdgeStatus.TOO_FEW_POINTS)
                    edges.append(EdgeCurvature.failed(e, status, int(n_sec[j])))
                    continue
                reach = float(r[in_sector[:, j]].max())
                if reach < d_c[j] + self.min_reach_fraction * (d_f[j] - d_c[j]):
                    edges.append(EdgeCurvature.failed(e, EdgeStatus.DEGENERATE, int(n_sec[j])))
                    continue
                coef, cov = fit
                k = float(g[j] @ coef)
                se_k = math.sqrt(max(float(g[j] @ cov @ g[j]), 0.0))
                edges.append(EdgeCurvature(e, math.atan(-k), se_k / (1 + k * k),
                                           int(n_sec[j]), int(n_sec[j]), EdgeStatus.OK))
            out.append(CurvatureEstimate(tuple(edges), cloud.n_dropped))
        return out


#: Edge statuses by the integer code of :meth:`SurfaceFitEstimator._edges_many`.
_STATUS_CODES = (EdgeStatus.OK, EdgeStatus.EMPTY_STRIP, EdgeStatus.TOO_FEW_POINTS,
                 EdgeStatus.FIT_FAILED, EdgeStatus.DEGENERATE)
_OK, _EMPTY, _TOO_FEW, _FAILED, _DEGENERATE = range(len(_STATUS_CODES))


def _batches(counts: list[int], max_frames: int, max_points: int) -> Iterator[tuple[int, int]]:
    """Consecutive ``[start, stop)`` frame ranges for the batched fit.

    Parameters
    ----------
    counts : list of int
        Points per frame.
    max_frames : int
        Most frames in a batch.
    max_points : int
        Most padded points in a batch (frames times the largest count); a single
        frame larger than this is a batch of its own.

    Yields
    ------
    (int, int)
        Start and stop index of each batch, covering ``range(len(counts))`` in order.
    """
    start, n_max = 0, 0
    for i, c in enumerate(counts):
        wider = max(n_max, c)
        if i > start and (i - start >= max_frames or wider * (i - start + 1) > max_points):
            yield start, i
            start, wider = i, c
        n_max = wider
    if counts:
        yield start, len(counts)


def _masked_median(v: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median of each row of ``v`` over its masked entries (as :func:`numpy.median`).

    Parameters
    ----------
    v : ndarray, shape (F, N)
        Values.
    mask : ndarray of bool, shape (F, N)
        Entries to use; at least one per row.

    Returns
    -------
    ndarray, shape (F,)
        The middle value of the sorted masked entries, or the mean of the two middle
        ones for an even count.
    """
    n = mask.sum(axis=1)
    s = np.sort(np.where(mask, v, np.inf), axis=1)
    rows = np.arange(v.shape[0])
    return (s[rows, (n - 1) // 2] + s[rows, n // 2]) / 2


def _solve_each(lhs: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve a stack of linear systems; a singular one fails alone.

    Parameters
    ----------
    lhs : ndarray, shape (k, 6, 6)
        Normal matrices.
    rhs : ndarray, shape (k, 6, 1)
        Right-hand sides.

    Returns
    -------
    solution : ndarray, shape (k, 6)
        NaN rows where the matrix is singular.
    good : ndarray of bool, shape (k,)
        False where the matrix is singular.
    """
    try:
        return np.linalg.solve(lhs, rhs)[..., 0], np.ones(lhs.shape[0], dtype=bool)
    except np.linalg.LinAlgError:  # some matrix is singular: find it system by system
        pass
    out = np.full(rhs.shape[:2], np.nan)
    good = np.zeros(lhs.shape[0], dtype=bool)
    for i in range(lhs.shape[0]):
        try:
            out[i] = np.linalg.solve(lhs[i], rhs[i, :, 0])
        except np.linalg.LinAlgError:
            continue
        good[i] = True
    return out, good


def _inv_each(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Invert a stack of matrices; a singular one fails alone.

    Parameters
    ----------
    mats : ndarray, shape (k, 6, 6)
        Normal matrices.

    Returns
    -------
    inverse : ndarray, shape (k, 6, 6)
        NaN where the matrix is singular.
    good : ndarray of bool, shape (k,)
        False where the matrix is singular.
    """
    try:
        return np.linalg.inv(mats), np.ones(mats.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        pass
    out = np.full(mats.shape, np.nan)
    good = np.zeros(mats.shape[0], dtype=bool)
    for i in range(mats.shape[0]):
        try:
            out[i] = np.linalg.inv(mats[i])
        except np.linalg.LinAlgError:
            continue
        good[i] = True
    return out, good
