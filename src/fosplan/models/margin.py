"""A monotone model of the Factor of Safety fitted on measured, interval-censored margins.

Model 3 (:class:`~fosplan.models.fos.FOSModel`) learns the FOS from pseudo labels.
With the vacuum-derating protocol every recorded experiment i (one trajectory, one
package) gets a *measured* margin instead: the critical vacuum fraction v* at which
the package drops gives FOS_i = 1 / v*, the margin of the whole experiment, i.e. the
minimum over its waypoints t and edges j of the per-waypoint FOS. The labels are
intervals of log FOS_i:

* dropped even at full vacuum: FOS_i <= 1, the interval (-inf, 0];
* held at the lowest vacuum tried v_min: FOS_i >= 1 / v_min, [log(1 / v_min), +inf);
* otherwise a point [y, y] or the bisection bracket [log(1 / v_hi), log(1 / v_lo)].

Model
-----
From the Model 3 inputs x = [θ̂_j, A_j, L_l,j, L_a] (rad, rad, N, N) of a waypoint
and edge (optionally with θ_j^s(0) and the swing overshoot), the package mass m (kg)
and a reference force C (N) :func:`~fosplan.models.margin_harm.margin_features` forms
*harm* features φ, each >= 0 and non-decreasing in its harmful direction (the table
is in :mod:`fosplan.models.margin_harm`). The per-waypoint margin is log-linear with
non-negative weights::

    log FOS_{t,j} = b − Σ_k w_k φ_k,{t,j},   w_k >= 0,  b free

so that no harmful input can raise the FOS (monotone by construction), and the
margin of experiment i is the minimum ŷ_i = min_{t,j} log FOS_{t,j}.

Fit
---
b and w minimise ``Σ_i d(ŷ_i, [lo_i, hi_i])^2 + ridge · |w|^2``, d the distance of
ŷ_i to its label interval (0 inside). The minimum over waypoints is replaced by the
smooth minimum ``−τ^-1 log Σ exp(−τ z)``, whose gradient is analytic, and the problem
is solved by L-BFGS-B with the bounds w >= 0, from a non-negative least-squares guess
on each experiment's worst row (:mod:`fosplan.models.margin_objective`).

The smooth minimum lies below the exact one by between 0 and log(n_rows) / τ
(with n_rows rows within about 1/τ of the minimum). Predictions use the exact minimum,
so a fit at one temperature would systematically predict each experiment above the
label it was fitted to, on the unsafe side (by about 0.03 in log FOS at τ = 30 on 200
rows). The fit therefore starts at τ = ``softness`` (a smooth, forgiving objective)
and re-solves, warm-started, at temperatures 4x larger ``anneal`` times; of the
stage solutions it keeps the one with the smallest objective under the *exact*
minimum. ``anneal = 0`` gives the single smooth fit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

from fosplan.core.checks import check_positive, readonly
from fosplan.errors import ArtifactError, ShapeError, ValidationError
from fosplan.models.critical import N_FEATURES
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
from fosplan.models.margin_harm import (
    DEFAULT_REFERENCE_FORCE_N,
    INPUT_WIDTHS,
    MARGIN_FEATURE_NAMES,
    N_INPUTS_WITH_PACKING,
    N_INPUTS_WITH_SWING,
    N_MARGIN_FEATURES,
    THETA_CLIP_RAD,
    check_experiment,
    harm_features,
    margin_features,
)
from fosplan.models.margin_objective import (
    design_loss,
    initial_guess,
    interval_residual,
    log_fos_bounds,
    margin_loss,
    smooth_min,
    stack_design,
)

__all__ = [
    "DEFAULT_REFERENCE_FORCE_N",
    "MARGIN_ARTIFACT_KIND",
    "MARGIN_FEATURE_NAMES",
    "N_INPUTS_WITH_PACKING",
    "N_INPUTS_WITH_SWING",
    "THETA_CLIP_RAD",
    "MarginModel",
    "interval_residual",
    "margin_features",
    "margin_loss",
    "smooth_min",
]

logger = logging.getLogger(__name__)

#: ``kind`` of a saved :class:`MarginModel` artifact (:mod:`fosplan.data.artifact`).
MARGIN_ARTIFACT_KIND: Final = "margin-model"
# Each annealing stage multiplies the temperature τ by this factor.
_ANNEAL_FACTOR: Final = 4.0


class MarginModel(Estimator, ArtifactFiles):
    """Monotone log-linear FOS model fitted on interval-censored experiment margins.

    ``log FOS_{t,j} = b − Σ_k w_k φ_k,{t,j}`` with w >= 0 and φ the harm features of
    :func:`margin_features`; the margin of an experiment is the minimum over its
    waypoints and edges. The features are in :mod:`fosplan.models.margin_harm`, the
    fit in the module docstring.

    Parameters
    ----------
    reference_force_n : float
        Reference force C, N (> 0), the gripper's nominal total pull-off force
        (122.1 N for the paper cell); it scales the load features.
    softness : float
        Temperature τ of the smooth minimum in the first fit stage, 1/log FOS (> 0).
        Larger is closer to the exact minimum but rougher to optimise.
    ridge : float
        Weight of |w|^2 in the objective (>= 0); keeps w defined when a feature is
        not identified by the data.
    max_iter : int
        L-BFGS-B iterations per stage (>= 1).
    anneal : int
        Extra fit stages, each at 4x the previous temperature, warm-started (>= 0).
        They remove the bias of the smooth minimum (module docstring); 0 keeps the
        single fit at τ = ``softness``.

    Attributes
    ----------
    intercept_ : float
        b, log FOS.
    coef_ : ndarray, shape (12,)
        w >= 0, log FOS per feature unit, in ``feature_names_`` order.
    feature_names_ : tuple of str
        :data:`MARGIN_FEATURE_NAMES`.
    n_train_ : int
        Training experiments.
    train_residual_ : ndarray, shape (n_train,)
        Signed distance in log FOS of each training experiment's predicted margin
        (exact minimum) to its label interval: > 0 above the upper bound (predicted
        safer than measured, the unsafe side), < 0 below the lower bound, 0 inside.
    objective_ : float
        Fit objective under the exact minimum at the solution.
    softness_ : float
        Temperature of the stage whose solution was kept, 1/log FOS.
    n_iter_ : int
        L-BFGS-B iterations over all stages.
    """

    _artifact_kind = MARGIN_ARTIFACT_KIND
    _fitted_attribute = "coef_"
    _fit_advice = ("call fit(features, mass_kg, lower, upper) or MarginModel.from_artifact "
                   "first")

    def __init__(
        self,
        *,
        reference_force_n: float = DEFAULT_REFERENCE_FORCE_N,
        softness: float = 30.0,
        ridge: float = 1e-4,
        max_iter: int = 500,
        anneal: int = 3,
    ) -> None:
        self.reference_force_n = reference_force_n
        self.softness = softness
        self.ridge = ridge
        self.max_iter = max_iter
        self.anneal = anneal

    # ------------------------------------------------------------------ validation

    def _validate_params(self) -> tuple[float, float, float]:
        c = check_positive("reference_force_n", self.reference_force_n, unit="N")
        tau = check_positive("softness", self.softness, unit="(1/log FOS)")
        lam = check_positive("ridge", self.ridge, unit="(per squared weight)", strict=False)
        for name, least in (("max_iter", 1), ("anneal", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
                raise ValidationError(f"{name} = {v!r} must be an integer >= {least}")
        return c, tau, lam

    # ------------------------------------------------------------------ inputs

    def _experiment_rows(self, features: Sequence[np.ndarray], mass_kg: object,
                         c: float) -> list[np.ndarray]:
        """Finite harm rows (R_i, 12) of each experiment, validated."""
        if isinstance(features, np.ndarray) and features.ndim == 3:
            raise ShapeError.expected("features", features.shape,
                                      "a sequence of (T_i, 4, 4) arrays, one per experiment")
        try:
            n = len(features)
        except TypeError:
            raise ValidationError("features must be a sequence of (T_i, 4, 4) arrays, got "
                                  f"{type(features).__name__}") from None
        if n == 0:
            raise ValidationError("features is empty; at least one experiment is needed")
        masses = _masses(mass_kg, n)
        rows = []
        want = getattr(self, "n_inputs_", None)
        for i, f in enumerate(features):
            x = check_experiment(f"features[{i}]", f)
            if want is None:
                want = x.shape[-1]
            if x.shape[-1] != want:
                raise ShapeError(f"features[{i}] has {x.shape[-1]} inputs per row; the model "
                                 f"{'was fitted on' if hasattr(self, 'n_inputs_') else 'got'}"
                                 f" {want} (4: Model 3's, 5: with theta0, 6: and the swing)")
            phi = harm_features(x, float(masses[i]), c).reshape(-1, N_MARGIN_FEATURES)
            phi = phi[np.isfinite(phi).all(axis=1)]
            if phi.shape[0] == 0:
                raise ValidationError(f"features[{i}] holds no finite (waypoint, edge) row")
            rows.append(phi)
        return rows

    # ------------------------------------------------------------------ fit

    def fit(self, features: Sequence[np.ndarray], mass_kg: np.ndarray, lower: np.ndarray,
            upper: np.ndarray) -> MarginModel:
        """Fit b and w on the measured margins of experiments.

        Parameters
        ----------
        features : sequence of ndarray, each shape (T_i, 4, 4)
            Model 3 inputs of experiment i, rad, rad, N, N. Rows with a non-finite
            input are skipped; each experiment needs at least one finite row.
        mass_kg : ndarray, shape (n,) (or a float for all)
            Package mass of each experiment, kg (> 0).
        lower, upper : ndarray, shape (n,)
            Bounds of log FOS_i (natural log), lower <= upper; ``-np.inf`` /
            ``np.inf`` for censored sides. At least 3 experiments need a finite
            bound.

        Returns
        -------
        self
        """
        from scipy.optimize import minimize

        c, tau0, lam = self._validate_params()
        self.__dict__.pop("n_inputs_", None)
        rows = self._experiment_rows(features, mass_kg, c)
        width = int(np.shape(features[0])[-1])
        n = len(rows)
        lo, hi = log_fos_bounds(lower, upper, n)
        informative = np.isfinite(lo) | np.isfinite(hi)
        if int(informative.sum()) < 3:
            raise ValidationError(f"{int(informative.sum())} of {n} experiments have a finite "
                                  "log FOS bound; MarginModel needs at least 3")
        d = stack_design(rows, lo, hi)
        # Optimise u = w · scale (features of unit spread: better conditioned).
        scale = d.phi.std(axis=0)
        scale = np.where(scale > 1e-12, scale, 1.0)
        to_params = np.concatenate([[1.0], 1.0 / scale])

        def fun(u: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
            value, grad, _ = design_loss(u * to_params, d, tau, lam)
            return value, grad * to_params

        u = initial_guess(d, informative) / to_params
        # a feature that is zero on every training row carries no information: its
        # weight stays 0 (it would otherwise keep its initial value, untouched by the fit)
        dead = np.abs(d.phi).max(axis=0) <= 1e-12
        bounds = [(None, None)] + [(0.0, 0.0) if z else (0.0, None) for z in dead]
        u[1:][dead] = 0.0
        best: tuple[float, np.ndarray, float] | None = None
        n_iter = 0
        tau = tau0
        for stage in range(int(self.anneal) + 1):
            res = minimize(fun, u, args=(tau,), jac=True, method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": int(self.max_iter)})
            n_iter += int(res.nit)
            u = np.asarray(res.x, dtype=np.float64)
            u[1:] = np.maximum(u[1:], 0.0)
            exact = design_loss(u * to_params, d, math.inf, lam)[0]
            logger.debug("MarginModel stage %d: τ = %.4g, smooth objective %.6g, exact %.6g "
                         "after %d iterations (%s)", stage, tau, res.fun, exact, res.nit,
                         res.message)
            if not res.success:
                logger.info("MarginModel stage %d (τ = %.4g): L-BFGS-B stopped: %s", stage,
                            tau, res.message)
            if best is None or exact < best[0]:
                best = (exact, u.copy(), tau)
            tau *= _ANNEAL_FACTOR
        assert best is not None
        exact, u, tau_best = best
        params = u * to_params
        s = design_loss(params, d, math.inf, lam)[2]
        self.n_inputs_ = width
        self._set_fitted(intercept=float(params[0]), coef=params[1:],
                         residual=interval_residual(s, lo, hi), objective=float(exact),
                         softness=float(tau_best), n_iter=n_iter)
        logger.info("MarginModel fitted on %d experiments (%d rows): b = %.4g, w = %s, "
                    "exact objective %.4g, %d of %d outside their interval",
                    n, d.phi.shape[0], self.intercept_, np.round(self.coef_, 4).tolist(),
                    exact, int((self.train_residual_ != 0).sum()), n)
        return self

    def _set_fitted(self, *, intercept: float, coef: np.ndarray, residual: np.ndarray,
                    objective: float, softness: float, n_iter: int) -> None:
        self.intercept_ = float(intercept)
        self.coef_ = readonly(coef)
        self.feature_names_ = tuple(MARGIN_FEATURE_NAMES)
        self.train_residual_ = readonly(residual)
        self.n_train_ = int(residual.shape[0])
        self.objective_ = float(objective)
        self.softness_ = float(softness)
        self.n_iter_ = int(n_iter)

    # ------------------------------------------------------------------ predict

    def predict_log(self, features: np.ndarray, mass_kg: float) -> np.ndarray:
        """Per-waypoint log FOS of one experiment.

        Parameters
        ----------
        features : ndarray, shape (T, 4, 4)
            Model 3 inputs, rad, rad, N, N.
        mass_kg : float
            Package mass, kg (> 0).

        Returns
        -------
        ndarray, shape (T, 4)
            log FOS_{t,j}; NaN where an input of the row is not finite.
        """
        check_fitted(self)
        c = check_positive("reference_force_n", self.reference_force_n, unit="N")
        x = check_experiment("features", features)
        if x.shape[-1] != self.n_inputs_:
            raise ShapeError(f"features has {x.shape[-1]} inputs per row; the model was "
                             f"fitted on {self.n_inputs_} (4: Model 3's, 5: with theta0, "
                             "6: and the swing)")
        phi = margin_features(x, mass_kg, c)
        return self.intercept_ - phi @ self.coef_

    def predict(self, features: np.ndarray, mass_kg: float) -> np.ndarray:
        """Per-waypoint FOS of one experiment.

        Parameters
        ----------
        features : ndarray, shape (T, 4, 4)
            Model 3 inputs ``[θ̂_j, A_j, L_l,j, L_a]``, rad, rad, N, N.
        mass_kg : float
            Package mass, kg (> 0).

        Returns
        -------
        ndarray, shape (T, 4)
            FOS (not log), > 0; NaN where an input of the row is not finite.
        """
        return np.exp(self.predict_log(features, mass_kg))

    def predict_min(self, features: Sequence[np.ndarray], mass_kg: np.ndarray) -> np.ndarray:
        """Margin (exact minimum FOS over waypoints and edges) of each experiment.

        Parameters
        ----------
        features : sequence of ndarray, each shape (T_i, 4, 4)
            Model 3 inputs of each experiment; non-finite rows are skipped.
        mass_kg : ndarray, shape (n,) (or a float for all)
            Package masses, kg (> 0).

        Returns
        -------
        ndarray, shape (n,)
            FOS_i = exp(min_{t,j} log FOS_{t,j}).
        """
        check_fitted(self)
        c = check_positive("reference_force_n", self.reference_force_n, unit="N")
        rows = self._experiment_rows(features, mass_kg, c)
        return np.exp(np.array([float((self.intercept_ - p @ self.coef_).min())
                                for p in rows]))

    # ------------------------------------------------------------------ artifacts

    def to_artifact(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """JSON parameters and arrays that :meth:`from_artifact` turns back into this model.

        Returns
        -------
        params : dict
            Constructor parameters, the intercept and fit figures (JSON-ready).
        arrays : dict of str to ndarray
            ``coef`` (12,) and ``train_residual`` (n_train,), float64.
        """
        check_fitted(self)
        init = json_params(self.get_params())
        params = {
            "model": "MarginModel",
            "features": list(self.feature_names_),
            "init": init,
            "intercept": self.intercept_,
            "n_train": self.n_train_,
            "objective": self.objective_,
            "softness": self.softness_,
            "n_iter": self.n_iter_,
            "n_inputs": self.n_inputs_,
        }
        arrays = {"coef": np.array(self.coef_, dtype=np.float64),
                  "train_residual": np.array(self.train_residual_, dtype=np.float64)}
        return params, arrays

    @classmethod
    def from_artifact(cls, params: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
                      ) -> MarginModel:
        """Rebuild a fitted margin model from :meth:`to_artifact` output (same predictions).

        Raises
        ------
        ArtifactError
            When the parameters describe another model or other features, a field or
            array is missing or malformed, the intercept is outside [-50, 50] (log FOS),
            the softness outside (0, 1e6], a count negative, a weight negative (the
            model would not be monotone) or a parameter is invalid.
        """
        where = "<MarginModel artifact>"
        with artifact_fields(where, params, "MarginModel", MARGIN_FEATURE_NAMES):
            if not isinstance(params["init"], dict):
                raise ArtifactError(where, "init must be an object of constructor parameters")
            init = dict(params["init"])
            # b is a log FOS: |b| > 50 would be a factor of 5e21.
            intercept = float(artifact_number(where, params, "intercept", lower=-50.0,
                                              upper=50.0, unit="(log FOS)"))
            n = artifact_number(where, params, "n_train", lower=1, integer=True)
            objective = float(artifact_number(where, params, "objective"))
            softness = float(artifact_number(where, params, "softness", lower=0.0,
                                             upper=1e6, open_lower=True, unit="(1/log FOS)"))
            n_iter = artifact_number(where, params, "n_iter", lower=0, integer=True)
        check_artifact_params(where, "MarginModel", init, cls._get_param_names())
        got = artifact_float_arrays(where, arrays, {"coef": (N_MARGIN_FEATURES,),
                                                    "train_residual": (n,)})
        if (got["coef"] < 0).any():
            raise ArtifactError(where, f"coef = {got['coef'].tolist()} must be >= 0 (monotone "
                                "model)")
        model = cls(**init)
        try:
            model._validate_params()
        except ValidationError as exc:
            raise ArtifactError(where, f"invalid MarginModel parameters: {exc}") from None
        n_inputs = params.get("n_inputs", N_FEATURES)
        if n_inputs not in INPUT_WIDTHS:
            raise ArtifactError(where, f"n_inputs = {n_inputs!r}; valid: {INPUT_WIDTHS}")
        model.n_inputs_ = int(n_inputs)
        model._set_fitted(intercept=intercept, coef=got["coef"],
                          residual=got["train_residual"], objective=objective,
                          softness=softness, n_iter=n_iter)
        return model


def _masses(mass_kg: object, n: int) -> np.ndarray:
    """Masses (n,) in kg, each finite and > 0; a scalar is used for every experiment."""
    try:
        m = np.asarray(mass_kg, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"mass_kg is not numeric: {exc}") from None
    if m.ndim == 0:
        m = np.full(n, float(m))
    if m.shape != (n,):
        raise ShapeError.expected("mass_kg", m.shape, f"({n},), one mass per experiment (kg)")
    bad = np.flatnonzero(~(np.isfinite(m) & (m > 0)))
    if bad.size:
        i = int(bad[0])
        raise ValidationError(f"mass_kg[{i}] = {m[i]:g} kg must be finite and > 0 kg")
    return m
