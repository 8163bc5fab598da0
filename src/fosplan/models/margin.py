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
and edge, the package mass m (kg) and a reference force C (N, the gripper's nominal
total pull-off force) :func:`margin_features` forms F = 7 *harm* features, each >= 0
and non-decreasing in its harmful direction (:data:`MARGIN_FEATURE_NAMES`):

====  ================  ===============================================  ===============
k     name              φ_k                                              harmful when
====  ================  ===============================================  ===============
1     seal_erosion      −log cos(clip(θ̂, 0, 1.45))                      θ̂ grows (>= 0)
2     peel              max(θ̂, 0)                                       θ̂ grows
3     oscillation       max(A, 0)                                        A grows
4     axial_load        log1p(max(L_a, 0) / C)                           L_a grows
5     lateral_load      log1p(|L_l| / C)                                 |L_l| grows
6     seal_axial        φ1 · φ4 (axial pull on an eroded seal)           θ̂ or L_a grows
7     weight            log1p(m g / C), g = 9.81 m/s^2                   m grows
====  ================  ===============================================  ===============

φ6 is a product of two factors that are both >= 0 and non-decreasing, so it is too.
φ7 is constant within an experiment: it stands for the moments of the weight about
the seal that the point-mass loads of Eq. 9 leave out (:mod:`fosplan.models.loads`);
the fit sets its weight to 0 when the data do not want it.

The per-waypoint margin is log-linear with non-negative weights::

    log FOS_{t,j} = b − Σ_k w_k φ_k,{t,j},   w_k >= 0,  b free

so that no harmful input can raise the FOS (monotone by construction), and the
margin of experiment i is the minimum ŷ_i = min_{t,j} log FOS_{t,j}.

Fit
---
b and w minimise ``Σ_i d(ŷ_i, [lo_i, hi_i])^2 + ridge · |w|^2``, d the distance of
ŷ_i to its label interval (0 inside). The minimum over waypoints is replaced by the
smooth minimum ``−τ^-1 log Σ exp(−τ z)`` (:func:`smooth_min`), whose gradient is
analytic (:func:`margin_loss`), and the problem is solved by L-BFGS-B with the bounds
w >= 0, from a non-negative least-squares guess on each experiment's worst row.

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
from typing import Any, Final, NamedTuple

import numpy as np

from fosplan.core._checks import check_finite, check_positive, readonly
from fosplan.data.recording import N_EDGES
from fosplan.errors import ArtifactError, NotFittedError, ShapeError, ValidationError
from fosplan.models.critical import N_FEATURES
from fosplan.models.estimator import ArtifactFiles, EstimatorParams
from fosplan.models.loads import STANDARD_GRAVITY

__all__ = [
    "DEFAULT_REFERENCE_FORCE_N",
    "MARGIN_ARTIFACT_KIND",
    "MARGIN_FEATURE_NAMES",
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
#: Nominal total pull-off force of the paper cell's gripper, N (the default C).
DEFAULT_REFERENCE_FORCE_N: Final = 122.1
#: Curvature at which the seal-erosion feature −log cos θ̂ stops growing, rad (it is
#: 2.5 there; at π/2 it would be infinite).
THETA_CLIP_RAD: Final = 1.45
#: Names of the harm features of :func:`margin_features`, in column order.
MARGIN_FEATURE_NAMES: Final[tuple[str, ...]] = (
    "seal_erosion", "peel", "oscillation", "axial_load", "lateral_load", "seal_axial",
    "weight", "peel_axial", "packing", "packing_axial", "swing", "swing_axial",
)
#: Inputs per waypoint and edge: Model 3's four, optionally followed by the edge's
#: observed initial static curvature θ_j^s(0) (rad), which carries the packing.
N_INPUTS_WITH_PACKING: Final = N_FEATURES + 1
#: ... and then the swing beyond the quasi-static angle toward the edge (rad,
#: :func:`fosplan.models.swing_response.swing_overshoot`).
N_INPUTS_WITH_SWING: Final = N_FEATURES + 2
_WIDTHS: Final = (N_FEATURES, N_INPUTS_WITH_PACKING, N_INPUTS_WITH_SWING)
_N_MARGIN: Final = len(MARGIN_FEATURE_NAMES)
_GRAVITY: Final = abs(float(STANDARD_GRAVITY[2]))  # m/s^2
# Each annealing stage multiplies the temperature τ by this factor.
_ANNEAL_FACTOR: Final = 4.0
# Rounds of "pick each experiment's worst row, refit by bounded least squares" of the
# initial guess.
_INIT_ROUNDS: Final = 4
_INIT_PARAMS: Final = ("reference_force_n", "softness", "ridge", "max_iter", "anneal")


# ---------------------------------------------------------------- features


def _experiment(name: str, x: object) -> np.ndarray:
    """``x`` as a float array of shape (T, 4, 4); NaN and ±inf pass (missing rows)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} is not numeric: {exc}") from None
    if a.ndim != 3 or a.shape[1] != N_EDGES or a.shape[2] not in _WIDTHS:
        raise ShapeError.expected(name, a.shape, f"(T, {N_EDGES}, {N_FEATURES}) with features "
                                  "[theta (rad), amplitude (rad), lateral (N), axial (N)], "
                                  f"or (T, {N_EDGES}, {N_INPUTS_WITH_PACKING}) with theta0 "
                                  f"(rad), or (T, {N_EDGES}, {N_INPUTS_WITH_SWING}) with "
                                  "theta0 and the swing overshoot (rad)")
    return a


def _harm(x: np.ndarray, mass_kg: float, reference_force_n: float) -> np.ndarray:
    """Harm features (..., 10) of validated inputs (..., 4 or 5); NaN where an input is not
    finite."""
    theta, amp, lateral, axial = (x[..., k] for k in range(N_FEATURES))
    seal = -np.log(np.cos(np.clip(theta, 0.0, THETA_CLIP_RAD)))
    axial_n = np.log1p(np.maximum(axial, 0.0) / reference_force_n)
    out = np.empty((*x.shape[:-1], _N_MARGIN))
    out[..., 0] = seal
    out[..., 1] = np.maximum(theta, 0.0)
    out[..., 2] = np.maximum(amp, 0.0)
    out[..., 3] = axial_n
    out[..., 4] = np.log1p(np.abs(lateral) / reference_force_n)
    out[..., 5] = seal * axial_n
    out[..., 6] = math.log1p(mass_kg * _GRAVITY / reference_force_n)
    out[..., 7] = np.maximum(theta, 0.0) * axial_n
    # the packing: the edge's observed initial curvature (0 when not given)
    theta0 = (np.maximum(x[..., N_FEATURES], 0.0) if x.shape[-1] > N_FEATURES
              else np.zeros(x.shape[:-1]))
    out[..., 8] = theta0
    out[..., 9] = theta0 * axial_n
    swing = (np.maximum(x[..., N_FEATURES + 1], 0.0) if x.shape[-1] > N_FEATURES + 1
             else np.zeros(x.shape[:-1]))
    out[..., 10] = swing
    out[..., 11] = swing * axial_n
    # clip(-inf) and max(-inf, 0) would turn a missing input into a finite feature.
    out[~np.isfinite(x).all(axis=-1)] = np.nan
    return out


def margin_features(
    features: np.ndarray, mass_kg: float,
    reference_force_n: float = DEFAULT_REFERENCE_FORCE_N,
) -> np.ndarray:
    """Harm features φ of every waypoint and edge of one experiment.

    Parameters
    ----------
    features : ndarray, shape (T, 4, 4)
        Model 3 inputs ``[θ̂_j, A_j, L_l,j, L_a]`` per sample and edge, rad, rad, N, N
        (:func:`~fosplan.models.predictor.motion_features`). Rows holding NaN or ±inf
        give NaN features.
    mass_kg : float
        Package mass m, kg (> 0).
    reference_force_n : float
        Reference force C, N (> 0): the gripper's nominal total pull-off force.

    Returns
    -------
    ndarray, shape (T, 4, 7)
        φ in :data:`MARGIN_FEATURE_NAMES` order (dimensionless, except peel and
        oscillation in rad); each >= 0 and non-decreasing in its harmful input.
    """
    x = _experiment("features", features)
    m = check_positive("mass_kg", mass_kg, unit="kg")
    c = check_positive("reference_force_n", reference_force_n, unit="N")
    return _harm(x, m, c)


# ---------------------------------------------------------------- objective


def smooth_min(z: np.ndarray, softness: float) -> float:
    """Smooth minimum ``−τ^-1 log Σ exp(−τ z)`` of a vector (exact minimum for τ = inf).

    Parameters
    ----------
    z : ndarray, shape (R,)
        Values, here log FOS (R >= 1, finite).
    softness : float
        Temperature τ, in units of 1/z (> 0; ``math.inf`` for the exact minimum).

    Returns
    -------
    float
        A value in [min z − log(R) / τ, min z].
    """
    za = np.asarray(z, dtype=np.float64).ravel()
    if za.size == 0:
        raise ValidationError("smooth_min needs a non-empty vector")
    check_finite("z", za, unit="(log FOS)")
    tau = _temperature(softness)
    lo = float(za.min())
    if tau == math.inf:
        return lo
    return lo - float(np.log(np.exp(-tau * (za - lo)).sum())) / tau


def _temperature(softness: object) -> float:
    """τ as a float: > 0 and finite, or ``math.inf`` (the exact minimum)."""
    if isinstance(softness, (int, float, np.integer, np.floating)) and softness == math.inf:
        return math.inf
    return check_positive("softness", softness, unit="(1/log FOS)")


def interval_residual(y: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Signed distance of predictions to their label intervals: y − clip(y, lower, upper).

    Parameters
    ----------
    y, lower, upper : ndarray, shape (n,)
        Predicted log FOS and the interval bounds (±inf for censoring).

    Returns
    -------
    ndarray, shape (n,)
        0 inside the interval, > 0 above the upper bound (predicted safer than
        measured: the unsafe side), < 0 below the lower bound.
    """
    ya = np.asarray(y, dtype=np.float64)
    return ya - np.clip(ya, lower, upper)


class _Design(NamedTuple):
    """Finite harm rows of all experiments, stacked (internal)."""

    phi: np.ndarray      # (R, F)
    starts: np.ndarray   # (n,) first row of each experiment
    group: np.ndarray    # (R,) experiment of each row
    lower: np.ndarray    # (n,)
    upper: np.ndarray    # (n,)


def _design(phi: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray) -> _Design:
    counts = np.array([p.shape[0] for p in phi], dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    group = np.repeat(np.arange(len(phi), dtype=np.intp), counts)
    return _Design(np.ascontiguousarray(np.concatenate(phi, axis=0)), starts, group,
                   lower, upper)


def _loss(params: np.ndarray, d: _Design, softness: float, ridge: float
          ) -> tuple[float, np.ndarray, np.ndarray]:
    """Objective, gradient (1 + F,) and the (smooth) experiment log FOS (n,)."""
    b, w = params[0], params[1:]
    z = b - d.phi @ w
    zmin = np.minimum.reduceat(z, d.starts)
    gap = z - zmin[d.group]                     # >= 0, 0 at each experiment's minimum
    if softness == math.inf:
        e = (gap == 0.0).astype(np.float64)
        s = zmin
        total = np.add.reduceat(e, d.starts)
    else:
        e = np.exp(-softness * gap)
        total = np.add.reduceat(e, d.starts)      # >= 1
        s = zmin - np.log(total) / softness
    r = interval_residual(s, d.lower, d.upper)
    p = e / total[d.group]                      # softmax weights, sum 1 per experiment
    pbar = np.add.reduceat(p[:, None] * d.phi, d.starts, axis=0)   # (n, F) = -ds/dw
    value = float(r @ r + ridge * (w @ w))
    grad = np.empty_like(params)
    grad[0] = 2.0 * r.sum()
    grad[1:] = -2.0 * (pbar.T @ r) + 2.0 * ridge * w
    return value, grad, s


def margin_loss(
    params: np.ndarray, phi: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray,
    *, softness: float, ridge: float = 0.0,
) -> tuple[float, np.ndarray]:
    """Fit objective of :class:`MarginModel` and its analytic gradient.

    ``L(b, w) = Σ_i d(s_i, [lo_i, hi_i])^2 + ridge · |w|^2`` with s_i the smooth
    minimum (:func:`smooth_min`) over the rows r of experiment i of
    ``z_r = b − φ_r · w``. With p_r the softmax weights exp(−τ z_r) / Σ exp(−τ z),
    ``ds_i/db = 1`` and ``ds_i/dw = −Σ_r p_r φ_r``.

    Parameters
    ----------
    params : ndarray, shape (1 + F,)
        [b, w_1, ..., w_F]: intercept (log FOS) and weights (log FOS per feature unit).
    phi : sequence of ndarray, each shape (R_i, F)
        Finite harm rows of each experiment (R_i >= 1), e.g. the finite rows of
        :func:`margin_features` reshaped to (-1, F).
    lower, upper : ndarray, shape (n,)
        Label interval of each experiment's log FOS (±inf for censoring).
    softness : float
        Temperature τ, 1/log FOS (> 0; ``math.inf``: exact minimum, a subgradient).
    ridge : float
        Weight of |w|^2 (>= 0).

    Returns
    -------
    value : float
    grad : ndarray, shape (1 + F,)
    """
    if len(phi) == 0:
        raise ValidationError("phi is empty; margin_loss needs at least one experiment")
    rows = [np.asarray(p, dtype=np.float64) for p in phi]
    f = rows[0].shape[-1] if rows[0].ndim == 2 else -1
    for i, p in enumerate(rows):
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] != f:
            raise ShapeError.expected(f"phi[{i}]", p.shape, f"(R >= 1, {f})")
        if not np.isfinite(p).all():
            raise ValidationError(f"phi[{i}] holds NaN or infinity; pass finite rows only")
    theta = np.asarray(params, dtype=np.float64)
    if theta.shape != (1 + f,):
        raise ShapeError.expected("params", theta.shape, f"({1 + f},) = [b, w_1..w_{f}]")
    n = len(rows)
    lo, hi = _bounds(lower, upper, n)
    tau = _temperature(softness)
    lam = check_positive("ridge", ridge, unit="(per squared weight)", strict=False)
    value, grad, _ = _loss(theta, _design(rows, lo, hi), tau, lam)
    return value, grad


def _bounds(lower: object, upper: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated interval bounds (n,) of log FOS: no NaN, lower < inf, upper > -inf."""
    out = []
    for name, v in (("lower", lower), ("upper", upper)):
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"{name} is not numeric: {exc}") from None
        if a.shape != (n,):
            raise ShapeError.expected(name, a.shape, f"({n},), one log FOS bound per "
                                      "experiment")
        bad = np.flatnonzero(np.isnan(a) | (a == (np.inf if name == "lower" else -np.inf)))
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"{name}[{i}] = {a[i]} (log FOS) is not a valid bound; "
                                  f"{name} must be finite or "
                                  f"{'-inf' if name == 'lower' else '+inf'}")
        a.setflags(write=False)
        out.append(a)
    lo, hi = out
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValidationError(f"lower > upper for experiment {i}: [{lo[i]:g}, {hi[i]:g}] "
                              "(log FOS) is not an interval")
    return lo, hi


# ---------------------------------------------------------------- model


class MarginModel(EstimatorParams, ArtifactFiles):
    """Monotone log-linear FOS model fitted on interval-censored experiment margins.

    ``log FOS_{t,j} = b − Σ_k w_k φ_k,{t,j}`` with w >= 0 and φ the harm features of
    :func:`margin_features`; the margin of an experiment is the minimum over its
    waypoints and edges. See the module docstring for the features and the fit.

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
    coef_ : ndarray, shape (7,)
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

    _param_names = _INIT_PARAMS
    _artifact_kind = MARGIN_ARTIFACT_KIND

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

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise NotFittedError("MarginModel is not fitted yet; call fit(features, mass_kg, "
                                 "lower, upper) or MarginModel.from_artifact first")

    # ------------------------------------------------------------------ inputs

    def _experiment_rows(self, features: Sequence[np.ndarray], mass_kg: object,
                         c: float) -> list[np.ndarray]:
        """Finite harm rows (R_i, 7) of each experiment, validated."""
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
            x = _experiment(f"features[{i}]", f)
            if want is None:
                want = x.shape[-1]
            if x.shape[-1] != want:
                raise ShapeError(f"features[{i}] has {x.shape[-1]} inputs per row; the model "
                                 f"{'was fitted on' if hasattr(self, 'n_inputs_') else 'got'}"
                                 f" {want} (4: Model 3's, 5: with theta0, 6: and the swing)")
            phi = _harm(x, float(masses[i]), c).reshape(-1, _N_MARGIN)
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
        lo, hi = _bounds(lower, upper, n)
        informative = np.isfinite(lo) | np.isfinite(hi)
        if int(informative.sum()) < 3:
            raise ValidationError(f"{int(informative.sum())} of {n} experiments have a finite "
                                  "log FOS bound; MarginModel needs at least 3")
        d = _design(rows, lo, hi)
        # Optimise u = w · scale (features of unit spread: better conditioned).
        scale = d.phi.std(axis=0)
        scale = np.where(scale > 1e-12, scale, 1.0)
        to_params = np.concatenate([[1.0], 1.0 / scale])

        def fun(u: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
            value, grad, _ = _loss(u * to_params, d, tau, lam)
            return value, grad * to_params

        u = _initial_guess(d, informative) / to_params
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
            exact = _loss(u * to_params, d, math.inf, lam)[0]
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
        s = _loss(params, d, math.inf, lam)[2]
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
        self._check_fitted()
        c = check_positive("reference_force_n", self.reference_force_n, unit="N")
        x = _experiment("features", features)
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
        self._check_fitted()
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
            ``coef`` (7,) and ``train_residual`` (n_train,), float64.
        """
        self._check_fitted()
        init = {k: (v.item() if isinstance(v, np.generic) else v)
                for k, v in self.get_params().items()}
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
        """Rebuild a fitted model from :meth:`to_artifact` output; predictions are identical.

        Raises
        ------
        ArtifactError
            When a parameter or array is missing or inconsistent.
        """
        where = "<MarginModel artifact>"
        try:
            if params.get("model") != "MarginModel":
                raise ArtifactError(where, f"params describe {params.get('model')!r}, "
                                    "not a 'MarginModel'")
            if list(params.get("features", [])) != list(MARGIN_FEATURE_NAMES):
                raise ArtifactError(where, f"features {params.get('features')!r} differ from "
                                    f"{list(MARGIN_FEATURE_NAMES)}")
            init = dict(params["init"])
            intercept = float(params["intercept"])
            n = int(params["n_train"])
            objective = float(params["objective"])
            softness = float(params["softness"])
            n_iter = int(params["n_iter"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ArtifactError(where, f"malformed MarginModel params: {exc!r}") from None
        unknown = sorted(set(init) - set(_INIT_PARAMS))
        if unknown:
            raise ArtifactError(where, f"unknown MarginModel parameters {unknown}")
        if not math.isfinite(intercept):
            raise ArtifactError(where, f"intercept = {intercept} is not finite")
        got: dict[str, np.ndarray] = {}
        for name, shape in (("coef", (_N_MARGIN,)), ("train_residual", (n,))):
            if name not in arrays:
                raise ArtifactError(where, f"lacks array {name!r}")
            a = np.asarray(arrays[name])
            if a.shape != shape or a.dtype != np.float64:
                raise ArtifactError(where, f"array {name!r} has shape {a.shape} and dtype "
                                    f"{a.dtype}, expected {shape} float64")
            if not np.isfinite(a).all():
                raise ArtifactError(where, f"array {name!r} holds NaN or infinity")
            got[name] = a
        if (got["coef"] < 0).any():
            raise ArtifactError(where, f"coef = {got['coef'].tolist()} must be >= 0 (monotone "
                                "model)")
        model = cls(**init)
        try:
            model._validate_params()
        except ValidationError as exc:
            raise ArtifactError(where, f"invalid MarginModel parameters: {exc}") from None
        n_inputs = params.get("n_inputs", N_FEATURES)
        if n_inputs not in _WIDTHS:
            raise ArtifactError(where, f"n_inputs = {n_inputs!r}; valid: {_WIDTHS}")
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


def _initial_guess(d: _Design, informative: np.ndarray) -> np.ndarray:
    """[b, w] by bounded least squares (w >= 0) of each experiment's worst row on its label.

    The target of an experiment is the midpoint of a finite interval or its finite
    bound; the worst row is first the one of largest standardized harm, then the
    minimum under the current guess, for a few rounds.
    """
    from scipy.optimize import lsq_linear

    lo, hi = d.lower[informative], d.upper[informative]
    target = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi),
                      np.where(np.isfinite(lo), lo, hi))
    scale = d.phi.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    score = d.phi @ (1.0 / scale)                     # standardized harm, larger is worse
    idx = np.flatnonzero(informative)
    params = np.zeros(1 + _N_MARGIN)
    for r in range(_INIT_ROUNDS):
        if r > 0:
            score = d.phi @ params[1:]                # harm under the current guess
        worst = _segment_argmax(score, d)[idx]
        a = np.hstack([np.ones((idx.size, 1)), -d.phi[worst] / scale])
        res = lsq_linear(a, target, bounds=([-np.inf] + [0.0] * _N_MARGIN,
                                            [np.inf] * (1 + _N_MARGIN)))
        params = np.concatenate([[res.x[0]], np.maximum(res.x[1:], 0.0) / scale])
    return params


def _segment_argmax(score: np.ndarray, d: _Design) -> np.ndarray:
    """Row index (n,) of the largest ``score`` within each experiment (first on ties)."""
    top = score == np.maximum.reduceat(score, d.starts)[d.group]
    rows = np.flatnonzero(top)
    _, first = np.unique(d.group[rows], return_index=True)
    return rows[first]
