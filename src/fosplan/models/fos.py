"""Model 3: Factor of Safety from curvature, amplitude and loads (Eq. 8, 10-11 of the paper).

Model 3 maps the per-edge inputs x = [θ_j, A_j, L_l,j, L_a] of a waypoint
(:data:`~fosplan.models.critical.FEATURE_NAMES`) to a Factor of Safety
F = S_y / S_w: 1 at the working stress at which packages fell (the critical points
C_f of Eq. 7), above 1 where the grasp holds with margin.

Pieces
------
* :class:`FOSModel`: Gaussian process regression (Eq. 10) with the kernel
  ``ConstantKernel · RationalQuadratic + WhiteKernel`` (Eq. 11) on standardized
  inputs, trained on critical points (label 1) and synthetic points (pseudo FOS).
  :meth:`FOSModel.lower_bound` gives the conservative mean − z·std.
* :func:`pseudo_fos`: the proportional function P(C) = E · (C / s) and the pseudo FOS
  F'(C') = P(C_f*) / P(C') of synthetic points, C_f* the critical point nearest to C'.
* :func:`calibrate_proportional`: Bayesian optimisation of E against the loss of
  Eq. 8 on validation experiments (:func:`calibration_loss`).
* :func:`confusion`, :func:`threshold_sweep`: the safe/unsafe against
  survived/dropped table of Sec. VI-B (Table III) and its F1.

Where the paper is vague, the choices are documented in ``docs/fos.md``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np

from fosplan.core._checks import as_array, check_finite, check_positive, readonly
from fosplan.errors import ArtifactError, NotFittedError, ShapeError, ValidationError
from fosplan.models.critical import FEATURE_NAMES, N_FEATURES
from fosplan.models.estimator import ArtifactFiles, EstimatorParams

__all__ = [
    "FOS_ARTIFACT_KIND",
    "FOS_MAX",
    "LOWER_BOUND_Z",
    "CalibrationResult",
    "CalibrationStep",
    "FOSModel",
    "calibrate_proportional",
    "calibration_loss",
    "confusion",
    "feature_scale",
    "min_fos",
    "proportional",
    "pseudo_fos",
    "threshold_sweep",
]

logger = logging.getLogger(__name__)

#: ``kind`` of a saved :class:`FOSModel` artifact (:mod:`fosplan.data.artifact`).
FOS_ARTIFACT_KIND: Final = "fos-model"
#: Default cap of the pseudo FOS of synthetic points (far from every critical point
#: the ratio P(C_f*) / P(C') grows without bound; the GPR needs a bounded target).
FOS_MAX: Final = 3.0
#: z of the lower confidence bound mean − z·std: 1.645, a one-sided 95 % bound of a
#: Gaussian posterior.
LOWER_BOUND_Z: Final = 1.645

# Hyperparameter bounds of the kernel (inputs are standardized, targets are FOS ~ 1).
_CONSTANT_BOUNDS: Final = (1e-3, 1e3)
_LENGTH_BOUNDS: Final = (1e-2, 1e3)
# α >= 0.5: as α -> 0 the RQ kernel tends to a constant minus α log(1 + d^2/(2αl^2)),
# whose mean extrapolates flat; maximum likelihood drifts there on pseudo-FOS data
# and then calls some runs far past the failure boundary safe (docs/fos.md).
_RQ_ALPHA_BOUNDS: Final = (0.5, 1e3)
_NOISE_BOUNDS: Final = (1e-6, 1.0)
# Diagonal added to K in the Cholesky factorization (sklearn's ``alpha``), FOS^2.
_JITTER: Final = 1e-10
# Query rows per block in predict: keeps the (rows, n_train) kernel block in cache.
_CHUNK: Final = 64
# Elements of one kernel block in the std path (16 MiB of float64).
_STD_BLOCK: Final = 2**21
_INIT_PARAMS: Final = ("constant_value", "length_scale", "rq_alpha", "noise_level",
                       "optimize", "n_restarts_optimizer", "max_train", "max_optimize",
                       "random_state")


def _seed(random_state: int | np.random.Generator | None, rng: np.random.Generator) -> int:
    """An int seed for libraries that take ``int | RandomState`` (sklearn, bayes_opt)."""
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        return int(random_state)
    return int(rng.integers(2**31 - 1))


def _features(name: str, x: object) -> np.ndarray:
    """``x`` as a float array of shape (..., 4); finiteness is checked by the caller."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric: {exc}") from None
    if a.ndim < 1 or a.shape[-1] != N_FEATURES:
        raise ShapeError.expected(name, a.shape, f"(..., {N_FEATURES}) with features "
                                  f"{list(FEATURE_NAMES)}")
    return a


class FOSModel(EstimatorParams, ArtifactFiles):
    """Model 3: Gaussian process regression of the FOS on x = [θ, A, L_l, L_a] (Eq. 10-11).

    The kernel is ``C · RQ + White`` on inputs standardized with the training mean
    and standard deviation::

        k(x_i, x_j) = c (1 + d(x_i, x_j)^2 / (2 α l^2))^(-α) + σ_n^2 δ_ij     (Eq. 11)

    The GP prior has zero mean (Eq. 10, ``normalize_y=False``): far from every
    training point the predicted FOS decays to 0, i.e. unsafe. Unlike scikit-learn's
    GaussianProcessRegressor, which predicts its prior before ``fit``, an unfitted
    FOSModel raises :class:`~fosplan.errors.NotFittedError`.

    Hyperparameter bounds when ``optimize``: c in [1e-3, 1e3] FOS^2, l in [1e-2, 1e3],
    α in [0.5, 1e3] (a smaller α makes the kernel nearly constant and the mean
    extrapolates flat past the critical points), σ_n^2 in [1e-6, 1] FOS^2; the
    initial values must lie within them.

    Parameters
    ----------
    constant_value : float
        Initial c of the ConstantKernel (FOS^2), > 0.
    length_scale : float
        Initial l of Eq. 11, in standardized input units, > 0.
    rq_alpha : float
        Initial α of Eq. 11 (scale mixture), > 0.
    noise_level : float
        Initial σ_n^2 of the WhiteKernel (FOS^2), > 0.
    optimize : bool
        Fit the four hyperparameters by maximizing the log marginal likelihood
        (L-BFGS-B within fixed bounds); False keeps the initial values.
    n_restarts_optimizer : int
        Extra optimizer restarts from random hyperparameters (>= 0).
    max_train : int
        At most this many training points are kept; a larger training set is
        subsampled uniformly without replacement with ``random_state`` (the cost of
        a prediction grows linearly, of ``fit`` cubically, with it).
    max_optimize : int
        The hyperparameters are tuned on a uniform random subset of at most this many
        of the kept points (each likelihood gradient costs O(n^3) and L-BFGS needs
        dozens); the GP is then conditioned on all kept points with those
        hyperparameters fixed.
    random_state : int, numpy.random.Generator or None
        Seeds the subsamples and the optimizer restarts.

    Attributes
    ----------
    x_mean_, x_scale_ : ndarray, shape (4,)
        Standardization of the inputs, in rad, rad, N, N.
    X_train_ : ndarray, shape (n, 4)
        Standardized training inputs kept.
    y_train_ : ndarray, shape (n,)
        Their FOS labels.
    alpha_ : ndarray, shape (n,)
        K^-1 y of the fitted GP (K including the white noise).
    L_ : ndarray, shape (n, n)
        Lower Cholesky factor of K.
    constant_value_, length_scale_, rq_alpha_, noise_level_ : float
        Fitted hyperparameters.
    kernel_ : sklearn.gaussian_process.kernels.Kernel
        The fitted kernel.
    log_marginal_likelihood_ : float
    n_train_ : int
    """

    _param_names = _INIT_PARAMS
    _artifact_kind = FOS_ARTIFACT_KIND

    def __init__(
        self,
        *,
        constant_value: float = 1.0,
        length_scale: float = 1.0,
        rq_alpha: float = 1.0,
        noise_level: float = 1e-3,
        optimize: bool = True,
        n_restarts_optimizer: int = 0,
        max_train: int = 600,
        max_optimize: int = 200,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.constant_value = constant_value
        self.length_scale = length_scale
        self.rq_alpha = rq_alpha
        self.noise_level = noise_level
        self.optimize = optimize
        self.n_restarts_optimizer = n_restarts_optimizer
        self.max_train = max_train
        self.max_optimize = max_optimize
        self.random_state = random_state

    # ------------------------------------------------------------------ validation

    def _validate_params(self) -> None:
        for name, (lo, hi) in (("constant_value", _CONSTANT_BOUNDS),
                               ("length_scale", _LENGTH_BOUNDS), ("rq_alpha", _RQ_ALPHA_BOUNDS),
                               ("noise_level", _NOISE_BOUNDS)):
            v = check_positive(name, getattr(self, name), unit="(kernel hyperparameter)")
            if self.optimize and not lo <= v <= hi:
                raise ValidationError.out_of_range(
                    f"{name} (initial value for the optimizer)", v, lower=lo, upper=hi)
        for name, lo in (("n_restarts_optimizer", 0), ("max_train", 2), ("max_optimize", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValidationError(f"{name} = {v!r} must be an integer >= {lo}")

    def _kernel(self, constant: float, length: float, alpha: float, noise: float,
                *, fixed: bool) -> Any:
        from sklearn.gaussian_process.kernels import (
            ConstantKernel,
            RationalQuadratic,
            WhiteKernel,
        )

        def b(bounds: tuple[float, float]) -> Any:
            return "fixed" if fixed else bounds

        # Eq. 11: rational quadratic, scaled, plus observation noise.
        return (ConstantKernel(constant, b(_CONSTANT_BOUNDS))
                * RationalQuadratic(length_scale=length, alpha=alpha,
                                    length_scale_bounds=b(_LENGTH_BOUNDS),
                                    alpha_bounds=b(_RQ_ALPHA_BOUNDS))
                + WhiteKernel(noise, b(_NOISE_BOUNDS)))

    def fit(self, x: np.ndarray, y: np.ndarray) -> FOSModel:
        """Fit the GP on feature vectors and their FOS.

        Parameters
        ----------
        x : ndarray, shape (N, 4)
            Inputs [θ, A, L_l, L_a] in rad, rad, N, N (finite).
        y : ndarray, shape (N,)
            FOS labels (finite; 1 for critical points, the pseudo FOS for synthetic
            points).

        Returns
        -------
        self
        """
        from sklearn.gaussian_process import GaussianProcessRegressor

        self._validate_params()
        xa = _features("x", x)
        if xa.ndim != 2:
            raise ShapeError.expected("x", xa.shape, f"(N, {N_FEATURES})")
        xa = as_array("x", xa, (None, N_FEATURES))
        n = xa.shape[0]
        ya = as_array("y", y, (n,), unit="(FOS)")
        if n < 2:
            raise ValidationError(f"{n} training point(s) given; FOSModel needs at least 2")
        rng = np.random.default_rng(self.random_state)
        if n > self.max_train:
            keep = np.sort(rng.choice(n, size=int(self.max_train), replace=False))
            logger.info("FOSModel: %d training points subsampled to max_train = %d", n,
                        self.max_train)
            xa, ya = xa[keep], ya[keep]
        mean = xa.mean(axis=0)
        scale = xa.std(axis=0)
        # A constant feature carries no information; keep it unscaled instead of /0.
        scale = np.where(scale > 1e-12 * np.maximum(1.0, np.abs(mean)), scale, 1.0)
        z = (xa - mean) / scale
        kernel = self._kernel(float(self.constant_value), float(self.length_scale),
                              float(self.rq_alpha), float(self.noise_level), fixed=False)
        if self.optimize:
            n_opt = min(z.shape[0], int(self.max_optimize))
            sub = (np.sort(rng.choice(z.shape[0], size=n_opt, replace=False))
                   if n_opt < z.shape[0] else slice(None))
            import warnings

            from sklearn.exceptions import ConvergenceWarning

            tuner = GaussianProcessRegressor(
                kernel=kernel, alpha=_JITTER, optimizer="fmin_l_bfgs_b",
                n_restarts_optimizer=int(self.n_restarts_optimizer),
                normalize_y=False, random_state=_seed(self.random_state, rng),
            )
            with warnings.catch_warnings(record=True) as caught:
                # A hyperparameter at its bound (e.g. the RQ α at its floor of 0.5, or
                # the noise at 1e-6 on noise-free synthetic labels) is expected; log it.
                warnings.simplefilter("always", ConvergenceWarning)
                tuner.fit(z[sub], ya[sub])
            for w in caught:
                if issubclass(w.category, ConvergenceWarning):
                    logger.info("Model 3 hyperparameters: %s", w.message)
                else:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            kernel = tuner.kernel_
        # Condition on every kept point with the hyperparameters held fixed.
        gpr = GaussianProcessRegressor(kernel=kernel, alpha=_JITTER, optimizer=None,
                                       normalize_y=False)  # Eq. 10: zero-mean prior
        gpr.fit(z, ya)
        k = gpr.kernel_
        self._set_fitted(
            x_mean=mean, x_scale=scale, X_train=z, y_train=ya,
            alpha=np.asarray(gpr.alpha_, dtype=np.float64),
            L=np.asarray(gpr.L_, dtype=np.float64),
            constant=float(k.k1.k1.constant_value), length=float(k.k1.k2.length_scale),
            rq_alpha=float(k.k1.k2.alpha), noise=float(k.k2.noise_level),
            lml=float(gpr.log_marginal_likelihood_value_),
        )
        logger.debug("FOSModel fitted on %d points: c = %.4g, l = %.4g, α = %.4g, σ_n² = %.3g, "
                    "log marginal likelihood %.4g", self.n_train_, self.constant_value_,
                    self.length_scale_, self.rq_alpha_, self.noise_level_,
                    self.log_marginal_likelihood_)
        return self

    def _set_fitted(self, *, x_mean: np.ndarray, x_scale: np.ndarray, X_train: np.ndarray,
                    y_train: np.ndarray, alpha: np.ndarray, L: np.ndarray, constant: float,
                    length: float, rq_alpha: float, noise: float, lml: float) -> None:
        self.x_mean_ = readonly(x_mean)
        self.x_scale_ = readonly(x_scale)
        self.X_train_ = readonly(X_train)
        self.y_train_ = readonly(y_train)
        self.alpha_ = readonly(alpha)
        self.L_ = readonly(L)
        self.constant_value_ = constant
        self.length_scale_ = length
        self.rq_alpha_ = rq_alpha
        self.noise_level_ = noise
        self.log_marginal_likelihood_ = lml
        self.n_train_ = int(X_train.shape[0])
        self.kernel_ = self._kernel(constant, length, rq_alpha, noise, fixed=True)
        # Precomputed pieces of the RQ kernel: with c2 = 1 / (2 α l^2),
        # d^2 c2 = |q|^2 c2 + |x|^2 c2 - 2 c2 q·x, and K = c exp(-α log1p(d^2 c2)).
        c2 = 1.0 / (2.0 * rq_alpha * length * length)
        self._c2 = c2
        self._cross = np.ascontiguousarray(X_train.T * (-2.0 * c2))  # (4, n)
        self._xnorm = np.einsum("ij,ij->i", X_train, X_train) * c2  # (n,)
        self._weights = constant * np.asarray(alpha)  # (n,)
        self._L_inv: np.ndarray | None = None

    def _check_fitted(self) -> None:
        if not hasattr(self, "alpha_"):
            raise NotFittedError(
                "FOSModel is not fitted yet; call fit(x, y) or FOSModel.from_artifact first "
                "(an unfitted GP would silently predict its prior)"
            )

    def _kernel_block(self, z: np.ndarray) -> np.ndarray:
        """RQ part of k(z, X_train) / c for standardized queries z (m, 4), shape (m, n)."""
        d = z @ self._cross
        d += self._xnorm
        d += (np.einsum("ij,ij->i", z, z) * self._c2)[:, None]
        np.maximum(d, 0.0, out=d)
        np.log1p(d, out=d)
        d *= -self.rq_alpha_
        np.exp(d, out=d)
        return d

    def predict(
        self, x: np.ndarray, return_std: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Predicted FOS at feature vectors of any leading shape.

        Parameters
        ----------
        x : ndarray, shape (..., 4)
            Inputs [θ, A, L_l, L_a] in rad, rad, N, N, e.g. (T, 4 edges, 4 features)
            for a trajectory (:func:`~fosplan.models.critical.waypoint_features`).
        return_std : bool
            Also return the posterior standard deviation of the latent FOS (without
            the white observation noise σ_n).

        Returns
        -------
        mean : ndarray, shape (...)
            Posterior mean FOS.
        std : ndarray, shape (...)
            Only when ``return_std``: posterior standard deviation, FOS units.
        """
        self._check_fitted()
        xa = _features("x", x)
        lead = xa.shape[:-1]
        flat = xa.reshape(-1, N_FEATURES)
        check_finite("x", xa, unit="(features)")
        z = (flat - self.x_mean_) / self.x_scale_
        m = z.shape[0]
        mean = np.empty(m)
        std = np.empty(m) if return_std else None
        if return_std:
            from scipy.linalg.blas import dtrmm

            if self._L_inv is None:
                from scipy.linalg import solve_triangular

                # L^-1 (lower triangular, Fortran-ordered), computed once per model.
                self._L_inv = np.asfortranarray(
                    solve_triangular(self.L_, np.eye(self.n_train_), lower=True))
        for s in range(0, m, _CHUNK):
            mean[s:s + _CHUNK] = self._kernel_block(z[s:s + _CHUNK]) @ self._weights
        if std is not None:
            # var = c - |L^-1 k*|^2 with k* = c K_RQ (Alg. 2.1 of Rasmussen & Williams,
            # line 5); the white noise is not part of the latent FOS. Larger blocks
            # here: the product with L^-1 is a matrix product that wants many rows.
            rows = max(_CHUNK, _STD_BLOCK // self.n_train_)
            for s in range(0, m, rows):
                k = self._kernel_block(z[s:s + rows])
                k *= self.constant_value_
                # v = L^-1 k*^T by a triangular product (half the flops of a GEMM);
                # k.T is the Fortran-ordered view BLAS wants.
                v = dtrmm(1.0, self._L_inv, k.T, side=0, lower=1)
                var = self.constant_value_ - np.einsum("ij,ij->j", v, v)
                std[s:s + rows] = np.sqrt(np.maximum(var, 0.0))
        if std is None:
            return mean.reshape(lead)
        return mean.reshape(lead), std.reshape(lead)

    def lower_bound(self, x: np.ndarray, z: float = LOWER_BOUND_Z) -> np.ndarray:
        """Conservative FOS: mean − z · std (one-sided 95 % for the default z).

        Parameters
        ----------
        x : ndarray, shape (..., 4)
            Inputs as for :meth:`predict`.
        z : float
            Number of standard deviations (>= 0).

        Returns
        -------
        ndarray, shape (...)
        """
        zz = check_positive("z", z, unit="(standard deviations)", strict=False)
        mean, std = self.predict(x, return_std=True)
        return mean - zz * std

    # ------------------------------------------------------------------ artifacts

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """JSON parameters and arrays that :meth:`from_artifact` turns back into this model.

        Returns
        -------
        params : dict
            Constructor parameters and fitted hyperparameters (JSON-ready).
        arrays : dict of str to ndarray
            ``x_mean``, ``x_scale`` (4,), ``X_train`` (n, 4), ``y_train``, ``alpha``
            (n,) and ``L`` (n, n).
        """
        self._check_fitted()
        init = self.get_params()
        rs = init["random_state"]
        init["random_state"] = int(rs) if isinstance(rs, (int, np.integer)) else None
        params = {
            "model": "FOSModel",
            "features": list(FEATURE_NAMES),
            "init": {k: (v if not isinstance(v, np.generic) else v.item())
                     for k, v in init.items()},
            "kernel": {"constant_value": self.constant_value_,
                       "length_scale": self.length_scale_,
                       "rq_alpha": self.rq_alpha_, "noise_level": self.noise_level_},
            "log_marginal_likelihood": self.log_marginal_likelihood_,
            "n_train": self.n_train_,
        }
        arrays = {"x_mean": np.asarray(self.x_mean_), "x_scale": np.asarray(self.x_scale_),
                  "X_train": np.asarray(self.X_train_), "y_train": np.asarray(self.y_train_),
                  "alpha": np.asarray(self.alpha_), "L": np.asarray(self.L_)}
        return params, arrays

    @classmethod
    def from_artifact(cls, params: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
                      ) -> FOSModel:
        """Rebuild a fitted model from :meth:`to_artifact` output; predictions are identical.

        Raises
        ------
        ArtifactError
            When a parameter or array is missing or inconsistent.
        """
        where = "<FOSModel artifact>"
        try:
            if params.get("model") != "FOSModel":
                raise ArtifactError(where, f"params describe {params.get('model')!r}, "
                                    "not a 'FOSModel'")
            if list(params.get("features", [])) != list(FEATURE_NAMES):
                raise ArtifactError(where, f"features {params.get('features')!r} differ from "
                                    f"{list(FEATURE_NAMES)}")
            kern = params["kernel"]
            hyper = {k: float(kern[k]) for k in ("constant_value", "length_scale",
                                                 "rq_alpha", "noise_level")}
            init = dict(params["init"])
            lml = float(params["log_marginal_likelihood"])
            n = int(params["n_train"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ArtifactError(where, f"malformed FOSModel params: {exc!r}") from None
        unknown = sorted(set(init) - set(_INIT_PARAMS))
        if unknown:
            raise ArtifactError(where, f"unknown FOSModel parameters {unknown}")
        want = {"x_mean": (N_FEATURES,), "x_scale": (N_FEATURES,), "X_train": (n, N_FEATURES),
                "y_train": (n,), "alpha": (n,), "L": (n, n)}
        got: dict[str, np.ndarray] = {}
        for name, shape in want.items():
            if name not in arrays:
                raise ArtifactError(where, f"lacks array {name!r}")
            a = np.asarray(arrays[name])
            if a.shape != shape or a.dtype != np.float64:
                raise ArtifactError(where, f"array {name!r} has shape {a.shape} and dtype "
                                    f"{a.dtype}, expected {shape} float64")
            if not np.isfinite(a).all():
                raise ArtifactError(where, f"array {name!r} holds NaN or infinity")
            got[name] = a
        if any(not (math.isfinite(v) and v > 0) for v in hyper.values()):
            raise ArtifactError(where, f"kernel hyperparameters {hyper} must be finite and > 0")
        model = cls(**init)
        model._set_fitted(
            x_mean=got["x_mean"], x_scale=got["x_scale"], X_train=got["X_train"],
            y_train=got["y_train"], alpha=got["alpha"], L=got["L"],
            constant=hyper["constant_value"], length=hyper["length_scale"],
            rq_alpha=hyper["rq_alpha"], noise=hyper["noise_level"], lml=lml,
        )
        return model


# ---------------------------------------------------------------- synthetic data


def feature_scale(critical: np.ndarray) -> np.ndarray:
    """Per-feature scale s of the proportional function: the mean |C_f| of each feature.

    Parameters
    ----------
    critical : ndarray, shape (n_c, 4)
        Critical points (Eq. 7), rad, rad, N, N.

    Returns
    -------
    ndarray, shape (4,)
        s, in rad, rad, N, N; 1 for a feature that is 0 at every critical point.

    Notes
    -----
    The mean magnitude rather than the standard deviation: the axial load sits near
    m·g at every critical point, so its spread is small and dividing by it would let
    L_a dominate P(C) regardless of E.
    """
    c = as_array("critical", critical, (None, N_FEATURES))
    if c.shape[0] < 1:
        raise ValidationError("critical holds no point; the scale needs at least one")
    s = np.abs(c).mean(axis=0)
    return readonly(np.where(s > 0, s, 1.0))


def proportional(x: np.ndarray, E: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """P(C) = E · (C / s), the proportional function of Sec. IV-C.

    Parameters
    ----------
    x : ndarray, shape (..., 4)
        Feature vectors, rad, rad, N, N.
    E : ndarray, shape (4,)
        Coefficients (> 0), in :data:`FEATURE_NAMES` order.
    scale : ndarray, shape (4,)
        s of :func:`feature_scale`.

    Returns
    -------
    ndarray, shape (...)
        P, dimensionless.
    """
    xa = _features("x", x)
    e = as_array("E", E, (N_FEATURES,))
    s = as_array("scale", scale, (N_FEATURES,))
    return (xa / s) @ e


def pseudo_fos(
    points: np.ndarray,
    critical: np.ndarray,
    E: np.ndarray,
    scale: np.ndarray,
    *,
    fos_max: float = FOS_MAX,
) -> np.ndarray:
    """Pseudo FOS F'(C') = P(C_f*) / P(C') of synthetic points (Sec. IV-C).

    C_f* is the critical point nearest to C' in the scaled feature space C / s: the
    failure state that the waypoint most resembles. F' > 1 when C' is further from
    failure than C_f* along E, < 1 beyond it.

    Parameters
    ----------
    points : ndarray, shape (M, 4)
        Synthetic points C' (finite), rad, rad, N, N.
    critical : ndarray, shape (n_c, 4)
        Critical points C_f.
    E : ndarray, shape (4,)
        Coefficients (> 0).
    scale : ndarray, shape (4,)
        s of :func:`feature_scale` (> 0).
    fos_max : float
        Cap of F' (> 0); also the value where P(C') <= 0.

    Returns
    -------
    ndarray, shape (M,)
        F' in [0, fos_max].
    """
    p = as_array("points", points, (None, N_FEATURES))
    c = as_array("critical", critical, (None, N_FEATURES))
    if c.shape[0] < 1:
        raise ValidationError("critical holds no point; the pseudo FOS needs at least one")
    e = as_array("E", E, (N_FEATURES,))
    if (e <= 0).any():
        i = int(np.argmax(e <= 0))
        raise ValidationError(f"E[{i}] ({FEATURE_NAMES[i]}) = {e[i]:g} must be > 0")
    s = as_array("scale", scale, (N_FEATURES,))
    if (s <= 0).any():
        i = int(np.argmax(s <= 0))
        raise ValidationError(f"scale[{i}] ({FEATURE_NAMES[i]}) = {s[i]:g} must be > 0")
    cap = check_positive("fos_max", fos_max, unit="(FOS)")
    ps, cs = p / s, c / s
    d2 = (np.einsum("ij,ij->i", ps, ps)[:, None] + np.einsum("ij,ij->i", cs, cs)[None, :]
          - 2.0 * ps @ cs.T)
    nearest = np.argmin(d2, axis=1)
    num = cs[nearest] @ e  # P(C_f*)
    den = ps @ e  # P(C')
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(den > 1e-12 * np.abs(num), num / den, cap)
    return np.clip(f, 0.0, cap)


# ---------------------------------------------------------------- evaluation


def _outcomes(fos_min: np.ndarray, dropped: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = as_array("fos_min", fos_min, (None,), unit="(FOS)")
    d = np.asarray(dropped)
    if d.shape != f.shape:
        raise ShapeError.expected("dropped", d.shape, f"{f.shape} like fos_min")
    if d.dtype != np.bool_:
        if d.size and not np.isin(d, (0, 1)).all():
            raise ValidationError(f"dropped must be booleans, got values {np.unique(d)[:5]}")
        d = d.astype(bool)
    return f, d


def _threshold(threshold: float) -> float:
    try:
        t = float(threshold)
    except (TypeError, ValueError):
        raise ValidationError(f"threshold = {threshold!r} is not a number (FOS)") from None
    if not math.isfinite(t):
        raise ValidationError(f"threshold = {t} (FOS) is not finite")
    return t


def confusion(fos_min: np.ndarray, dropped: np.ndarray, threshold: float = 1.0
              ) -> dict[str, float]:
    """Predicted safe/unsafe against survived/dropped, and the F1 score (Table III).

    An experiment is predicted *safe* when its minimum FOS over waypoints and edges
    is >= ``threshold``. The positive class is "predicted safe and survived".

    Parameters
    ----------
    fos_min : ndarray, shape (n,)
        Minimum predicted FOS of each experiment (:func:`min_fos`).
    dropped : ndarray of bool, shape (n,)
        True when the package left the gripper.
    threshold : float
        Safety threshold on the FOS (the paper's conservative choice: 1.06).

    Returns
    -------
    dict
        ``safe_and_survived`` (TP), ``safe_but_dropped`` (FP, the dangerous error),
        ``unsafe_but_survived`` (FN), ``unsafe_and_dropped`` (TN), as int counts, and
        ``f1`` = 2 TP / (2 TP + FP + FN) (0.0 when there is no TP, FP or FN).
    """
    f, d = _outcomes(fos_min, dropped)
    safe = f >= _threshold(threshold)
    tp = int((safe & ~d).sum())
    fp = int((safe & d).sum())
    fn = int((~safe & ~d).sum())
    tn = int((~safe & d).sum())
    den = 2 * tp + fp + fn
    return {"safe_and_survived": tp, "safe_but_dropped": fp, "unsafe_but_survived": fn,
            "unsafe_and_dropped": tn, "f1": 2.0 * tp / den if den else 0.0}


def threshold_sweep(fos_min: np.ndarray, dropped: np.ndarray, thresholds: Sequence[float]
                    ) -> list[dict[str, float]]:
    """:func:`confusion` at each threshold, with the key ``threshold`` added.

    Returns
    -------
    list of dict
        One row per threshold, in the given order.
    """
    ts = as_array("thresholds", thresholds, (None,), unit="(FOS)")
    return [{"threshold": float(t), **confusion(fos_min, dropped, float(t))} for t in ts]


def calibration_loss(fos_min: np.ndarray, dropped: np.ndarray, *, lam: float = 1.0,
                     threshold: float = 1.0) -> float:
    """Loss of Eq. 8 on experiments with minimum FOS ``fos_min``.

    Loss = Σ_TN σ(F_i − t) − Σ_TP σ(F_i − t) + λ (|FP| + |FN|), σ the logistic
    function and t the threshold (1 in the paper). TP: predicted safe
    (F_i >= t) and survived; TN: predicted unsafe and dropped; FP: predicted safe but
    dropped; FN: predicted unsafe but survived.

    Parameters
    ----------
    fos_min : ndarray, shape (n,)
        Minimum predicted FOS per experiment.
    dropped : ndarray of bool, shape (n,)
    lam : float
        λ, penalty per misclassified experiment (>= 0).
    threshold : float
        t.

    Returns
    -------
    float
        Lower is better.
    """
    f, d = _outcomes(fos_min, dropped)
    lam_ = check_positive("lam", lam, unit="(per experiment)", strict=False)
    t = _threshold(threshold)
    safe = f >= t
    sig = 0.5 * (1.0 + np.tanh(0.5 * (f - t)))  # σ(F - t), overflow-free
    tp, tn = safe & ~d, ~safe & d
    fp, fn = safe & d, ~safe & ~d
    return float(sig[tn].sum() - sig[tp].sum() + lam_ * (fp.sum() + fn.sum()))


def min_fos(model: FOSModel, experiments: Sequence[np.ndarray], *, z: float = 0.0
            ) -> np.ndarray:
    """Minimum predicted FOS of each experiment over its waypoints and edges.

    Parameters
    ----------
    model : FOSModel
        Fitted Model 3.
    experiments : sequence of ndarray, each shape (T_i, J, 4) or (T_i, 4)
        Features of each experiment. Rows with a non-finite feature (e.g. no
        curvature after a drop) are skipped.
    z : float
        0 for the mean FOS; > 0 for the conservative :meth:`FOSModel.lower_bound`.

    Returns
    -------
    ndarray, shape (n,)
    """
    zz = check_positive("z", z, unit="(standard deviations)", strict=False)
    out = np.empty(len(experiments))
    for i, feats in enumerate(experiments):
        rows = _features(f"experiments[{i}]", feats).reshape(-1, N_FEATURES)
        rows = rows[np.isfinite(rows).all(axis=1)]
        if rows.shape[0] == 0:
            raise ValidationError(f"experiments[{i}] holds no finite feature row")
        pred = model.predict(rows) if zz == 0 else model.lower_bound(rows, z=zz)
        out[i] = pred.min()
    return out


# ---------------------------------------------------------------- calibration


class CalibrationStep(NamedTuple):
    """One evaluation of the calibration objective."""

    E: np.ndarray
    """Coefficients tried, shape (4,)."""
    loss: float
    """Eq. 8 on the validation experiments."""


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Outcome of :func:`calibrate_proportional`.

    Attributes
    ----------
    E : ndarray, shape (4,)
        Best coefficients, :data:`FEATURE_NAMES` order, E[1] (amplitude) = 1.
    loss : float
        Eq. 8 at ``E``.
    history : tuple of CalibrationStep
        Every evaluation, in order.
    model : FOSModel
        Model 3 fitted on the critical and synthetic points labelled with ``E``.
    scale : ndarray, shape (4,)
        s used by the proportional function, rad, rad, N, N.
    validation_fos_min : ndarray, shape (n_val,)
        Minimum predicted FOS (mean) of each validation experiment under ``model``.
    validation_dropped : ndarray of bool, shape (n_val,)
    n_critical, n_synthetic : int
        Training points of each evaluation.
    """

    E: np.ndarray
    loss: float
    history: tuple[CalibrationStep, ...]
    model: FOSModel
    scale: np.ndarray
    validation_fos_min: np.ndarray
    validation_dropped: np.ndarray
    n_critical: int
    n_synthetic: int


def _readonly_bool(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=bool, copy=True)
    out.setflags(write=False)
    return out


def _validation(validation_sets: Sequence[tuple[np.ndarray, bool]]
                ) -> tuple[list[np.ndarray], np.ndarray]:
    feats: list[np.ndarray] = []
    dropped: list[bool] = []
    for i, item in enumerate(validation_sets):
        try:
            f, d = item
        except (TypeError, ValueError):
            raise ValidationError(
                f"validation_sets[{i}] must be a pair (features (T, J, 4), dropped)"
            ) from None
        a = _features(f"validation_sets[{i}] features", f).reshape(-1, N_FEATURES)
        a = a[np.isfinite(a).all(axis=1)]
        if a.shape[0] == 0:
            raise ValidationError(f"validation_sets[{i}] holds no finite feature row")
        if not isinstance(d, (bool, np.bool_)) and d not in (0, 1):
            raise ValidationError(f"validation_sets[{i}] dropped = {d!r} is not a bool")
        feats.append(a)
        dropped.append(bool(d))
    if not feats:
        raise ValidationError("validation_sets is empty; Eq. 8 needs experiments")
    return feats, np.asarray(dropped)


def calibrate_proportional(
    critical: np.ndarray,
    synthetic_pool: np.ndarray,
    validation_sets: Sequence[tuple[np.ndarray, bool]],
    *,
    lam: float = 1.0,
    n_iter: int = 25,
    init_points: int = 5,
    bounds: tuple[float, float] = (0.05, 5.0),
    n_synthetic: int = 300,
    fos_max: float = FOS_MAX,
    threshold: float = 1.0,
    probe: Sequence[Sequence[float]] | None = ((1.0, 1.0, 1.0, 1.0),),
    scale: np.ndarray | None = None,
    model_params: Mapping[str, Any] | None = None,
    retune: bool = False,
    blas_threads: int | None = 1,
    random_state: int | np.random.Generator | None = None,
) -> CalibrationResult:
    """Search the coefficients E of the proportional function by Bayesian optimisation.

    Each evaluation labels the synthetic points with the pseudo FOS of E
    (:func:`pseudo_fos`), fits a :class:`FOSModel` on the critical points (FOS 1)
    and the synthetic points, predicts the minimum FOS of each validation
    experiment and scores Eq. 8 (:func:`calibration_loss`). E[1] (amplitude) is
    fixed to 1 (P only matters up to a factor); the other three are searched in
    log space within ``bounds``.

    Parameters
    ----------
    critical : ndarray, shape (n_c, 4)
        Critical points C_f (Eq. 7) of failed transports, rad, rad, N, N.
    synthetic_pool : ndarray, shape (..., 4)
        Feature vectors of waypoints (and edges) of successful transports; rows
        with a non-finite value are dropped.
    validation_sets : sequence of (ndarray (T_i, J, 4), bool)
        Features of each validation experiment and whether it dropped.
    lam : float
        λ of Eq. 8 (>= 0).
    n_iter : int
        Bayesian optimisation steps after the initial points (>= 0).
    init_points : int
        Random initial evaluations (>= 0; with ``probe``, at least one evaluation
        must happen).
    bounds : (float, float)
        Range of E[0], E[2], E[3] (0 < low < high).
    n_synthetic : int
        Synthetic points drawn once from the pool (bounds the cost of an
        evaluation: a fit is cubic in n_c + n_synthetic).
    fos_max : float
        Cap of the pseudo FOS.
    threshold : float
        FOS threshold of "predicted safe" in Eq. 8 (1 in the paper).
    probe : sequence of 4-vectors, optional
        E vectors evaluated first (rescaled so that E[1] = 1; clipped to
        ``bounds``), e.g. the paper's [0.28, 1, 0.73, 1.04].
    scale : ndarray, shape (4,), optional
        s of the proportional function; default :func:`feature_scale` of
        ``critical``.
    model_params : mapping, optional
        Parameters of the :class:`FOSModel` fitted at each evaluation.
    retune : bool
        Re-optimize the GP hyperparameters at every evaluation (as the paper's
        "GPR trainer" may). Default False: they are tuned at the first evaluation
        (the first ``probe``) and held fixed afterwards, which makes an evaluation
        one Cholesky factorization and the objective a smoother function of E.
    blas_threads : int or None
        BLAS threads during the search (default 1: its matrices are small, and
        multi-threaded BLAS on small factorizations is slower, badly so on a busy
        machine); None leaves the BLAS setting alone.
    random_state : int, numpy.random.Generator or None
        Seeds the synthetic subsample, the optimizer and the models.

    Returns
    -------
    CalibrationResult
    """
    from bayes_opt import BayesianOptimization

    crit = as_array("critical", critical, (None, N_FEATURES))
    if crit.shape[0] < 1:
        raise ValidationError("critical holds no point; calibration needs at least one")
    pool = _features("synthetic_pool", synthetic_pool).reshape(-1, N_FEATURES)
    pool = pool[np.isfinite(pool).all(axis=1)]
    if pool.shape[0] == 0:
        raise ValidationError("synthetic_pool holds no finite feature row")
    val_feats, val_dropped = _validation(validation_sets)
    lam_ = check_positive("lam", lam, unit="(per experiment)", strict=False)
    if len(bounds) != 2:
        raise ValidationError(f"bounds = {bounds!r} must be a pair (low, high)")
    lo, hi = (check_positive(f"bounds[{i}]", b, unit="(coefficient)") for i, b in
              enumerate(bounds))
    if not lo < hi:
        raise ValidationError(f"bounds = ({lo:g}, {hi:g}) must satisfy low < high")
    for name, v, least in (("n_iter", n_iter, 0), ("init_points", init_points, 0),
                           ("n_synthetic", n_synthetic, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
            raise ValidationError(f"{name} = {v!r} must be an integer >= {least}")
    probes = [as_array(f"probe[{i}]", p, (N_FEATURES,)) for i, p in enumerate(probe or ())]
    for i, p in enumerate(probes):
        if (p <= 0).any():
            raise ValidationError(f"probe[{i}] = {p.tolist()} must be > 0 component-wise")
    if blas_threads is not None and (isinstance(blas_threads, bool) or not isinstance(
            blas_threads, (int, np.integer)) or blas_threads < 1):
        raise ValidationError(f"blas_threads = {blas_threads!r} must be None or an int >= 1")
    if init_points + n_iter + len(probes) == 0:
        raise ValidationError("init_points + n_iter + len(probe) is 0: nothing to evaluate")
    s = feature_scale(crit) if scale is None else as_array("scale", scale, (N_FEATURES,))
    if (s <= 0).any():
        raise ValidationError(f"scale = {s.tolist()} must be > 0 component-wise")
    rng = np.random.default_rng(random_state)
    if pool.shape[0] > n_synthetic:
        pool = pool[np.sort(rng.choice(pool.shape[0], size=int(n_synthetic), replace=False))]
    x_train = np.vstack([crit, pool])
    mparams = dict(model_params or {})
    mparams.setdefault("random_state", _seed(random_state, rng))
    mparams.setdefault("max_train", max(600, x_train.shape[0]))
    FOSModel(**mparams)._validate_params()
    n_eval = len(probes) + int(init_points) + int(n_iter)
    history: list[CalibrationStep] = []
    best: dict[str, Any] = {}

    def coefficients(log_theta: float, log_lateral: float, log_axial: float) -> np.ndarray:
        return 10.0 ** np.array([log_theta, 0.0, log_lateral, log_axial])

    def objective(log_theta: float, log_lateral: float, log_axial: float) -> float:
        e = coefficients(log_theta, log_lateral, log_axial)
        y = np.concatenate([np.ones(crit.shape[0]),
                            pseudo_fos(pool, crit, e, s, fos_max=fos_max)])
        model = FOSModel(**mparams).fit(x_train, y)
        if not retune and mparams.get("optimize", True):
            # Hold the hyperparameters of the first evaluation for the rest of the search.
            mparams.update(optimize=False, constant_value=model.constant_value_,
                           length_scale=model.length_scale_, rq_alpha=model.rq_alpha_,
                           noise_level=model.noise_level_)
        fmin = min_fos(model, val_feats)
        loss = calibration_loss(fmin, val_dropped, lam=lam_, threshold=threshold)
        history.append(CalibrationStep(E=readonly(e), loss=loss))
        logger.info("calibration %d/%d: E = %s, loss %.4f", len(history), n_eval,
                    np.round(e, 3).tolist(), loss)
        if not best or loss < best["loss"]:
            best.update(loss=loss, E=e, model=model, fos_min=fmin)
        return -loss

    llo, lhi = math.log10(lo), math.log10(hi)
    pbounds = {k: (llo, lhi) for k in ("log_theta", "log_lateral", "log_axial")}
    opt = BayesianOptimization(f=objective, pbounds=pbounds, random_state=_seed(random_state,
                               rng), verbose=0, allow_duplicate_points=True)
    for p in probes:
        q = np.clip(np.log10(p / p[1]), llo, lhi)
        opt.probe({"log_theta": q[0], "log_lateral": q[2], "log_axial": q[3]}, lazy=True)
    if blas_threads is None:
        opt.maximize(init_points=int(init_points), n_iter=int(n_iter))
    else:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=int(blas_threads), user_api="blas"):
            opt.maximize(init_points=int(init_points), n_iter=int(n_iter))
    logger.info("calibration done after %d evaluations: E = %s, loss %.4f", len(history),
                np.round(best["E"], 3).tolist(), best["loss"])
    return CalibrationResult(
        E=readonly(best["E"]), loss=float(best["loss"]), history=tuple(history),
        model=best["model"], scale=readonly(s), validation_fos_min=readonly(best["fos_min"]),
        validation_dropped=_readonly_bool(val_dropped), n_critical=int(crit.shape[0]),
        n_synthetic=int(pool.shape[0]),
    )
