"""Scoring and calibrating Model 3: Table III's confusion and the Bayesian fit of E.

* :func:`confusion`, :func:`threshold_sweep`: the safe/unsafe against survived/dropped
  table of Sec. VI-B (Table III) and its F1; :func:`min_fos` of whole experiments.
* :func:`calibration_loss` (Eq. 8) and :func:`calibrate_proportional`: Bayesian
  optimisation of the proportional coefficients E against that loss on validation
  experiments (:mod:`fosplan.models.pseudo_labels` builds the synthetic points).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from fosplan.core.checks import as_array, check_positive, readonly
from fosplan.errors import ShapeError, ValidationError
from fosplan.models.critical import N_FEATURES
from fosplan.models.fos import FOS_MAX, FOSModel, check_features, int_seed
from fosplan.models.pseudo_labels import feature_scale, pseudo_fos

logger = logging.getLogger(__name__)

__all__ = ["CalibrationResult", "CalibrationStep", "calibrate_proportional",
           "calibration_loss", "confusion", "min_fos", "threshold_sweep"]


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
        rows = check_features(f"experiments[{i}]", feats).reshape(-1, N_FEATURES)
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
        a = check_features(f"validation_sets[{i}] features", f).reshape(-1, N_FEATURES)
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
    pool = check_features("synthetic_pool", synthetic_pool).reshape(-1, N_FEATURES)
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
    mparams.setdefault("random_state", int_seed(random_state, rng))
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
    opt = BayesianOptimization(f=objective, pbounds=pbounds, random_state=int_seed(random_state,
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
