"""Eq. 1 by a robust straight-line fit of each edge strip (Huber or RANSAC).

This module owns :class:`RobustStripEstimator`, the default curvature estimator: a
:class:`~fosplan.perception.base.CurvatureEstimator` whose line fit of one strip
selects the inliers robustly (Huber regression by vectorised IRLS or scikit-learn,
or RANSAC) and refits them by least squares, and the constants of its fits.
"""

from __future__ import annotations

import logging
import math
import numbers
import warnings
from collections.abc import Sequence

import numpy as np

from fosplan.errors import ValidationError
from fosplan.perception import robust
from fosplan.perception.base import CurvatureEstimator, LineFit, line_fit_on_inliers

__all__ = ["METHODS", "MIN_HUBER_POINTS", "RobustStripEstimator"]

logger = logging.getLogger(__name__)

#: Regression methods of :class:`RobustStripEstimator`.
METHODS = ("huber", "ransac")
_HUBER_SOLVERS = ("irls", "sklearn")
#: Fewest strip points the Huber fit is used on; smaller strips (marker clouds with
#: ``min_points`` 3 or 4) are fitted by least squares on all their points.
MIN_HUBER_POINTS = 5
# Residuals below 1 micrometre are always inliers (far below any depth or marker noise).
_BAND_FLOOR_M = 1e-6


class RobustStripEstimator(CurvatureEstimator):
    """Robust straight-line fit of each strip, then least squares on the inliers.

    Two robust fits select the inliers; the angle and its standard error come from
    an ordinary least-squares refit on them (the "reweighted least squares" step of
    Rousseeuw & Leroy, *Robust Regression and Outlier Detection*, 1987, Sec. 1.2),
    so they do not depend on solver tolerances and the standard error is the
    familiar one.

    * ``method="huber"`` (default): Huber regression with concomitant scale, the
      objective of :class:`sklearn.linear_model.HuberRegressor` (``alpha = 0``).
      Deterministic, convex (one solution), 95 % efficient on Gaussian noise, and
      it estimates the noise scale itself, so there is no threshold in metres to
      tune. Inliers are the points within ``outlier_threshold`` robust standard
      deviations of the Huber line (scale made consistent for Gaussian noise by
      :func:`fosplan.perception.robust.huber_consistency`; never narrower than
      1 micrometre, so that noise-free synthetic data keep all points). Huber's
      scale is undetermined on 4 points or fewer, so strips that small (marker
      clouds with ``min_points < 5``) get least squares on all their points. With
      ``huber_solver="irls"`` (default) the fit is a vectorised numpy solver of the
      same objective; ``"sklearn"`` runs HuberRegressor per strip (reference).
    * ``method="ransac"``: :class:`sklearn.linear_model.RANSACRegressor` with
      inliers within ``residual_threshold`` metres. High breakdown: use it when a
      large share of a strip can be foreign (background, gripper) and clustered.
      Seeded by ``random_state``. Its band is fixed in metres and must hold the
      strip's whole profile: a curved package deviates from its straight
      regression line by up to ``kappa L^2 / 6`` (curvature ``kappa``, strip length
      ``L``; 3 mm for R = 0.8 m over 17 cm), to which 3 noise standard deviations
      add. A band that is too narrow fits a chord of part of the strip and biases
      the angle; the Huber fit adapts its band to the data and has no such failure.

    Parameters
    ----------
    method : {"huber", "ransac"}, default "huber"
        Robust fit that selects the inliers.
    huber_solver : {"irls", "sklearn"}, default "irls"
        Implementation of the Huber fit.
    epsilon : float, default 1.35
        Huber threshold in units of the scale (> 1).
    outlier_threshold : float, default 3.0
        Huber inliers lie within this many robust standard deviations (> 0).
    residual_threshold : float, default 0.01
        RANSAC inlier band, m (> 0). 10 mm holds 3 standard deviations of a depth
        camera at 0.5-1 m (1-2 mm) plus the straight-line misfit of a moderately
        curved package (a few mm), and rejects flying pixels and background points,
        which lie centimetres off.
    max_trials : int, default 100
        RANSAC iteration cap.
    random_state : int, numpy.random.Generator or None, default 0
        Seed of RANSAC. An int gives the same sampling for every strip (results do
        not depend on edge order); a Generator draws one seed per strip.
    max_iter : int, default 200
        Iteration cap of the Huber solvers.
    min_points, min_span_fraction, min_inlier_fraction, wrong_side_tol
        See :class:`CurvatureEstimator`.
    """

    def __init__(
        self,
        *,
        method: str = "huber",
        huber_solver: str = "irls",
        epsilon: float = 1.35,
        outlier_threshold: float = 3.0,
        residual_threshold: float = 0.01,
        max_trials: int = 100,
        random_state: int | np.random.Generator | None = 0,
        max_iter: int = 200,
        min_points: int = 8,
        min_span_fraction: float = 0.25,
        min_inlier_fraction: float = 0.5,
        wrong_side_tol: float = 0.02,
    ) -> None:
        super().__init__(
            min_points=min_points,
            min_span_fraction=min_span_fraction,
            min_inlier_fraction=min_inlier_fraction,
            wrong_side_tol=wrong_side_tol,
        )
        self.method = method
        self.huber_solver = huber_solver
        self.epsilon = epsilon
        self.outlier_threshold = outlier_threshold
        self.residual_threshold = residual_threshold
        self.max_trials = max_trials
        self.random_state = random_state
        self.max_iter = max_iter

    def _validate_params(self) -> None:
        super()._validate_params()
        if self.method not in METHODS:
            raise ValidationError(f"method = {self.method!r} is not one of {list(METHODS)}")
        if self.huber_solver not in _HUBER_SOLVERS:
            raise ValidationError(
                f"huber_solver = {self.huber_solver!r} is not one of {list(_HUBER_SOLVERS)}"
            )
        eps = self.epsilon
        if not (isinstance(eps, numbers.Real) and math.isfinite(eps) and eps > 1):
            raise ValidationError(f"epsilon = {eps!r} must be a finite number > 1")
        for name, unit in (
            ("outlier_threshold", "standard deviations"),
            ("residual_threshold", "m"),
        ):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
                raise ValidationError(f"{name} = {v!r} {unit} must be a finite number > 0")
        for name in ("max_trials", "max_iter"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 1):
                raise ValidationError(f"{name} = {v!r} must be an integer >= 1")
        rs = self.random_state
        if not (rs is None or isinstance(rs, np.random.Generator | numbers.Integral)):
            raise ValidationError(
                f"random_state = {rs!r} must be an int, a numpy.random.Generator or None"
            )

    # -- fits ------------------------------------------------------------------------

    def _fit_line(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        return self._fit_lines([(w, h)])[0]

    def _fit_lines(self, samples: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[LineFit]:
        if self.method == "ransac":
            return [self._fit_ransac(w, h) for w, h in samples]
        # Huber's own scale is undetermined on <= 4 points (a line through 2 of them
        # with sigma -> 0 is optimal): such strips get least squares on all points.
        fits: list[LineFit | None] = [None] * len(samples)
        robust = []
        for i, (w, h) in enumerate(samples):
            if w.size < MIN_HUBER_POINTS:
                fits[i] = line_fit_on_inliers(w, h, np.ones(w.size, dtype=bool))
            else:
                robust.append(i)
        if self.huber_solver == "sklearn":
            done = [self._fit_huber_sklearn(*samples[i]) for i in robust]
        else:
            done = self._fit_huber_irls([samples[i] for i in robust])
        for i, fit in zip(robust, done, strict=True):
            fits[i] = fit
        return [f for f in fits if f is not None]

    def _inlier_band(self, scale: np.ndarray) -> np.ndarray:
        """Half-width of the Huber inlier band from the concomitant scale, m.

        Never narrower than :data:`_BAND_FLOOR_M`: on (synthetic) noise-free data the
        scale tends to zero and solver round-off alone would reject points.
        """
        t = robust.huber_consistency(float(self.epsilon))
        return np.maximum(self.outlier_threshold * t * scale, _BAND_FLOOR_M)

    def _fit_huber_irls(self, samples: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[LineFit]:
        out: list[LineFit | None] = [None] * len(samples)
        # Pad strips of similar length together (power-of-two buckets) so that one
        # 50 000-point strip does not pad thousands of 8-point strips.
        buckets: dict[int, list[int]] = {}
        for i, (w, _) in enumerate(samples):
            buckets.setdefault(max(int(w.size) - 1, 1).bit_length(), []).append(i)
        for members in buckets.values():
            m = max(int(samples[i][0].size) for i in members)
            ww = np.zeros((len(members), m))
            hh = np.zeros((len(members), m))
            valid = np.zeros((len(members), m), dtype=bool)
            for r, i in enumerate(members):
                w, h = samples[i]
                ww[r, : w.size], hh[r, : w.size], valid[r, : w.size] = w, h, True
            hub = robust.huber_line_fit(
                ww, hh, valid, epsilon=float(self.epsilon), max_iter=int(self.max_iter)
            )
            resid = np.abs(hh - hub.intercept[:, None] - hub.slope[:, None] * ww)
            inl = valid & (resid <= self._inlier_band(hub.scale)[:, None])
            ols = robust.ols_line_fit(ww, hh, inl)
            if not hub.converged.all():
                logger.debug(
                    "Huber IRLS did not converge on %d strips", int((~hub.converged).sum())
                )
            for r, i in enumerate(members):
                n = samples[i][0].size
                out[i] = LineFit(
                    float(ols.slope[r]),
                    float(ols.slope_stderr[r]),
                    float(ols.intercept[r]),
                    inl[r, :n].copy(),
                    bool(hub.converged[r]),
                )
        return [f for f in out if f is not None]

    def _fit_huber_sklearn(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.linear_model import HuberRegressor

        # Same standardisation as the IRLS solver: L-BFGS tolerances are absolute.
        wm, ws = w.mean(), w.std()
        hm = float(np.median(h))
        hs = float(np.mean(np.abs(h - hm))) or 1.0
        model = HuberRegressor(
            epsilon=float(self.epsilon), alpha=0.0, max_iter=int(self.max_iter) * 5, tol=1e-9
        )
        converged = True
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            try:
                model.fit(((w - wm) / ws)[:, None], (h - hm) / hs)
            except ValueError as exc:  # L-BFGS-B line-search failure
                logger.debug("HuberRegressor failed: %s", exc)
                return LineFit(math.nan, math.nan, math.nan, np.zeros(w.size, bool), False)
        if any(issubclass(c.category, ConvergenceWarning) for c in caught):
            converged = False
        slope = float(model.coef_[0]) * hs / ws
        intercept = hm + hs * float(model.intercept_) - slope * wm
        band = self._inlier_band(np.array([model.scale_ * hs]))[0]
        inl = np.abs(h - intercept - slope * w) <= band
        fit = line_fit_on_inliers(w, h, inl)
        return fit._replace(converged=converged)

    def _fit_ransac(self, w: np.ndarray, h: np.ndarray) -> LineFit:
        from sklearn.linear_model import LinearRegression, RANSACRegressor

        rs = self.random_state
        seed = int(rs.integers(2**32)) if isinstance(rs, np.random.Generator) else rs
        wm, hm = float(w.mean()), float(np.median(h))
        model = RANSACRegressor(
            LinearRegression(),
            min_samples=2,
            residual_threshold=float(self.residual_threshold),
            max_trials=int(self.max_trials),
            loss="absolute_error",
            random_state=seed,
        )
        try:
            model.fit((w - wm)[:, None], h - hm)
        except ValueError as exc:  # no consensus set within max_trials
            logger.debug("RANSAC failed: %s", exc)
            return LineFit(math.nan, math.nan, math.nan, np.zeros(w.size, bool), False)
        return line_fit_on_inliers(w, h, np.asarray(model.inlier_mask_, dtype=bool))

