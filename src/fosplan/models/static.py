"""Model 1: static curvature as a function of tool tilt (Eq. 2-3 of the paper).

The paper models the cup as an Euler-Bernoulli beam; under the small-angle
approximation the lateral load, and with it the change of the static curvature of
edge j, is proportional to the tilt: Δθ_j = κ · α_j (Eq. 2) and
θ_j^s(t) = θ_j^s(0) + κ · α_j(t) (Eq. 3).

Which tilt acts on which edge
-----------------------------
Edge j has direction v_j in the tool frame (in the plane of the suction face). Its
tilt α_j is the angle by which v_j dips below the horizontal::

    α_j = arcsin(v_j · ĝ_tool),   ĝ_tool = R^T (-up_world)

where R maps tool to world coordinates and ĝ_tool is the unit gravity direction in
the tool frame. α_j > 0 when edge j goes *down*, which increases its sag, so κ > 0.
To first order α_j is the component of the tool's rotation about the in-plane axis
n × v_j perpendicular to v_j (n: the suction-face normal pointing away from the
package), with the right-hand sign: a rotation about n × v_j by +φ turns v_j
towards -n, i.e. down. A rotation about v_j itself leaves α_j unchanged, and
opposite edges get opposite tilts. The model uses the tilt *change* since the
pickup orientation at which θ^s(0) was measured. The tilt itself is tool geometry,
shared by perception and the models: :func:`fosplan.core.geometry.edge_tilt` (re-exported
here).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Final

import numpy as np
from scipy import stats

from fosplan.core.checks import as_array
from fosplan.core.geometry import edge_tilt
from fosplan.errors import ArtifactError, ShapeError, ValidationError
from fosplan.models.estimator import ArtifactFiles, Estimator, artifact_number, check_fitted

__all__ = ["KAPPA_RANGE", "STATIC_ARTIFACT_KIND", "StaticCurvatureModel", "edge_tilt"]

logger = logging.getLogger(__name__)

#: ``kind`` of a saved :class:`StaticCurvatureModel` artifact (:mod:`fosplan.data.artifact`).
STATIC_ARTIFACT_KIND: Final = "static-curvature-model"
#: κ a loaded Model 1 may have, rad of curvature per rad of tilt: [-1, 2]. A tilt that
#: lowers an edge increases its sag (κ > 0); a limp overhang that keeps hanging plumb
#: follows the tilt fully (κ = 1). The margins leave room for fitting noise on stiff
#: packages (κ near 0) and for an overhang that swings past plumb; a κ outside is no
#: package's.
KAPPA_RANGE: Final = (-1.0, 2.0)


class StaticCurvatureModel(Estimator, ArtifactFiles):
    """Model 1: θ^s(t) = θ^s(0) + κ · Δα(t), fitted by least squares through the origin.

    Parameters
    ----------
    n_bootstrap : int
        Resamples of the groups for the confidence interval of κ when ``fit`` is
        given ``groups`` (frames of one run are strongly correlated, so a
        per-frame interval would be far too narrow).
    confidence : float
        Level of the interval, in (0, 1).
    random_state : int or numpy.random.Generator, optional
        Seeds the bootstrap.

    Attributes
    ----------
    kappa_ : float
        κ, rad of curvature change per rad of tilt.
    kappa_ci_ : tuple of float
        Confidence interval of κ at level ``confidence``.
    rmse_ : float
        Root-mean-square residual on the training samples, rad.
    n_samples_ : int
        Training samples.
    n_groups_ : int or None
        Runs in ``groups`` (None when ``fit`` had no groups).
    """

    _artifact_kind = STATIC_ARTIFACT_KIND
    _fitted_attribute = "kappa_"
    _fit_advice = "call fit(theta0, tilt, theta) first"

    def __init__(
        self,
        *,
        n_bootstrap: int = 2000,
        confidence: float = 0.95,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.n_bootstrap = n_bootstrap
        self.confidence = confidence
        self.random_state = random_state

    @staticmethod
    def _kappa(dtilt: np.ndarray, dtheta: np.ndarray) -> float:
        den = float(dtilt @ dtilt)
        if den <= 0:
            raise ValidationError("every tilt change is 0 rad: κ cannot be identified")
        return float(dtilt @ dtheta) / den

    def fit(
        self,
        theta0: np.ndarray,
        tilt: np.ndarray,
        theta: np.ndarray,
        groups: np.ndarray | None = None,
    ) -> StaticCurvatureModel:
        """Fit κ from quasi-static samples.

        Parameters
        ----------
        theta0 : ndarray, shape (n,)
            Static curvature at the pickup orientation of the sample's edge, rad.
        tilt : ndarray, shape (n,)
            Tilt change Δα of that edge since the pickup orientation, rad.
        theta : ndarray, shape (n,)
            Measured static curvature, rad.
        groups : ndarray, shape (n,), optional
            Experiment (run) label of each sample, for a cluster-bootstrap interval.

        Returns
        -------
        self
        """
        if not 0 < self.confidence < 1:
            raise ValidationError(f"confidence = {self.confidence:g} is outside (0, 1)")
        if int(self.n_bootstrap) < 1:
            raise ValidationError(f"n_bootstrap = {self.n_bootstrap} must be >= 1")
        th0 = as_array("theta0", theta0, (None,), unit="rad")
        n = th0.shape[0]
        if n < 2:
            raise ValidationError(f"{n} sample(s) given; κ needs at least 2")
        a = as_array("tilt", tilt, (n,), unit="rad")
        th = as_array("theta", theta, (n,), unit="rad")
        dth = th - th0
        k = self._kappa(a, dth)
        resid = dth - k * a
        self.kappa_ = k
        self.rmse_ = float(np.sqrt(np.mean(resid**2)))
        self.n_samples_ = n
        alpha = 1 - self.confidence
        if groups is None:
            se = float(np.sqrt(resid @ resid / (n - 1) / (a @ a)))
            half = stats.t.ppf(1 - alpha / 2, n - 1) * se
            self.kappa_ci_ = (k - half, k + half)
            self.n_groups_ = None
        else:
            g = np.asarray(groups)
            if g.shape != (n,):
                raise ShapeError.expected("groups", g.shape, f"({n},)")
            labels, idx = np.unique(g, return_inverse=True)
            self.n_groups_ = len(labels)
            if len(labels) < 2:
                raise ValidationError("groups holds one label; the bootstrap needs >= 2 runs")
            rng = np.random.default_rng(self.random_state)
            sa = np.bincount(idx, a * a)
            sb = np.bincount(idx, a * dth)
            draws = rng.integers(0, len(labels), size=(int(self.n_bootstrap), len(labels)))
            num, den = sb[draws].sum(1), sa[draws].sum(1)
            ks = num[den > 0] / den[den > 0]
            self.kappa_ci_ = (
                float(np.quantile(ks, alpha / 2)),
                float(np.quantile(ks, 1 - alpha / 2)),
            )
        logger.info("Model 1: κ = %.4f (CI %.4f..%.4f), RMSE %.4f rad on %d samples",
                    k, *self.kappa_ci_, self.rmse_, n)
        return self

    def predict(self, theta0: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        """θ^s = θ^s(0) + κ · Δα (Eq. 3).

        Parameters
        ----------
        theta0 : ndarray, shape (J,) or broadcastable to ``tilt``
            Static curvature per edge at the pickup orientation, rad.
        tilt : ndarray, shape (T, J) or (n,)
            Tilt change per edge since the pickup orientation, rad.

        Returns
        -------
        ndarray, same shape as ``tilt``
            Predicted static curvature, rad.
        """
        check_fitted(self)
        a = np.asarray(tilt, dtype=np.float64)
        th0 = np.asarray(theta0, dtype=np.float64)
        try:
            out = th0 + self.kappa_ * a
        except ValueError:
            raise ShapeError(
                f"theta0 of shape {th0.shape} does not broadcast against tilt {a.shape}"
            ) from None
        if not np.isfinite(out).all():
            raise ValidationError("theta0 or tilt holds NaN or infinity")
        return out

    def score(self, theta0: np.ndarray, tilt: np.ndarray, theta: np.ndarray) -> float:
        """Root-mean-square error of :meth:`predict` against ``theta``, rad."""
        pred = self.predict(theta0, tilt)
        return float(np.sqrt(np.mean((pred - np.asarray(theta, dtype=np.float64)) ** 2)))

    def to_dict(self) -> dict[str, Any]:
        """Fitted parameters as JSON-ready numbers.

        Returns
        -------
        dict
            ``kappa`` (rad/rad), ``kappa_ci`` (two values, rad/rad), ``rmse_rad`` (rad),
            ``n_samples`` and ``confidence``.
        """
        check_fitted(self)
        return {"kappa": self.kappa_, "kappa_ci": list(self.kappa_ci_), "rmse_rad": self.rmse_,
                "n_samples": self.n_samples_, "confidence": self.confidence}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StaticCurvatureModel:
        """Rebuild a fitted model from :meth:`to_dict` output (identical predictions).

        Raises
        ------
        ArtifactError
            When a field is missing, mistyped or out of its range: κ in
            :data:`KAPPA_RANGE`, its interval finite and ordered, the RMSE in [0, π] rad,
            at least one sample, the confidence in (0, 1).
        """
        where = "<StaticCurvatureModel artifact>"
        if not isinstance(d, dict):
            raise ArtifactError(where, f"Model 1 parameters must be an object, got "
                                f"{type(d).__name__}")
        lo, hi = KAPPA_RANGE
        confidence = artifact_number(where, d, "confidence", lower=0.0, upper=1.0,
                                     open_lower=True)
        if confidence >= 1:
            raise ArtifactError(where, f"confidence = {confidence:g} is outside (0, 1)")
        kappa = artifact_number(where, d, "kappa", lower=lo, upper=hi, unit="rad/rad")
        ci = d.get("kappa_ci")
        if not isinstance(ci, list) or len(ci) != 2:
            raise ArtifactError(where, f"kappa_ci = {str(ci)[:60]} must be two numbers (rad/rad)")
        ci_pair = {"kappa_ci[0]": ci[0], "kappa_ci[1]": ci[1]}
        c0, c1 = (artifact_number(where, ci_pair, k, unit="rad/rad") for k in ci_pair)
        if c0 > c1:
            raise ArtifactError(where, f"kappa_ci = [{c0:g}, {c1:g}] is not ordered")
        model = cls(confidence=float(confidence))
        model.kappa_ = float(kappa)
        model.kappa_ci_ = (float(c0), float(c1))
        model.rmse_ = float(artifact_number(where, d, "rmse_rad", lower=0.0, upper=math.pi,
                                            unit="rad"))
        model.n_samples_ = artifact_number(where, d, "n_samples", lower=1, integer=True)
        return model

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Artifact parameters (:meth:`to_dict`) and arrays (none) of the fitted model.

        Returns
        -------
        params : dict
            :meth:`to_dict`.
        arrays : dict
            Empty: Model 1 is a handful of numbers.
        """
        return self.to_dict(), {}

    @classmethod
    def from_artifact(cls, params: dict[str, Any], arrays: dict[str, np.ndarray]
                      ) -> StaticCurvatureModel:
        """Rebuild a fitted model from :meth:`to_artifact` output (identical predictions).

        Raises
        ------
        ArtifactError
            As :meth:`from_dict`.
        """
        return cls.from_dict(params)
