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
* :mod:`fosplan.models.pseudo_labels`: the proportional function P(C) = E · (C / s)
  and the pseudo FOS F'(C') = P(C_f*) / P(C') of synthetic points, C_f* the critical
  point nearest to C'.
* :mod:`fosplan.models.fos_calibration`: Bayesian optimisation of E against the loss
  of Eq. 8 on validation experiments, and the safe/unsafe against survived/dropped
  table of Sec. VI-B (Table III) with its F1.

Where the paper is vague, the choices are documented in ``docs/fos.md``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from fosplan.core.checks import as_array, check_finite, check_positive, readonly
from fosplan.core.compiled import NUMBA_AVAILABLE
from fosplan.errors import ArtifactError, ShapeError, ValidationError
from fosplan.models.critical import FEATURE_NAMES, N_FEATURES
from fosplan.models.estimator import (
    ArtifactFiles,
    Estimator,
    artifact_fields,
    artifact_float_arrays,
    artifact_number,
    check_artifact_params,
    check_fitted,
    json_params,
)

__all__ = [
    "FOS_ARTIFACT_KIND",
    "FOS_MAX",
    "LOWER_BOUND_Z",
    "FOSModel",
    "check_features",
    "int_seed",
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
# Range of every kernel hyperparameter of a loaded model: the inputs are standardized,
# so a scale, length or noise outside [1e-6, 1e6] makes a degenerate kernel (the
# optimizer's own bounds above lie inside).
_LOADED_HYPER_RANGE: Final = (1e-6, 1e6)
# Most training points of a loaded model: L is n x n float64, 200 MB at 5000, within the
# 256 MiB that an artifact's arrays may take (fosplan.data.npz).
_MAX_LOADED_TRAIN: Final = 5000
# Diagonal added to K in the Cholesky factorization (sklearn's ``alpha``), FOS^2.
_JITTER: Final = 1e-10
# Query rows per block in predict: keeps the (rows, n_train) kernel block in cache.
_CHUNK: Final = 64
# Elements of one kernel block in the numpy std path (16 MiB of float64).
_STD_BLOCK: Final = 2**21
# Query rows per kernel block in the compiled std path (one triangular product each):
# for ~300 training points, 800 rows (200 waypoints x 4 edges, 2.1 MB) in one block
# took 1.77 ms with two BLAS threads, against 1.93 ms in blocks of 256; larger blocks
# time alike (2400 rows: 5.26 ms in blocks of 800, 5.25 ms in blocks of 1200).
_STD_ROWS: Final = 800
# Whether the compiled kernel block (fosplan.models.fos_kernels) can run.
_COMPILED: Final = NUMBA_AVAILABLE


def int_seed(random_state: int | np.random.Generator | None, rng: np.random.Generator) -> int:
    """An int seed for libraries that take ``int | RandomState`` (sklearn, bayes_opt)."""
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        return int(random_state)
    return int(rng.integers(2**31 - 1))


def check_features(name: str, x: object) -> np.ndarray:
    """``x`` as a float array of shape (..., 4); finiteness is checked by the caller."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric: {exc}") from None
    if a.ndim < 1 or a.shape[-1] != N_FEATURES:
        raise ShapeError.expected(name, a.shape, f"(..., {N_FEATURES}) with features "
                                  f"{list(FEATURE_NAMES)}")
    return a


class FOSModel(Estimator, ArtifactFiles):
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

    _artifact_kind = FOS_ARTIFACT_KIND
    _fitted_attribute = "alpha_"
    _fit_advice = ("call fit(x, y) or FOSModel.from_artifact first (an unfitted GP would "
                   "silently predict its prior)")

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
        xa = check_features("x", x)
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
                normalize_y=False, random_state=int_seed(self.random_state, rng),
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
        if not self.__sklearn_is_fitted__():  # the same test, without sklearn's call
            check_fitted(self)
        xa = check_features("x", x)
        lead = xa.shape[:-1]
        flat = xa.reshape(-1, N_FEATURES)
        check_finite("x", xa, unit="(features)")
        z = (flat - self.x_mean_) / self.x_scale_
        mean, std = self._posterior(np.ascontiguousarray(z), return_std)
        if std is None:
            return mean.reshape(lead)
        return mean.reshape(lead), std.reshape(lead)

    def _inverse_factor(self) -> np.ndarray:
        """L^-1 (lower triangular, Fortran-ordered), computed once per model."""
        if self._L_inv is None:
            from scipy.linalg import solve_triangular

            self._L_inv = np.asfortranarray(
                solve_triangular(self.L_, np.eye(self.n_train_), lower=True))
        return self._L_inv

    def _posterior(self, z: np.ndarray, return_std: bool
                   ) -> tuple[np.ndarray, np.ndarray | None]:
        """Posterior mean and (optionally) std at standardized queries z (m, 4), FOS.

        At α = 1/2 (the bound the fits reach) with Model 3's four inputs, the mean takes
        one kernel row at a time without storing it
        (:func:`~fosplan.models.fos_kernels.rq_mean`); with the std, the same loop also
        stores the kernel block the std needs
        (:func:`~fosplan.models.fos_kernels.rq_mean_block`), so that both calls give the
        same mean bit for bit. At other α one kernel block per slice of queries
        (:func:`~fosplan.models.fos_kernels.rq_block`) serves the mean and the std.
        :meth:`_posterior_reference` is the numpy path they are tested against.
        """
        if not _COMPILED:
            return self._posterior_reference(z, return_std)
        from scipy.linalg.blas import dtrmm

        from fosplan.models.fos_kernels import posterior_std, rq_block, rq_mean, rq_mean_block

        m = z.shape[0]
        mean = np.empty(m)
        half = self.rq_alpha_ == 0.5 and z.shape[1] == N_FEATURES
        if half and not return_std:
            rq_mean(z, self._cross, self._xnorm, self._c2, self._weights, mean)
            return mean, None
        std = np.empty(m) if return_std else None
        rows = _STD_ROWS if return_std else max(_CHUNK, _STD_BLOCK // self.n_train_)
        block = np.empty((min(rows, m), self.n_train_))
        for s in range(0, m, rows):
            zs = z[s:s + rows]
            k = block[:zs.shape[0]]
            if half:
                rq_mean_block(zs, self._cross, self._xnorm, self._c2, self._weights, k,
                              mean[s:s + rows])
            elif not rq_block(zs, self._cross, self._xnorm, self._c2, self.rq_alpha_, 1.0,
                              k, self._weights, mean[s:s + rows]):
                np.log1p(k, out=k)
                k *= -self.rq_alpha_
                np.exp(k, out=k)
                mean[s:s + rows] = k @ self._weights
            if std is not None:
                # var = c - |L^-1 k*|^2, k* = c k (Alg. 2.1 of Rasmussen & Williams, line
                # 5), by a triangular product (half the flops of a GEMM) that scales by c
                # and overwrites the block in place (k.T is the Fortran-ordered view BLAS
                # wants; a copy of it would cost as much as the kernel block).
                v = dtrmm(self.constant_value_, self._inverse_factor(), k.T, side=0,
                          lower=1, overwrite_b=1)
                posterior_std(v.T, self.constant_value_, std[s:s + rows])
        return mean, std

    def _posterior_reference(self, z: np.ndarray, return_std: bool
                             ) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`_posterior` in numpy (:meth:`_kernel_block`): the reference path."""
        from scipy.linalg.blas import dtrmm

        m = z.shape[0]
        mean = np.empty(m)
        std = np.empty(m) if return_std else None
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
                v = dtrmm(1.0, self._inverse_factor(), k.T, side=0, lower=1)
                var = self.constant_value_ - np.einsum("ij,ij->j", v, v)
                std[s:s + rows] = np.sqrt(np.maximum(var, 0.0))
        return mean, std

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
        check_fitted(self)
        init = self.get_params()
        rs = init["random_state"]
        init["random_state"] = int(rs) if isinstance(rs, (int, np.integer)) else None
        params = {
            "model": "FOSModel",
            "features": list(FEATURE_NAMES),
            "init": json_params(init),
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
        """Rebuild a fitted GP from :meth:`to_artifact` output; predictions are identical.

        Raises
        ------
        ArtifactError
            When the parameters describe another model or other features, a field or
            array is missing or malformed, an array has another shape than ``n_train``
            implies, a constructor parameter is invalid, a kernel hyperparameter is
            outside [1e-6, 1e6], ``n_train`` is outside [2, max_train], a feature scale
            is not > 0 or ``L`` has a diagonal entry <= 0.
        """
        where = "<FOSModel artifact>"
        with artifact_fields(where, params, "FOSModel", FEATURE_NAMES):
            kern = params["kernel"]
            if not isinstance(kern, dict) or not isinstance(params["init"], dict):
                raise ArtifactError(where, "kernel and init must be objects")
            lo, hi = _LOADED_HYPER_RANGE
            hyper = {k: float(artifact_number(where, kern, k, lower=lo, upper=hi,
                                              name=f"kernel.{k}"))
                     for k in ("constant_value", "length_scale", "rq_alpha", "noise_level")}
            init = dict(params["init"])
            lml = float(artifact_number(where, params, "log_marginal_likelihood"))
            n = artifact_number(where, params, "n_train", lower=2, upper=_MAX_LOADED_TRAIN,
                                integer=True)
        check_artifact_params(where, "FOSModel", init, cls._get_param_names())
        model = cls(**init)
        try:
            model._validate_params()
        except ValidationError as exc:
            raise ArtifactError(where, f"invalid FOSModel parameters: {exc}") from None
        if n > model.max_train:
            raise ArtifactError(where, f"n_train = {n} exceeds max_train = {model.max_train}")
        got = artifact_float_arrays(where, arrays, {
            "x_mean": (N_FEATURES,), "x_scale": (N_FEATURES,), "X_train": (n, N_FEATURES),
            "y_train": (n,), "alpha": (n,), "L": (n, n)})
        if (got["x_scale"] <= 0).any():
            raise ArtifactError(where, f"x_scale = {got['x_scale'].tolist()} must be > 0")
        if (np.diag(got["L"]) <= 0).any():
            raise ArtifactError(where, "L is not a Cholesky factor: its diagonal must be > 0")
        model._set_fitted(
            x_mean=got["x_mean"], x_scale=got["x_scale"], X_train=got["X_train"],
            y_train=got["y_train"], alpha=got["alpha"], L=got["L"],
            constant=hyper["constant_value"], length=hyper["length_scale"],
            rq_alpha=hyper["rq_alpha"], noise=hyper["noise_level"], lml=lml,
        )
        return model
