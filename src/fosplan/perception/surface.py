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
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable

import numpy as np

from fosplan.errors import ValidationError
from fosplan.perception.base import CurvatureEstimator, LineFit, LocalCloud
from fosplan.perception.grasp import N_EDGES, StripGeometry
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature, EdgeStatus

__all__ = ["SurfaceFitEstimator"]

logger = logging.getLogger(__name__)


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
            converged = coef is not None and float(np.abs(new - coef).max()) < 1e-10
            coef = new
            if converged:
                break
            r = h - a @ coef
            if scale is None:  # residual scale fixed from the first (least-squares) fit
                scale = 1.4826 * float(np.median(np.abs(r - np.median(r))))
            if scale <= 1e-12:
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
        """Eq. 1 on the surface fitted to each frame.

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
        dirs = strips.directions[:, :2]  # (4, 2)
        d_c, d_f = strips.d_c, strips.d_f
        # slope of the profile along v_j as a linear function of the coefficients
        g = np.zeros((N_EDGES, 6))
        g[:, 1], g[:, 2] = dirs[:, 0], dirs[:, 1]
        mid2 = d_c + d_f
        g[:, 3] = dirs[:, 0] ** 2 * mid2
        g[:, 4] = dirs[:, 0] * dirs[:, 1] * mid2
        g[:, 5] = dirs[:, 1] ** 2 * mid2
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
