"""Model 2: envelope A of the oscillation of the edge curvatures (Eq. 4-6 of the paper).

The package swings like a driven pendulum; Model 2 predicts the envelope A(t) of the
dynamic part θ_j - θ_j^s of each edge curvature rather than its phase, so that the
predicted dynamic curvature is θ̂_j = A + θ_j^s (Sec. IV-B).

:class:`AmplitudeModel` fits the sparse map A = Ξ Θ(X, U) of Eq. 5-6 with PySINDy's
libraries and its STLSQ optimizer. This is a *static* regression Θ(X, U) -> A (no
time derivative is identified), so the optimizer is fitted on the library matrix;
plain STLSQ takes PySINDy's steps on the Gram matrix ΘᵀΘ, formed once for every λ
of the validation grid (same coefficients to round-off, tested against PySINDy).
Its pieces live beside it:

* :mod:`fosplan.models.envelope`: :func:`amplitude_envelope` measures A from a
  recording (Hilbert transform [20]), the training target;
* :mod:`fosplan.models.amplitude_inputs`: :func:`control_features` and
  :func:`package_features` build the inputs U and X of Eq. 4;
* :mod:`fosplan.models.amplitude_library`: the library Θ of Eq. 5 and the direct
  evaluation of the terms a fit kept.

They are re-exported here.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any, Final

import numpy as np

from fosplan.core.checks import check_positive
from fosplan.errors import ArtifactError, ShapeError, ValidationError
from fosplan.models.amplitude_inputs import (
    CONTROL_CHANNELS,
    CONTROL_FEATURES,
    INERTIAL_CHANNELS,
    N_CONTROL_PER_WAYPOINT,
    PACKAGE_FEATURE_NAMES,
    channels_of,
    control_feature_names,
    control_features,
    input_names,
    package_features,
)
from fosplan.models.amplitude_library import KernelTerms, LibrarySpec, compile_active_terms
from fosplan.models.envelope import amplitude_envelope
from fosplan.models.estimator import (
    ArtifactFiles,
    Estimator,
    artifact_fields,
    artifact_number,
    check_fitted,
)

__all__ = [
    "AMPLITUDE_ARTIFACT_KIND",
    "CONTROL_CHANNELS",
    "CONTROL_FEATURES",
    "INERTIAL_CHANNELS",
    "N_CONTROL_PER_WAYPOINT",
    "OPTIMIZERS",
    "PACKAGE_FEATURE_NAMES",
    "AmplitudeModel",
    "amplitude_envelope",
    "channels_of",
    "control_feature_names",
    "control_features",
    "package_features",
]

logger = logging.getLogger(__name__)

#: Optimizers of :class:`AmplitudeModel` (``optimizer``).
OPTIMIZERS: Final = ("stlsq", "ensemble")
#: ``kind`` of a saved :class:`AmplitudeModel` artifact (:mod:`fosplan.data.artifact`).
AMPLITUDE_ARTIFACT_KIND: Final = "amplitude-model"
#: Most package features (X columns) and input columns (X and U) of a loaded Model 2:
#: 16 and 1024 (the shipped model has 3 and 98; the library is rebuilt from them on load).
_MAX_X_FEATURES: Final = 16
_MAX_INPUTS: Final = 1024


#: Iterations of STLSQ at most (PySINDy's default ``max_iter``).
_STLSQ_MAX_ITER: Final = 20


class _GramRows:
    """Rows (Θ, A) of one STLSQ fit, solved through the Gram matrix ΘᵀΘ of their columns.

    PySINDy's ``STLSQ`` fits ridge regressions on the unit-RMS columns of Θ that
    survive each threshold, every one from the rows; :meth:`stlsq` takes the same
    steps on the Gram matrix instead. ΘᵀΘ and ΘᵀA are formed once per row set (the
    sum of those of its parts when they are known) and serve every λ and every
    iteration; the first ridge step, on every column, is the same for every λ and is
    solved once per penalty. Only the final unpenalised refit (``unbias``) reads the
    rows again, on the kept columns, as PySINDy does.

    Parameters
    ----------
    theta : ndarray, shape (N, n_terms)
        Library matrix Θ of the rows.
    a : ndarray, shape (N,)
        Envelope of the rows, rad.
    gram : callable, optional
        Returns (ΘᵀΘ, ΘᵀA) of shapes (n_terms, n_terms) and (n_terms,) when asked
        (the default computes them from the rows).
    """

    def __init__(self, theta: np.ndarray, a: np.ndarray,
                 gram: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None) -> None:
        self.theta, self.a = theta, a
        self._gram_of = gram
        self._gram: tuple[np.ndarray, np.ndarray] | None = None
        self._scaled: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # PySINDy's scaling: columns of zero RMS are left out (coefficient 0)
        rms = np.sqrt(np.mean(theta**2, axis=0))
        self.keep = rms > 1e-12 * max(float(rms.max()), 1.0) if rms.size else rms > 0
        self.rms = rms[self.keep]

    @property
    def n_rows(self) -> int:
        """Rows N."""
        return int(self.a.shape[0])

    def gram(self) -> tuple[np.ndarray, np.ndarray]:
        """(ΘᵀΘ, ΘᵀA), shapes (n_terms, n_terms) and (n_terms,), computed once."""
        if self._gram is None:
            self._gram = (self._gram_of() if self._gram_of is not None else
                          (self.theta.T @ self.theta, self.theta.T @ self.a))
        return self._gram

    def with_rows(self, other: _GramRows, theta: np.ndarray, a: np.ndarray) -> _GramRows:
        """The rows of ``self`` and ``other`` together, given as (``theta``, ``a``)."""
        def gram() -> tuple[np.ndarray, np.ndarray]:
            (g1, m1), (g2, m2) = self.gram(), other.gram()
            return g1 + g2, m1 + m2

        return _GramRows(theta, a, gram)

    def without(self, other: _GramRows, theta: np.ndarray, a: np.ndarray) -> _GramRows:
        """The rows of ``self`` that are not those of ``other``, given as (``theta``, ``a``)."""
        def gram() -> tuple[np.ndarray, np.ndarray]:
            (g1, m1), (g2, m2) = self.gram(), other.gram()
            return g1 - g2, m1 - m2

        return _GramRows(theta, a, gram)

    def _unit_rms(self, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gram matrix and moment of the unit-RMS kept columns, and the first ridge step."""
        if alpha not in self._scaled:
            g, m = self.gram()
            k = self.keep
            gs = g[np.ix_(k, k)] / np.outer(self.rms, self.rms)
            ms = m[k] / self.rms
            self._scaled[alpha] = (gs, ms, _ridge(gs, ms, alpha))
        return self._scaled[alpha]

    def stlsq(self, lam: float, alpha: float, unbias: bool) -> np.ndarray | None:
        """Coefficients of PySINDy's ``STLSQ(lam, alpha, unbias)`` in original units.

        Parameters
        ----------
        lam : float
            Threshold on the unit-RMS coefficients, rad.
        alpha : float
            Ridge penalty on the unit-RMS columns (> 0; PySINDy's ``alpha``).
        unbias : bool
            Unpenalised least-squares refit on the kept terms.

        Returns
        -------
        ndarray, shape (n_terms,) or None
            None when a penalised Gram matrix is not numerically positive definite
            (the caller then runs PySINDy).
        """
        n = int(self.keep.sum())
        coef = np.zeros(self.theta.shape[1])
        if n == 0:
            return coef
        try:
            gs, ms, first = self._unit_rms(alpha)
        except np.linalg.LinAlgError:
            return None
        # STLSQ's loop (pysindy.optimizers.STLSQ._reduce): ridge on the kept columns,
        # then the coefficients below λ are dropped; it stops when no column was ever
        # dropped or the kept set repeats. Its initial least-squares guess only enters
        # that test through which of its entries are zero: none are on a dense Θ.
        ind = np.ones(n, dtype=bool)
        last = np.ones(n, dtype=bool)
        c = np.zeros(n)
        for it in range(_STLSQ_MAX_ITER):
            if not ind.any():
                c = np.zeros(n)
                break
            sub = np.flatnonzero(ind)
            if it == 0:
                step = first
            else:
                try:
                    step = _ridge(gs[np.ix_(sub, sub)], ms[sub], alpha)
                except np.linalg.LinAlgError:
                    return None
            c = np.zeros(n)
            c[sub] = step
            ind = np.abs(c) >= lam
            c[~ind] = 0.0
            nonzero = c != 0
            if ind.sum() == n or np.array_equal(nonzero, last):
                break
            last = nonzero
        else:
            logger.warning("Model 2: STLSQ did not converge in %d iterations (λ = %.3g)",
                           _STLSQ_MAX_ITER, lam)
        kept = np.abs(c) > 1e-14
        if unbias and kept.any():
            from sklearn.linear_model import LinearRegression

            cols = np.flatnonzero(self.keep)[kept]
            x = self.theta[:, cols] / self.rms[kept]
            c = np.zeros(n)
            c[kept] = LinearRegression(fit_intercept=False).fit(x, self.a).coef_
        coef[self.keep] = c / self.rms
        return coef


def _ridge(gram: np.ndarray, moment: np.ndarray, alpha: float) -> np.ndarray:
    """w = (G + α I)^-1 m by Cholesky (scikit-learn's ``ridge_regression``, "cholesky").

    Raises
    ------
    numpy.linalg.LinAlgError
        When G + α I is not numerically positive definite.
    """
    from scipy import linalg

    a = gram.copy()
    a.flat[:: a.shape[0] + 1] += alpha
    with warnings.catch_warnings():
        # ill-conditioned but positive definite: scikit-learn solves it and so do we
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        return linalg.solve(a, moment, assume_a="pos", overwrite_a=True)


class AmplitudeModel(Estimator, ArtifactFiles):
    """Model 2: sparse regression A = Ξ Θ(X, U) (Eq. 5-6), with PySINDy.

    Library (Eq. 5)
    ---------------
    Z = [X, U] enters in raw SI units, *not* standardised: sin of a z-score would have
    no physical meaning, and Eq. 5 applies sin to the quantities themselves. Two
    libraries, both assembled from PySINDy's:

    ``library="eq5"`` (Eq. 5 literally)
        W = [Z, sin(k Z) for k = 1..``fourier_frequencies``] (``IdentityLibrary() +
        FourierLibrary(include_cos=False)``) and Θ = ``PolynomialLibrary(degree)`` of
        W: 1, X, U, sin X, sin U and every pairwise product. With n = 5 waypoints Z
        has 98 columns and Θ about 19,500, too many to fit on a useful number of
        rows; use it with few waypoints.
    ``library="tensored"`` (default; the terms of Eq. 5 that scale with n linearly)
        A ``GeneralizedLibrary`` of 1, X and X⊗X (``PolynomialLibrary(2)`` on X); U and
        sin U (``IdentityLibrary``, ``FourierLibrary`` on U); sin X; the tensored
        products X⊗U and X⊗sin U (package state times motion, the terms through which
        mass and edge length scale the response); and, for ``degree=2``, the
        products of the current waypoint's rates and accelerations (the 12 channels
        dx..ddγ of waypoint 0) with each other, which let A grow with the size of the
        acceleration whatever its sign. U⊗U across waypoints is left out. With n = 5
        this is about 850 terms.

    Regression (Eq. 6)
    ------------------
    Each column of Θ is scaled to unit root-mean-square on the training rows before
    ``ps.STLSQ(threshold, alpha)`` is fitted on (Θ, A), so that λ compares terms of
    different units on one scale: a term is dropped when its RMS contribution to A is
    below λ (rad). Columns that are identically 0 are left out (coefficient 0).
    ``coef_`` is reported in the original units. No intercept is fitted apart from the
    library's constant term ``"1"``.

    Parameters
    ----------
    threshold : float or None, default 1e-3
        STLSQ λ, rad of RMS contribution (>= 0). ``None``: chosen from ``thresholds``
        by validation inside ``fit``: the largest λ whose mean-squared error on the
        held-out rows (``validation``, or a ``validation_fraction`` of the rows or of
        the ``groups``) is within ``selection_tolerance`` of the lowest; then refitted
        on all training rows.
    selection_tolerance : float, default 0.05
        Relative slack of that rule (>= 0; 0 picks the lowest validation MSE).
    thresholds : sequence of float, default (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2)
        Grid for ``threshold=None``.
    alpha : float, default 0.01
        Ridge penalty of STLSQ (>= 0) per training row, on the RMS-scaled columns
        (STLSQ's ``alpha`` is ``alpha`` × rows, so the penalty does not change with
        ``max_samples``). The waypoints are 0.02 s apart, so their columns are nearly
        collinear; without the penalty STLSQ's ridge steps give large coefficients of
        opposite sign that no threshold removes (on the training campaign, 0.01
        lowered the validation MSE from 0.0118 to 0.0048 rad^2 at 56 instead of 777
        terms).
    alphas : sequence of float or None, default None
        With ``threshold=None``: penalties chosen jointly with λ on the same validation
        rows or folds (each >= 0); None keeps ``alpha``. The chosen one is ``alpha_``.
    unbias : bool, default True
        STLSQ's final least-squares refit on the kept terms, unpenalised (PySINDy's
        ``unbias``). ``False`` keeps the ridge-shrunk coefficients of the last STLSQ
        step, which generalise better when the kept terms are nearly collinear (the
        waypoint history) and the training runs are few.
    optimizer : {"stlsq", "ensemble"}, default "stlsq"
        ``"stlsq"``: one ``ps.STLSQ`` fit. ``"ensemble"``: ``ps.EnsembleOptimizer``
        around the same STLSQ, bagging the rows ``n_models`` times (with replacement)
        and keeping the median coefficient of each term: a term survives only if most
        resamples keep it, which steadies the active set against the run-to-run noise
        of real recordings. λ is chosen with plain STLSQ; only the final fit is
        bagged. PySINDy draws the bags from NumPy's global generator; the fit seeds it
        from ``random_state`` and restores it afterwards.
    n_models : int, default 20
        Bags of ``"ensemble"`` (>= 2).
    library : {"tensored", "eq5"}, default "tensored"
        Library layout (above).
    degree : {1, 2}, default 2
        ``"eq5"``: degree of the polynomial over W. ``"tensored"``: 2 adds the
        products of the current waypoint's rates and accelerations.
    features : {"paper", "inertial"}, default "paper"
        Layout of U (:func:`control_features`): Eq. 4's pose history, or the
        tool-frame load history. It names the columns and tells the ``"tensored"``
        library which columns of the current waypoint are rates and accelerations;
        U itself is built by the caller with the same ``features``.
    fourier_frequencies : int, default 1
        Harmonics k of sin(k Z) (>= 0; 0 drops the trigonometric terms).
    include_cos : bool, default False
        Add cos(k Z) as well (Eq. 5 has sin only).
    max_samples : int or None, default 10000
        Rows used by ``fit`` at most; more are subsampled without replacement
        (seeded by ``random_state``) to bound memory (the library matrix holds
        max_samples × n_terms float64 values).
    max_library_mb : float, default 1024
        ``fit`` raises ValidationError rather than build a larger library matrix.
    validation_fraction : float, default 0.2
        Held-out share for ``threshold=None``, in (0, 1).
    cv : int or None, default None
        ``threshold=None`` with ``groups`` and no ``validation``: None picks λ on one
        split of the groups (``validation_fraction`` of them); k >= 2 on a group k-fold
        (k = min(cv, groups)), by the MSE pooled over the k held-out folds, so every
        run is held out once. With few runs one split rests on one or two of them,
        and the λ it picks is noisy; the k-fold costs k fits per λ.
    random_state : int or numpy.random.Generator, optional
        Seeds the subsampling and the validation split.

    Attributes
    ----------
    coef_ : ndarray, shape (n_terms,)
        Ξ in original units (rad per unit of the term).
    feature_names_ : list of str
        Names of the n_terms library terms (see :meth:`get_feature_names`).
    active_terms_ : list of str
        Names of the terms with a non-zero coefficient.
    threshold_ : float
        λ used for the final fit.
    alpha_ : float
        STLSQ penalty used for the final fit (``alpha``, or the one chosen from
        ``alphas``).
    validation_mse_ : dict or None
        Validation MSE (rad^2) per threshold when ``threshold=None``.
    n_features_x_, n_features_u_ : int
        Column counts of X and U seen in ``fit``.
    n_samples_ : int
        Rows used in the final fit.
    rmse_ : float
        Training root-mean-square error, rad.
    amplitude_max_ : float
        Largest envelope among the training rows, rad: the polynomial library
        extrapolates without bound outside the training motions, so
        :meth:`predict_clipped` limits predictions to [0, amplitude_max_].
    input_min_, input_max_ : ndarray, shape (n_features_x_ + n_features_u_,)
        Per-column range of [X, U] over the finite training rows: :meth:`predict_clipped`
        clamps its inputs to this box before evaluating the library.
    """

    _artifact_kind = AMPLITUDE_ARTIFACT_KIND
    _fitted_attribute = "coef_"
    _fit_advice = "call fit(X, U, A) first"
    # Constructor parameters stored in an artifact (random_state only seeds fit).
    _ARTIFACT_PARAMS: Final = ("threshold", "thresholds", "selection_tolerance", "alpha",
                               "alphas", "unbias", "optimizer", "n_models", "library",
                               "degree", "features", "fourier_frequencies", "cv",
                               "include_cos", "max_samples", "max_library_mb",
                               "validation_fraction")

    def __init__(
        self,
        *,
        threshold: float | None = 1e-3,
        thresholds: Sequence[float] = (1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2),
        selection_tolerance: float = 0.05,
        alpha: float = 0.01,
        alphas: Sequence[float] | None = None,
        unbias: bool = True,
        optimizer: str = "stlsq",
        n_models: int = 20,
        library: str = "tensored",
        degree: int = 2,
        features: str = "paper",
        fourier_frequencies: int = 1,
        include_cos: bool = False,
        max_samples: int | None = 10000,
        max_library_mb: float = 1024.0,
        validation_fraction: float = 0.2,
        cv: int | None = None,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.threshold = threshold
        self.thresholds = thresholds
        self.selection_tolerance = selection_tolerance
        self.alpha = alpha
        self.alphas = alphas
        self.unbias = unbias
        self.optimizer = optimizer
        self.n_models = n_models
        self.library = library
        self.degree = degree
        self.features = features
        self.fourier_frequencies = fourier_frequencies
        self.include_cos = include_cos
        self.max_samples = max_samples
        self.max_library_mb = max_library_mb
        self.validation_fraction = validation_fraction
        self.cv = cv
        self.random_state = random_state

    # -- validation ---------------------------------------------------------------

    def _validate_params(self) -> None:
        if self.library not in ("tensored", "eq5"):
            raise ValidationError(f"library = {self.library!r}; valid: 'tensored', 'eq5'")
        if self.degree not in (1, 2):
            raise ValidationError(f"degree = {self.degree!r}; valid: 1, 2")
        channels_of(self.features)
        if not isinstance(self.unbias, bool | np.bool_):
            raise ValidationError(f"unbias = {self.unbias!r} must be True or False")
        if self.optimizer not in OPTIMIZERS:
            raise ValidationError(f"optimizer = {self.optimizer!r}; valid: "
                                  f"{', '.join(map(repr, OPTIMIZERS))}")
        nm = self.n_models
        if isinstance(nm, bool) or not isinstance(nm, int | np.integer) or not 2 <= nm <= 500:
            raise ValidationError(f"n_models = {nm!r} must be an integer in [2, 500]")
        f = self.fourier_frequencies
        if isinstance(f, bool) or not isinstance(f, int | np.integer) or f < 0:
            raise ValidationError(f"fourier_frequencies = {f!r} must be an integer >= 0")
        check_positive("alpha", self.alpha, unit="", strict=False)
        if self.alphas is not None:
            grid = np.asarray(self.alphas, dtype=np.float64)
            if grid.ndim != 1 or grid.size == 0 or not np.isfinite(grid).all() or (grid < 0).any():
                raise ValidationError(f"alphas = {self.alphas!r} must be None or a non-empty "
                                      "sequence of finite values >= 0")
        if self.threshold is None:
            grid = np.asarray(self.thresholds, dtype=np.float64)
            if grid.ndim != 1 or grid.size == 0 or not np.isfinite(grid).all() or (grid < 0).any():
                raise ValidationError(f"thresholds = {self.thresholds!r} must be a non-empty "
                                      "sequence of finite values >= 0 rad")
            check_positive("selection_tolerance", self.selection_tolerance, unit="",
                           strict=False)
            if not 0 < self.validation_fraction < 1:
                raise ValidationError(
                    f"validation_fraction = {self.validation_fraction:g} is outside (0, 1)")
        else:
            check_positive("threshold", self.threshold, unit="rad", strict=False)
        if self.cv is not None and (isinstance(self.cv, bool) or not isinstance(
                self.cv, int | np.integer) or not 2 <= self.cv <= 50):
            raise ValidationError(f"cv = {self.cv!r} must be None or an integer in [2, 50]")
        if self.max_samples is not None and (
                isinstance(self.max_samples, bool) or int(self.max_samples) < 1):
            raise ValidationError(f"max_samples = {self.max_samples!r} must be >= 1 or None")
        check_positive("max_library_mb", self.max_library_mb, unit="MB")

    def _check_inputs(self, x: np.ndarray, u: np.ndarray, n_x: int | None,
                      n_u: int | None) -> tuple[np.ndarray, np.ndarray]:
        xa = np.asarray(x, dtype=np.float64)
        ua = np.asarray(u, dtype=np.float64)
        if xa.ndim != 2 or (n_x is not None and xa.shape[1] != n_x):
            raise ShapeError.expected("X", xa.shape, f"(N, {n_x if n_x is not None else 'p'})"
                                      " package features [m, theta0, l] per row")
        if ua.ndim != 2 or (n_u is not None and ua.shape[1] != n_u):
            raise ShapeError.expected("U", ua.shape, f"(N, {n_u if n_u is not None else 'q'})"
                                      " control features per row")
        if xa.shape[0] != ua.shape[0]:
            raise ShapeError(f"X has {xa.shape[0]} rows but U has {ua.shape[0]}")
        for name, a in (("X", xa), ("U", ua)):
            bad = ~np.isfinite(a)
            if bad.any():
                i, j = (int(v) for v in np.argwhere(bad)[0])
                raise ValidationError(f"{name}[{i}, {j}] = {a[i, j]} is not finite "
                                      f"({int(bad.any(axis=1).sum())} bad row(s) of "
                                      f"{a.shape[0]}); drop those rows first")
        return xa, ua

    # -- library ------------------------------------------------------------------

    def _library_spec(self) -> LibrarySpec:
        return LibrarySpec(self.library, self.degree, self.fourier_frequencies,
                           self.include_cos, self.features)

    def _theta(self, z: np.ndarray) -> np.ndarray:
        """The library matrix Θ(z), shape (N, n_terms), of rows z = [X, U]."""
        terms = getattr(self, "_terms_", None)
        if terms is not None:
            return terms.matrix(z)
        return self._library_theta(z)

    def _library_theta(self, z: np.ndarray) -> np.ndarray:
        """Θ(z) by PySINDy's library transform (the reference of :meth:`_theta`)."""
        return np.asarray(self._library().transform(z))[:, self._cols_]

    def _library(self) -> Any:
        """The fitted PySINDy library, rebuilt on first use after :meth:`from_artifact`.

        A loaded model predicts with its compiled active terms, checked at load against
        the library's values stored with it, so loading needs no PySINDy (its import
        takes about 0.5 s). The library is rebuilt here only for the reference paths and
        must give the stored term names and columns.

        Raises
        ------
        ArtifactError
            The rebuilt library's terms differ from the stored ones (another PySINDy
            version).
        """
        lib = getattr(self, "_lib_", None)
        if lib is None:
            n_x, n_u = self.n_features_x_, self.n_features_u_
            inputs = input_names("x", n_x) + input_names("u", n_u, self.features)
            lib, cols, rebuilt = self._library_spec().build(np.zeros((1, n_x + n_u)), n_x,
                                                            inputs)
            if rebuilt != list(self.feature_names_) or not np.array_equal(self._cols_, cols):
                raise ArtifactError("<AmplitudeModel artifact>",
                                    "the library rebuilt from the stored parameters differs "
                                    "from the stored term names (another PySINDy version?)")
            self._lib_ = lib
        return lib

    def _compile_library(self, names: list[str], z_check: np.ndarray) -> None:
        """Evaluate every library term directly from Z when that equals PySINDy's Θ.

        Each term is a product of at most two factors (an input, or its sine or cosine),
        which :class:`~fosplan.models.amplitude_library.ActiveTerms` computes with the
        same operations as PySINDy's libraries, without their intermediate outputs
        (Θ of Table II's 44,000 validation rows in less than half the time of the
        library transform). It is used only
        when it reproduces the library's Θ on ``z_check`` bit for bit; otherwise
        :meth:`_theta` keeps PySINDy's transform.
        """
        self._terms_ = None
        terms = compile_active_terms(self.feature_names_, names,
                                     np.ones(len(self.feature_names_)))
        if terms.parsed and terms.products.shape[1] <= 2 and z_check.size and np.array_equal(
                terms.matrix(z_check), self._library_theta(z_check)):
            self._terms_ = terms

    def _compile_active(self, names: list[str], z_check: np.ndarray) -> None:
        """Evaluate the active terms directly from Z, checked against the library.

        :meth:`predict` evaluates only the active terms
        (:func:`~fosplan.models.amplitude_library.compile_active_terms`). The compiled
        terms are compared with the library's own columns on ``z_check``; a mismatch
        (an unknown name pattern) falls back to the full library transform.
        """
        terms = compile_active_terms(self.active_terms_, names, self.coef_)
        ok = terms.parsed
        if ok and z_check.size:
            fast = terms.matrix(z_check)
            full = self._library_theta(z_check)[:, terms.index]
            ok = np.allclose(fast, full, rtol=1e-12, atol=1e-12)
        if not ok:
            logger.warning("Model 2: active terms could not be compiled; predict uses the "
                           "full library")
        self._active_ = terms if ok else None

    def _stlsq(self, rows: _GramRows, lam: float, final: bool = False) -> np.ndarray:
        """Ξ of STLSQ with threshold ``lam`` (rad) on ``rows``, in original units.

        PySINDy's ``STLSQ`` (with ``EnsembleOptimizer`` for a final ``"ensemble"`` fit)
        is the reference; plain STLSQ runs its steps on the Gram matrix of the rows
        (:class:`_GramRows`), which gives the same coefficients to round-off.
        """
        alpha = float(self.alpha_) * rows.n_rows
        if not (final and self.optimizer == "ensemble") and alpha > 0:
            coef = rows.stlsq(float(lam), alpha, bool(self.unbias))
            if coef is not None:
                if not coef.any():
                    logger.info("Model 2: λ = %.3g removes every term", lam)
                return coef
        return self._pysindy_stlsq(rows.theta, rows.a, lam, final)

    def _pysindy_stlsq(self, theta: np.ndarray, a: np.ndarray, lam: float,
                       final: bool = False) -> np.ndarray:
        """:meth:`_stlsq` through PySINDy's optimizers (the reference)."""
        import pysindy as ps

        rms = np.sqrt(np.mean(theta**2, axis=0))
        keep = rms > 1e-12 * max(float(rms.max()), 1.0)
        opt = ps.STLSQ(threshold=float(lam), alpha=float(self.alpha_) * theta.shape[0],
                       unbias=bool(self.unbias))
        if final and self.optimizer == "ensemble":
            opt = ps.EnsembleOptimizer(opt, bagging=True, n_models=int(self.n_models))
        with warnings.catch_warnings():
            # A λ that removes every term is a legitimate point of the validation grid
            # (it scores as the zero model); say so in the log, not as a warning.
            warnings.filterwarnings("ignore", message="Sparsity parameter is too big",
                                    category=UserWarning)
            # PySINDy's bagging draws from the legacy global generator: seed it, then
            # give the caller's state back.
            state = np.random.get_state()  # noqa: NPY002
            np.random.seed(self._seed_)  # noqa: NPY002
            try:
                opt.fit(theta[:, keep] / rms[keep], a[:, None])
            finally:
                np.random.set_state(state)  # noqa: NPY002
        coef = np.zeros(theta.shape[1])
        coef[keep] = np.asarray(opt.coef_).ravel() / rms[keep]
        if not coef.any():
            logger.info("Model 2: λ = %.3g removes every term", lam)
        return coef

    def _cv_mse(self, rows: _GramRows, g: np.ndarray) -> dict[float, float]:
        """Validation MSE per λ pooled over a group k-fold (``cv``)."""
        from sklearn.model_selection import GroupKFold

        theta, a = rows.theta, rows.a
        k = min(int(self.cv), int(np.unique(g).size))
        sse = {float(lam): 0.0 for lam in self.thresholds}
        for tr, te in GroupKFold(n_splits=k).split(theta, a, g):
            held = _GramRows(theta[te], a[te])
            fold = rows.without(held, theta[tr], a[tr])
            for lam in sse:
                c = self._stlsq(fold, lam)
                sse[lam] += float(np.sum((held.theta @ c - held.a) ** 2))
        return {lam: v / a.size for lam, v in sse.items()}

    # -- API ----------------------------------------------------------------------

    def fit(self, X: np.ndarray, U: np.ndarray, A: np.ndarray,
            groups: np.ndarray | None = None,
            validation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
            ) -> AmplitudeModel:
        """Fit Ξ on rows (X, U) -> A.

        Parameters
        ----------
        X : ndarray, shape (N, p)
            Package features, normally p = 3 (:func:`package_features`).
        U : ndarray, shape (N, q)
            Control features, normally q = 19 n (:func:`control_features`).
        A : ndarray, shape (N,)
            Measured envelope, rad (:func:`amplitude_envelope`). Rows where A is NaN
            (the discarded ends of the envelope, gaps) are dropped and counted in the
            log; NaN or infinity in X or U raises.
        groups : ndarray, shape (N,), optional
            Run label per row: with ``threshold=None`` the validation split holds out
            whole runs (frames of one run are strongly correlated).
        validation : tuple (X_val, U_val, A_val), optional
            Held-out rows (other experiments) on which ``threshold=None`` picks λ;
            the final fit then uses all the training rows and the held-out rows
            stay out of it. Without it, λ is picked on a split of the training rows.

        Returns
        -------
        self
        """
        self._validate_params()
        xa, ua = self._check_inputs(X, U, None, None)
        a = np.asarray(A, dtype=np.float64)
        if a.shape != (xa.shape[0],):
            raise ShapeError.expected("A", a.shape, f"({xa.shape[0]},)")
        if np.isinf(a).any():
            raise ValidationError("A holds an infinite amplitude")
        g = None
        if groups is not None:
            g = np.asarray(groups)
            if g.shape != a.shape:
                raise ShapeError.expected("groups", g.shape, f"({a.shape[0]},)")
        ok = np.isfinite(a)
        if not ok.all():
            logger.info("Model 2: dropping %d of %d rows where A is NaN", int((~ok).sum()), ok.size)
        if not ok.all():
            xa, ua = xa[ok], ua[ok]
        a = a[ok]
        if a.size:
            self.input_min_ = np.concatenate([xa.min(axis=0), ua.min(axis=0)])
            self.input_max_ = np.concatenate([xa.max(axis=0), ua.max(axis=0)])
        g = g[ok] if g is not None else None
        rng = np.random.default_rng(self.random_state)
        self._seed_ = 0
        if self.max_samples is not None and a.size > int(self.max_samples):
            idx = np.sort(rng.choice(a.size, size=int(self.max_samples), replace=False))
            logger.info("Model 2: subsampling %d of %d rows (max_samples)", idx.size, a.size)
            xa, ua, a = xa[idx], ua[idx], a[idx]
            g = g[idx] if g is not None else None
        # Z = [X, U] of the rows fitted only (not of every row before the subsample)
        z = np.hstack([xa, ua])
        spec = self._library_spec()
        n_terms = spec.n_terms(xa.shape[1], ua.shape[1])
        mb = z.shape[0] * n_terms * 8 / 2**20
        if mb > self.max_library_mb:
            raise ValidationError(
                f"library matrix of {z.shape[0]} rows x {n_terms} terms needs {mb:.0f} MB > "
                f"max_library_mb = {self.max_library_mb:g} MB; lower max_samples, degree, "
                "fourier_frequencies or the number of waypoints")
        min_rows = 2 if self.threshold is not None else 4
        if a.size < min_rows:
            raise ValidationError(f"{a.size} finite row(s) of A; fit needs at least {min_rows}")
        names = input_names("x", xa.shape[1]) + input_names("u", ua.shape[1], self.features)
        self.n_features_x_, self.n_features_u_ = xa.shape[1], ua.shape[1]
        self._lib_, self._cols_, self.feature_names_ = spec.build(z, xa.shape[1], names)
        self._compile_library(names, z[: min(256, z.shape[0])])
        rows = _GramRows(self._theta(z), a)

        self.validation_mse_ = None
        self.alpha_ = float(self.alpha)
        if self.threshold is None:
            if validation is not None:
                if len(validation) != 3:
                    raise ValidationError("validation must be a tuple (X_val, U_val, A_val)")
                xv, uv = self._check_inputs(validation[0], validation[1], xa.shape[1],
                                            ua.shape[1])
                av = np.asarray(validation[2], dtype=np.float64)
                if av.shape != (xv.shape[0],):
                    raise ShapeError.expected("A_val", av.shape, f"({xv.shape[0]},)")
                okv = np.isfinite(av)
                if not okv.any():
                    raise ValidationError("validation holds no finite amplitude")
                rows_tr: _GramRows | None = rows
                th_val, a_val = self._theta(np.hstack([xv, uv])[okv]), av[okv]
            elif self.cv is not None and g is not None and np.unique(g).size >= 2:
                rows_tr = None
            else:
                val = self._split(a.size, g, rng)
                held = _GramRows(rows.theta[val], a[val])
                rows_tr = _GramRows(rows.theta[~val], a[~val])
                # the Gram matrix of all rows is the sum of those of the two parts
                rows = rows_tr.with_rows(held, rows.theta, a)
                th_val, a_val = held.theta, held.a
            alphas = [float(self.alpha)] if self.alphas is None else [float(v) for v in
                                                                      self.alphas]
            by_alpha: dict[float, dict[float, float]] = {}
            for alpha in alphas:
                self.alpha_ = alpha
                if rows_tr is None:
                    by_alpha[alpha] = self._cv_mse(rows, g)
                else:
                    by_alpha[alpha] = {
                        float(lam): float(np.mean((th_val @ self._stlsq(rows_tr, lam)
                                                   - a_val) ** 2))
                        for lam in np.asarray(self.thresholds, dtype=np.float64)}
            # The largest λ (sparsest model), then the largest penalty, whose validation
            # MSE is within selection_tolerance of the best: differences smaller than
            # that are noise of the split, and the sparser, more shrunk model generalises
            # better (a "1-SE"-type rule).
            best = min(v for m in by_alpha.values() for v in m.values())
            ok = [(lam, alpha) for alpha, m in by_alpha.items() for lam, v in m.items()
                  if v <= best * (1 + self.selection_tolerance)]
            self.threshold_, self.alpha_ = max(ok)
            self.validation_mse_ = by_alpha[self.alpha_]
            logger.info("Model 2: threshold %.3g, penalty %.3g chosen by validation "
                        "(MSE %.3g rad^2)", self.threshold_, self.alpha_,
                        self.validation_mse_[self.threshold_])
        else:
            self.threshold_ = float(self.threshold)
        if self.optimizer == "ensemble":  # drawn last: STLSQ fits keep their random stream
            self._seed_ = int(rng.integers(2**32 - 1))
        self.coef_ = self._stlsq(rows, self.threshold_, final=True)
        theta = rows.theta
        self.active_terms_ = [n for n, c in zip(self.feature_names_, self.coef_, strict=True)
                              if c != 0]
        self.n_samples_ = int(a.size)
        self.amplitude_max_ = float(np.max(a))
        self.rmse_ = float(np.sqrt(np.mean((theta @ self.coef_ - a) ** 2)))
        self._compile_active(names, z[: min(64, z.shape[0])])
        if not self.active_terms_:
            logger.warning("Model 2: λ = %.3g removed every term; the model predicts 0 rad",
                           self.threshold_)
        logger.info("Model 2: %d of %d terms active, RMSE %.4g rad on %d rows",
                    len(self.active_terms_), len(self.coef_), self.rmse_, self.n_samples_)
        return self

    # -- persistence ----------------------------------------------------------------

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """JSON parameters and arrays from which :meth:`from_artifact` rebuilds the model.

        The library is not stored: it is rebuilt from the constructor parameters and
        the input count, and its term names must match the stored ones.
        """
        check_fitted(self)
        init = {k: getattr(self, k) for k in self._ARTIFACT_PARAMS}
        init["thresholds"] = [float(v) for v in init["thresholds"]]
        if init["alphas"] is not None:
            init["alphas"] = [float(v) for v in init["alphas"]]
        params = {"model": "AmplitudeModel", "init": init,
                  "n_features_x": self.n_features_x_, "n_features_u": self.n_features_u_,
                  "feature_names": list(self.feature_names_), "threshold": self.threshold_,
                  "alpha_selected": self.alpha_,
                  "rmse_rad": self.rmse_, "n_samples": self.n_samples_,
                  "amplitude_max_rad": self.amplitude_max_,
                  "validation_mse": (None if self.validation_mse_ is None else
                                     [[k, v] for k, v in self.validation_mse_.items()])}
        arrays = {"coef": np.asarray(self.coef_, dtype=np.float64),
                  "cols": np.asarray(self._cols_, dtype=np.int64),
                  "input_min": np.asarray(self.input_min_, dtype=np.float64),
                  "input_max": np.asarray(self.input_max_, dtype=np.float64)}
        if self._active_ is not None:
            # the library's own values of the active terms on the load-time probe: a
            # loaded model checks its compiled terms against them without PySINDy
            probe = _artifact_probe(self.n_features_x_ + self.n_features_u_)
            arrays["active_probe_theta"] = np.asarray(
                self._library_theta(probe)[:, self._active_.index], dtype=np.float64)
        return params, arrays

    @classmethod
    def from_artifact(cls, params: dict[str, Any], arrays: dict[str, np.ndarray]
                      ) -> AmplitudeModel:
        """Rebuild a fitted model from :meth:`to_artifact` output (identical predictions).

        Raises
        ------
        ArtifactError
            When a field is missing, mistyped or outside its range (constructor
            parameters as ``fit`` checks them; ``threshold``, ``rmse_rad`` and
            ``amplitude_max_rad`` in [0, π] rad; at most 16 package features and 1024
            inputs), or the rebuilt library differs from the stored one.
        """
        where = "<AmplitudeModel artifact>"
        with artifact_fields(where, params, "AmplitudeModel"):
            if not isinstance(params["init"], dict):
                raise ArtifactError(where, "init must be an object of constructor parameters")
            model = cls(**dict(params["init"]))
            model._validate_params()
            n_x = artifact_number(where, params, "n_features_x", lower=1,
                                  upper=_MAX_X_FEATURES, integer=True)
            n_u = artifact_number(where, params, "n_features_u", lower=1,
                                  upper=_MAX_INPUTS - n_x, integer=True)
            if not isinstance(params["feature_names"], list) or not all(
                    isinstance(v, str) for v in params["feature_names"]):
                raise ArtifactError(where, "feature_names must be a list of strings")
            names = list(params["feature_names"])
            # An envelope of an edge angle, and errors of one, lie in [0, π] rad.
            threshold = artifact_number(where, params, "threshold", lower=0.0, upper=math.pi,
                                        unit="rad")
            rmse = artifact_number(where, params, "rmse_rad", lower=0.0, upper=math.pi,
                                   unit="rad")
            a_max = artifact_number(where, params, "amplitude_max_rad", lower=0.0,
                                    upper=math.pi, unit="rad")
            n_samples = artifact_number(where, params, "n_samples", lower=1, integer=True)
            vm = params.get("validation_mse")
            if vm is not None:
                if not isinstance(vm, list):
                    raise ArtifactError(where, "validation_mse must be a list of [threshold, "
                                        "mse] pairs or null")
                pairs = [(artifact_number(where, {"t": t}, "t", lower=0.0,
                                          name="validation_mse threshold", unit="rad"),
                          artifact_number(where, {"m": m}, "m", lower=0.0, upper=math.pi**2,
                                          name="validation_mse", unit="rad^2"))
                         for t, m in vm]
            coef = np.asarray(arrays["coef"], dtype=np.float64)
            cols = np.asarray(arrays["cols"], dtype=np.int64)
            box = (np.asarray(arrays["input_min"], dtype=np.float64),
                   np.asarray(arrays["input_max"], dtype=np.float64))
        if coef.shape != (len(names),) or not np.isfinite(coef).all():
            raise ArtifactError(where, f"coef has shape {coef.shape}, expected ({len(names)},) "
                                "finite values")
        if any(b.shape != (n_x + n_u,) or not np.isfinite(b).all() for b in box) \
                or (box[0] > box[1]).any():
            raise ArtifactError(where, f"input_min / input_max must be finite, ordered and of "
                                f"shape ({n_x + n_u},)")
        model.input_min_, model.input_max_ = box
        model.n_features_x_, model.n_features_u_ = n_x, n_u
        inputs = input_names("x", n_x) + input_names("u", n_u, model.features)
        model._cols_ = cols
        model.feature_names_ = names
        model._lib_ = None
        model.coef_ = coef
        model.active_terms_ = [n for n, c in zip(names, coef, strict=True) if c != 0]
        model.threshold_ = float(threshold)
        model.alpha_ = float(params.get("alpha_selected", model.alpha))
        model.rmse_ = float(rmse)
        model.amplitude_max_ = float(a_max)
        model.n_samples_ = n_samples
        model.validation_mse_ = None if vm is None else {float(k): float(v) for k, v in pairs}
        probe = _artifact_probe(n_x + n_u)
        stored = arrays.get("active_probe_theta")
        if stored is not None:
            # the library's values stored at save: the compiled terms that reproduce
            # them need no library (and no PySINDy) at load
            terms = compile_active_terms(model.active_terms_, inputs, model.coef_)
            stored = np.asarray(stored, dtype=np.float64)
            if terms.parsed and stored.shape == (probe.shape[0], len(terms.index)) \
                    and np.allclose(terms.matrix(probe), stored, rtol=1e-12, atol=1e-12):
                model._active_ = terms
                return model
        # no stored values (an older artifact), or terms that do not reproduce them: the
        # library itself, checked against the stored names, then the terms against it
        try:
            model._library()
        except ArtifactError as exc:
            raise ArtifactError(where, exc.problem) from None
        model._compile_active(inputs, probe)
        return model

    def _split(self, n: int, g: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
        """Boolean mask of the validation rows."""
        if g is None:
            val = np.zeros(n, dtype=bool)
            val[rng.choice(n, size=max(1, round(self.validation_fraction * n)),
                           replace=False)] = True
            return val
        labels = np.unique(g)
        if labels.size < 2:
            raise ValidationError("groups holds one label; a group split needs >= 2 runs")
        k = min(labels.size - 1, max(1, round(self.validation_fraction * labels.size)))
        return np.isin(g, rng.choice(labels, size=k, replace=False))

    def get_feature_names(self) -> list[str]:
        """Names of the library terms Θ, in the order of ``coef_``."""
        check_fitted(self)
        return list(self.feature_names_)

    def predict(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Envelope Â = Ξ Θ(X, U) (Eq. 6).

        Parameters
        ----------
        X : ndarray, shape (N, n_features_x_)
            Package features.
        U : ndarray, shape (N, n_features_u_)
            Control features.

        Returns
        -------
        ndarray, shape (N,)
            Predicted envelope, rad (not clipped at 0).
        """
        check_fitted(self)
        xa, ua = self._check_inputs(X, U, self.n_features_x_, self.n_features_u_)
        z = np.hstack([xa, ua])
        if self._active_ is None:
            return self._theta(z) @ self.coef_
        return self._active_.matrix(z) @ self._active_.coef

    def kernel_terms(self) -> KernelTerms | None:
        """The active terms as arrays of a compiled kernel, or None.

        None when the terms are evaluated by the full library (a term name that
        :func:`~fosplan.models.amplitude_library.compile_active_terms` does not parse).
        """
        check_fitted(self)
        return None if self._active_ is None else self._active_.kernel_arrays()

    def predict_clipped(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """:meth:`predict` kept to the training domain: the envelope, rad, shape (N,).

        The library is polynomial and trigonometric in the raw inputs, so outside the
        box of the training rows it extrapolates without bound (on motions unlike any
        in training, e.g. poses and headings the campaign never visited, it predicts
        several radians). Each column of X and U is therefore clamped to its training
        range (``input_min_``, ``input_max_``) and the result to [0, amplitude_max_]:
        an envelope is >= 0 by definition and the largest one measured is the most the
        data support. Inside the box this equals ``clip(predict(X, U), 0, max)``.
        """
        check_fitted(self)
        xa, ua = self._check_inputs(X, U, self.n_features_x_, self.n_features_u_)
        z = np.clip(np.hstack([xa, ua]), self.input_min_, self.input_max_)
        n_x = self.n_features_x_
        return np.clip(self.predict(z[:, :n_x], z[:, n_x:]), 0.0, self.amplitude_max_)

    def score(self, X: np.ndarray, U: np.ndarray, A: np.ndarray) -> float:
        """Root-mean-square error of :meth:`predict` against ``A`` on its finite rows, rad."""
        a = np.asarray(A, dtype=np.float64)
        pred = self.predict(X, U)
        if a.shape != pred.shape:
            raise ShapeError.expected("A", a.shape, f"({pred.shape[0]},)")
        ok = np.isfinite(a)
        return float(np.sqrt(np.mean((pred[ok] - a[ok]) ** 2)))


def _artifact_probe(n_inputs: int) -> np.ndarray:
    """The fixed rows on which a saved model's compiled terms are checked, (16, n_inputs)."""
    return np.random.default_rng(0).uniform(-1, 1, size=(16, n_inputs))

