"""Fit the whole FOS predictor from recorded experiments (the paper's training phase).

:func:`fit_predictor` takes recordings (a testbed campaign, or a real cell's dataset)
and fits, in order:

1. **Model 1** on the quasi-static frames of the fitting experiments;
2. **Model 2** on their envelope rows (λ chosen on a split of those experiments);
3. **Model 3**: every experiment's *predicted* features along its executed trajectory
   (θ^s(0) from its pickup cloud, Models 1-2, loads) — the same quantities the
   predictor computes for a planned trajectory, so that FOS = 1 means "on the verge" in
   the predictor's own coordinates. Critical points (Eq. 7) come from the failures,
   within ``window_s`` before the drop; the synthetic pool from the successes; E is
   searched by Bayesian optimisation against Eq. 8 on the near-failure experiments
   (the fastest successes and slowest failures of each package-and-move group that
   holds both outcomes, as the paper's 48 "critical trajectories");
4. the **threshold**: the smallest value of a grid, and never below the paper's 1.06,
   at which no calibration experiment that dropped is predicted safe, for the GPR mean
   and for its lower confidence bound. The calibration experiments come from the
   training packages; on packages outside them a lower threshold than the paper's
   margin let drops through (``docs/fos.md``), so the paper's value is a floor;
5. the **confusion counts** on the held-out experiments, which took no part in 1-4.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from fosplan.core.initial_state import initial_curvature
from fosplan.data.recording import Recording
from fosplan.errors import FosplanError, ValidationError
from fosplan.models.amplitude import AmplitudeModel
from fosplan.models.amplitude_inputs import default_history
from fosplan.models.critical import critical_point, near_failure
from fosplan.models.fos import LOWER_BOUND_Z
from fosplan.models.fos_calibration import (
    calibrate_proportional,
    confusion,
    min_fos,
    threshold_sweep,
)
from fosplan.models.package_range import PackageRange
from fosplan.models.predictor import (
    DEFAULT_THRESHOLD,
    FOSPredictor,
    PackageState,
    motion_features,
)
from fosplan.models.training import amplitude_rows, static_samples

__all__ = [
    "PAPER_E",
    "THRESHOLD_GRID",
    "FeatureSet",
    "evaluate_predictor",
    "evaluate_rules",
    "fit_predictor",
    "fit_split",
    "recording_features",
]

logger = logging.getLogger(__name__)

#: The paper's calibrated E for [θ, A, L_l, L_a] (Sec. VI-B), for comparison and as the
#: first point the Bayesian optimisation evaluates.
PAPER_E: Final = (0.28, 1.0, 0.73, 1.04)
#: Thresholds swept for the choice (Sec. VI-B tested 1.05, 1.06, 1.07).
THRESHOLD_GRID: Final = tuple(np.round(np.arange(1.00, 1.301, 0.01), 2).tolist())


@dataclass(frozen=True, eq=False)
class FeatureSet:
    """Predicted Model 3 inputs of one experiment.

    Attributes
    ----------
    experiment_id : str
    t : ndarray, shape (T,)
        Frame times kept (every ``stride``-th), s.
    features : ndarray, shape (T, 4, 4)
    dropped : bool
    drop_time_s : float or None
    group : tuple of str
        (package, move) of the experiment.
    speed : float
        Peak TCP linear acceleration, m/s^2 (orders a group by aggressiveness).
    """

    experiment_id: str
    t: np.ndarray
    features: np.ndarray
    dropped: bool
    drop_time_s: float | None
    group: tuple[str, str]
    speed: float


def _state(rec: Recording) -> PackageState:
    """θ^s(0) from the pickup cloud; the first MoCap frames when the cloud gives none."""
    try:
        return PackageState.from_observation(rec.observation)
    except (FosplanError, ValueError):
        th0, _ = initial_curvature(rec.curvature)
        th0 = np.where(np.isfinite(th0), th0, 0.0)
        return PackageState.from_observation(rec.observation, theta0=th0)


def recording_features(rec: Recording, static, amplitude, *, stride: int = 6) -> FeatureSet:
    """Predicted features along one recording's executed motion (every ``stride`` frames)."""
    state = _state(rec)
    feats, _ = motion_features(static, amplitude, state, rec.t, rec.tcp)
    keep = np.arange(0, rec.n_frames, int(stride))
    move = str(rec.metadata.get("move", ""))
    speed = float(np.max(np.linalg.norm(rec.tcp.linear_acceleration, axis=1)))
    return FeatureSet(rec.experiment_id, rec.t[keep], feats[keep], rec.dropped,
                      rec.drop_time_s, (rec.package.name, move), speed)


def _split(recs: Sequence[Recording], fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Held-out indices, stratified by outcome (both outcomes in both parts when possible)."""
    rng = np.random.default_rng(seed)
    held: list[int] = []
    for outcome in (True, False):
        idx = np.array([i for i, r in enumerate(recs) if r.dropped == outcome])
        if idx.size:
            k = round(fraction * idx.size)
            if idx.size >= 2:
                k = min(max(k, 1), idx.size - 1)
            held += rng.choice(idx, size=k, replace=False).tolist()
    held_set = set(held)
    return [i for i in range(len(recs)) if i not in held_set], sorted(held)


def fit_split(recs: Sequence[Recording], holdout_fraction: float, seed: int
              ) -> tuple[list[Recording], list[Recording]]:
    """The fitting and the held-out recordings of :func:`fit_predictor` (stratified by
    outcome, ``holdout_fraction`` held out, drawn with ``seed``)."""
    fit_idx, held_idx = _split(recs, holdout_fraction, seed)
    return [recs[i] for i in fit_idx], [recs[i] for i in held_idx]


def _choose_threshold(fos_min: np.ndarray, dropped: np.ndarray,
                      floor: float = DEFAULT_THRESHOLD) -> float:
    """The smallest grid threshold >= ``floor`` that predicts no dropped experiment safe."""
    for thr in THRESHOLD_GRID:
        if thr >= floor - 1e-12 and confusion(fos_min, dropped, thr)["safe_but_dropped"] == 0:
            return float(thr)
    logger.warning("no threshold up to %.2f keeps every dropped calibration experiment "
                   "unsafe; using it", THRESHOLD_GRID[-1])
    return float(THRESHOLD_GRID[-1])


def fit_predictor(
    recordings: Sequence[Recording],
    *,
    seed: int = 0,
    holdout_fraction: float = 0.2,
    window_s: float = 0.25,
    stride: int = 6,
    n_iter: int = 20,
    conservative_z: float | None = None,
    amplitude_params: dict[str, Any] | None = None,
    fos_model: str = "paper",
    progress: Callable[[str], None] = lambda stage: None,
) -> tuple[FOSPredictor, dict[str, Any]]:
    """Fit Models 1-3 and the threshold from recordings; report held-out figures.

    Parameters
    ----------
    recordings : sequence of Recording
        Experiments with unique ``experiment_id``; some must have dropped.
    seed : int
        Seeds the hold-out split, Model 2's subsampling and the Bayesian optimisation.
    holdout_fraction : float
        Share of experiments (per outcome) kept out of every fit, for the confusion counts.
    window_s : float
        T of Eq. 7, s: the critical point is the maximum of each feature within this
        time before the drop.
    stride : int
        Frames skipped between feature rows (240 Hz / 6 = 40 Hz).
    n_iter : int
        Bayesian optimisation steps after its initial points.
    conservative_z : float or None, default None
        Decision rule of the returned predictor: the GPR mean as in the paper (None),
        or FOS = mean − z·std (z = 1.645: a one-sided 95 % lower bound), safer for
        packages outside the training range but slower to plan with and much more
        conservative (``docs/fos.md``, ``docs/planning.md``). Thresholds are chosen for
        both rules and reported.
    amplitude_params : dict, optional
        Extra :class:`AmplitudeModel` parameters.
    progress : callable
        Called with the name of each stage as it starts.

    Returns
    -------
    predictor : FOSPredictor
    report : dict
        JSON-ready figures of Models 1-3, the threshold sweep and the held-out confusion.
    """
    recs = list(recordings)
    if not 0 < holdout_fraction < 1:
        raise ValidationError(f"holdout_fraction = {holdout_fraction:g} is outside (0, 1)")
    if len({r.experiment_id for r in recs}) != len(recs):
        raise ValidationError("experiment ids are not unique")
    n_drop = sum(r.dropped for r in recs)
    if n_drop < 4:
        raise ValidationError(f"{n_drop} of {len(recs)} experiments dropped; Model 3 needs at "
                              "least 4 failures (critical points) to be fitted")
    timings: dict[str, float] = {}
    fit, held = fit_split(recs, holdout_fraction, seed)

    progress("Model 1: static curvature")
    t0 = time.perf_counter()
    model1 = static_samples(fit).fit(random_state=seed)
    timings["model1_s"] = time.perf_counter() - t0

    progress("Model 2: amplitude (SINDy)")
    t0 = time.perf_counter()
    model2 = AmplitudeModel(**{"threshold": None, "random_state": seed,
                               **(amplitude_params or {})})
    n_wp, step_s = default_history(model2.features)
    rows = amplitude_rows(fit, model1, stride=stride, n=n_wp, step_s=step_s,
                          features=model2.features).finite()
    model2.fit(rows.X, rows.U, rows.A, groups=rows.group)
    n_rows = len(rows)
    del rows
    timings["model2_s"] = time.perf_counter() - t0

    progress("Model 3: features, critical points, calibration of E")
    t0 = time.perf_counter()
    fsets = [recording_features(r, model1, model2, stride=stride) for r in fit]
    failures = [f for f in fsets if f.dropped]
    critical = []
    for f in failures:
        try:
            critical.append(critical_point(f.t, f.features[..., 0], f.features[..., 1],
                                           f.features[..., 2], f.features[:, 0, 3],
                                           f.drop_time_s, window_s))
        except ValidationError as exc:
            logger.info("%s: no critical point (%s)", f.experiment_id, exc)
    if len(critical) < 2:
        raise ValidationError(f"{len(critical)} critical point(s) from {len(failures)} failures; "
                              "Model 3 needs at least 2")
    nf = near_failure([f.group for f in fsets], np.array([f.speed for f in fsets]),
                      np.array([f.dropped for f in fsets]), per_group=2)
    calib_idx = sorted(set(nf.failed.tolist()) | set(nf.survived.tolist()))
    if len(calib_idx) < 4:  # too few boundary groups: fall back to every fitting experiment
        calib_idx = list(range(len(fsets)))
    validation_sets = [(fsets[i].features, fsets[i].dropped) for i in calib_idx]
    pool = np.concatenate([f.features.reshape(-1, 4) for f in fsets if not f.dropped])
    cal = calibrate_proportional(np.asarray(critical), pool, validation_sets, n_iter=n_iter,
                                 probe=(PAPER_E,), random_state=seed)
    timings["model3_s"] = time.perf_counter() - t0

    progress("threshold and held-out evaluation")
    z = conservative_z
    cal_drop = np.asarray(cal.validation_dropped)
    cal_feats = [feats for feats, _ in validation_sets]
    cal_min = {"mean": np.asarray(cal.validation_fos_min),
               "lower_bound": min_fos(cal.model, cal_feats, z=z if z else LOWER_BOUND_Z)}
    thresholds = {rule: _choose_threshold(cal_min[rule], cal_drop) for rule in cal_min}
    rule = "mean" if z is None else "lower_bound"
    threshold = thresholds[rule]
    predictor = FOSPredictor(model1, model2, cal.model, threshold=threshold, conservative_z=z,
                             n_waypoints=n_wp, step_s=step_s,
                             package_range=PackageRange.from_specs(
                                 r.observation.spec for r in fit))
    held_sets = [recording_features(r, model1, model2, stride=stride) for r in held]
    held_drop = np.array([f.dropped for f in held_sets])
    held_min = {"mean": np.array([float(np.min(cal.model.predict(f.features)))
                                  for f in held_sets]),
                "lower_bound": min_fos(cal.model, [f.features for f in held_sets],
                                       z=z if z else LOWER_BOUND_Z) if held_sets else np.empty(0)}
    report = {
        "experiments": {"total": len(recs), "fit": len(fit), "held_out": len(held),
                        "dropped_fit": int(sum(r.dropped for r in fit)),
                        "dropped_held_out": int(held_drop.sum())},
        "model1": model1.to_dict(),
        "model2": {"threshold": model2.threshold_, "active_terms": len(model2.active_terms_),
                   "library_terms": len(model2.feature_names_), "rmse_rad": model2.rmse_,
                   "rows": n_rows, "fit_rows": model2.n_samples_},
        "model3": {"E": cal.E.tolist(), "paper_E": list(PAPER_E), "loss": cal.loss,
                   "critical_points": len(critical), "calibration_experiments": len(calib_idx),
                   "synthetic_points": cal.n_synthetic, "window_s": window_s,
                   "feature_scale": np.asarray(cal.scale).tolist()},
        "threshold": threshold,
        "decision": rule,
        "conservative_z": z,
        "thresholds": thresholds,
        "threshold_rule": "smallest of 1.06..1.30 (never below the paper's 1.06) at which no "
                          "dropped calibration experiment is predicted safe, for each "
                          "decision rule",
        "mean_fos": {"dropped": float(cal_min["mean"][cal_drop].mean()) if cal_drop.any()
                     else None,
                     "survived": float(cal_min["mean"][~cal_drop].mean())
                     if (~cal_drop).any() else None},
        "calibration_sweep": {r: threshold_sweep(cal_min[r], cal_drop, THRESHOLD_GRID)
                              for r in cal_min},
        "held_out": ({r: confusion(held_min[r], held_drop, thresholds[r]) for r in held_min}
                     if len(held) else None),
        "seconds": {k: round(v, 2) for k, v in timings.items()},
        "seed": seed,
        "package_range": predictor.package_range.to_params(),
    }
    # the margin model, when the fitting experiments carry measured margins
    with_margin = [r for r in fit if getattr(r, "derating", None) is not None]
    if with_margin:
        from fosplan.models.margin_fit import fit_margin

        progress("margin model: measured margins, calibrated offset")
        t0 = time.perf_counter()
        mfit = fit_margin(with_margin, predictor, progress=progress)
        predictor.margin, predictor.margin_offset = mfit.model, mfit.offset
        margin_view = predictor.with_options(fos_model="margin")
        held_margin = [r for r in held if getattr(r, "derating", None) is not None]
        if held_margin:
            mins = np.array([margin_view.predict_motion(_state(r), r.t, r.tcp).min_fos
                             for r in held_margin])
            drops = np.array([r.dropped for r in held_margin])
            mfit.report["held_out_confusion"] = confusion(
                mins, drops, margin_view.active_threshold)
        report["margin"] = mfit.report
        timings["margin_s"] = time.perf_counter() - t0
        report["seconds"] = {k: round(v, 2) for k, v in timings.items()}
    elif fos_model == "margin":
        raise ValidationError("fos_model = 'margin' needs recordings with measured margins "
                              "(vacuum derating: 'fosplan simulate --derate')")
    if fos_model not in ("paper", "margin"):
        raise ValidationError(f"fos_model = {fos_model!r}; valid: paper, margin")
    predictor.fos_model = fos_model
    report["fos_model"] = fos_model
    predictor.report = report
    return predictor, report


def evaluate_predictor(
    predictor: FOSPredictor,
    recordings: Sequence[Recording],
    *,
    stride: int = 6,
    thresholds: Sequence[float] = THRESHOLD_GRID,
) -> dict[str, Any]:
    """Table III on recordings the predictor never saw: predicted safe vs what happened.

    Each experiment's minimum FOS is taken over its whole executed trajectory (as the
    planner would see it before execution), with the predictor's own decision rule
    (mean, or the lower bound in conservative mode).

    Returns
    -------
    dict
        ``confusion`` at ``predictor.threshold`` (counts and ``f1``), ``percent`` of
        each cell, the ``sweep`` over ``thresholds``, and per experiment
        ``{"experiment_id", "min_fos", "dropped"}``.
    """
    return evaluate_rules(predictor, recordings,
                          {"rule": (predictor.conservative_z, predictor.threshold)},
                          stride=stride, thresholds=thresholds)["rule"]


def evaluate_rules(
    predictor: FOSPredictor,
    recordings: Sequence[Recording],
    rules: dict[str, tuple[float | None, float]],
    *,
    stride: int = 6,
    thresholds: Sequence[float] = THRESHOLD_GRID,
) -> dict[str, dict[str, Any]]:
    """:func:`evaluate_predictor` for several decision rules at the cost of one.

    The features and the GPR mean and std of every recording are computed once; each
    rule ``name: (z, threshold)`` then decides on ``mean - z * std`` (the mean when z is
    None) against its threshold.

    Returns
    -------
    dict
        Per rule name, what :func:`evaluate_predictor` returns.
    """
    if not rules:
        raise ValidationError("rules is empty: give at least one name: (z, threshold)")
    want_std = any(z is not None for z, _ in rules.values())
    mins: dict[str, list[float]] = {name: [] for name in rules}
    ids, dropped = [], []
    for rec in recordings:
        state = _state(rec)
        keep = np.arange(0, rec.n_frames, int(stride))
        feats, _ = predictor.features(state, rec.t, rec.tcp)
        if want_std:
            mean, std = predictor.fos.predict(feats[keep], return_std=True)
        else:
            mean, std = predictor.fos.predict(feats[keep]), None
        for name, (z, _) in rules.items():
            fos = mean if z is None else mean - z * std
            mins[name].append(float(np.min(fos)))
        ids.append(rec.experiment_id)
        dropped.append(bool(rec.dropped))
    if not ids:
        raise ValidationError("no recording to evaluate")
    drop = np.array(dropped)
    n = len(ids)
    cells = ("safe_and_survived", "safe_but_dropped", "unsafe_but_survived",
             "unsafe_and_dropped")
    out = {}
    for name, (_, thr) in rules.items():
        fmin = np.array(mins[name])
        conf = confusion(fmin, drop, thr)
        out[name] = {"threshold": thr, "experiments": n, "dropped": int(drop.sum()),
                     "confusion": conf, "percent": {k: 100.0 * conf[k] / n for k in cells},
                     "sweep": threshold_sweep(fmin, drop, thresholds),
                     "per_experiment": [{"experiment_id": e, "min_fos": f, "dropped": d}
                                        for e, f, d in zip(ids, mins[name], dropped,
                                                           strict=True)]}
    return out
