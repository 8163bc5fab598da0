"""Fit the margin model to measured margins and calibrate its safety offset.

A recording with a vacuum-derating measurement (``Recording.derating``) carries the
interval of its log FOS = log(1 / v*), v* the critical vacuum fraction
(``docs/campaigns.md``, "Measured margins"). :func:`fit_margin` computes, for every such
recording, the margin model's inputs along its executed motion — Models 1-2 of an
already fitted predictor, the loads of Eq. 9 and the observed θ_j^s(0), exactly what
the predictor computes for a planned trajectory — and fits
:class:`~fosplan.models.margin.MarginModel` to the intervals.

**Safety offset (conformal-style).** The model is refitted with each training package
left out, and with each path family left out; every held-out experiment gives a
residual r = predicted log FOS − the upper end of its measured interval (r > 0: the
model promised more margin than was measured). The offset is the largest such residual
among the held-out experiments the planner could accept (predicted FOS, before the
offset, between 1 and ``relevant_fos``: below 1 a plan is refused whatever the offset,
and plans are accepted near the threshold), so that on every held-out package and
path family the offset-corrected prediction of every such experiment stayed at or
below its measured margin. The held-out coverage (the share of
held-out experiments whose corrected prediction does not exceed the measurement) is
reported per fold kind.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from fosplan.data.recording import Recording
from fosplan.errors import ValidationError
from fosplan.models.margin import MarginModel
from fosplan.models.predictor import FOSPredictor, PackageState, margin_inputs
from fosplan.models.swing_response import swing_overshoot

__all__ = ["RELEVANT_FOS", "MarginFit", "fit_margin", "path_family", "recording_inputs"]

logger = logging.getLogger(__name__)

#: Held-out experiments predicted above this FOS (before the offset) do not set the
#: offset: the planner accepts plans whose predicted FOS is near the threshold.
RELEVANT_FOS: Final = 2.0
#: Frames kept per recording (every ``stride``-th of 240 Hz: 20 Hz).
DEFAULT_STRIDE: Final = 12


@dataclass(frozen=True)
class MarginFit:
    """A fitted margin model with its calibrated offset and held-out figures.

    Attributes
    ----------
    model : MarginModel
        Fitted on every labelled recording.
    offset : float
        Log safety offset (>= 0): the planner divides the model's FOS by exp(offset).
    report : dict
        Experiments, coefficients, held-out residuals and coverage per fold kind.
    """

    model: MarginModel
    offset: float
    report: dict[str, Any]


def path_family(rec: Recording) -> str:
    """The path family of a recording: the kind of motion it belongs to.

    The campaign's families (``metadata["family"]``: slow tilts in place, quintic
    transports, TOPP-RA-timed generated paths, boundary repeats) are the folds of the
    leave-one-path-family-out calibration; a recording without one falls back on the
    path part of its move name (``"{path}-roll{deg}"``), then on ``"unknown"``.
    """
    meta = rec.metadata
    family = meta.get("family")
    if family:
        return str(family)
    move = str(meta.get("move", ""))
    return move.split("-")[0] if move else "unknown"


def recording_inputs(rec: Recording, predictor: FOSPredictor, *,
                     stride: int = DEFAULT_STRIDE) -> tuple[np.ndarray, float]:
    """Margin-model inputs along a recording's executed motion.

    Returns
    -------
    inputs : ndarray, shape (T', 4, 6)
        ``[θ̂, A, L_l, L_a, θ^s(0), swing overshoot]`` at every ``stride``-th frame, rad,
        rad, N, N, rad, rad.
    mass_kg : float
        The mass estimate of the pickup, kg.
    """
    state = PackageState.from_observation(rec.observation)
    feats, _ = predictor.features(state, rec.t, rec.tcp)
    swing = swing_overshoot(rec.t, rec.tcp, state.edge_directions)
    k = int(stride)
    return margin_inputs(feats[::k], state.theta0, swing[::k]), float(state.mass_kg)


def _labels(recs: Sequence[Recording]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.empty(len(recs)), np.empty(len(recs))
    for i, r in enumerate(recs):
        d = getattr(r, "derating", None)
        if d is None:
            raise ValidationError(f"recording {r.experiment_id!r} has no vacuum-derating "
                                  "measurement; simulate with --derate or measure it")
        lo[i], hi[i] = d.log_fos_bounds()
    return lo, hi


def fit_margin(
    recordings: Sequence[Recording],
    predictor: FOSPredictor,
    *,
    stride: int = DEFAULT_STRIDE,
    relevant_fos: float = RELEVANT_FOS,
    model_params: dict[str, Any] | None = None,
    progress: Callable[[str], None] = lambda msg: None,
) -> MarginFit:
    """Fit the margin model and calibrate its offset (see the module docstring).

    Parameters
    ----------
    recordings : sequence of Recording
        Experiments with ``derating`` set (the others are skipped; at least 10 needed).
    predictor : FOSPredictor
        Supplies Models 1-2 (fitted); its Model 3 is not used.
    stride : int
        Keep every ``stride``-th frame of the 240 Hz recordings.
    relevant_fos : float
        Held-out experiments predicted above this FOS do not set the offset.
    model_params : dict, optional
        Keyword arguments of :class:`MarginModel`.
    progress : callable
        Called with a short message per stage.

    Returns
    -------
    MarginFit
    """
    recs = [r for r in recordings if getattr(r, "derating", None) is not None]
    if len(recs) < 10:
        raise ValidationError(f"{len(recs)} recordings carry a measured margin; the margin "
                              "model needs at least 10 (simulate with --derate)")
    params = dict(model_params or {})
    progress(f"margin model: inputs of {len(recs)} experiments")
    inputs = [recording_inputs(r, predictor, stride=stride) for r in recs]
    x = [a for a, _ in inputs]
    m = np.array([b for _, b in inputs])
    lo, hi = _labels(recs)
    packages = np.array([r.package.name for r in recs])
    families = np.array([path_family(r) for r in recs])
    progress("margin model: fit on every experiment")
    model = MarginModel(**params).fit(x, m, lo, hi)

    held: dict[str, dict[str, Any]] = {}
    offset = 0.0
    for kind, groups in (("package", packages), ("path_family", families)):
        names = sorted(set(groups.tolist()))
        if len(names) < 2:
            held[kind] = {"folds": len(names), "note": "fewer than two groups: no fold"}
            continue
        resid = np.full(len(recs), np.nan)
        pred_fos = np.full(len(recs), np.nan)
        for g in names:
            test = np.flatnonzero(groups == g)
            train = np.flatnonzero(groups != g)
            if np.isfinite(lo[train]).sum() + np.isfinite(hi[train]).sum() < 3:
                continue
            progress(f"margin model: held-out {kind} {g}")
            fold = MarginModel(**params).fit([x[i] for i in train], m[train], lo[train],
                                             hi[train])
            p = np.log(fold.predict_min([x[i] for i in test], m[test]))
            pred_fos[test] = np.exp(p)
            resid[test] = p - hi[test]          # > 0: promised more than was measured
        ok = np.isfinite(resid)
        relevant = ok & (pred_fos >= 1.0) & (pred_fos <= relevant_fos)
        worst = float(resid[relevant].max()) if relevant.any() else 0.0
        offset = max(offset, worst, 0.0)
        held[kind] = {"folds": len(names), "experiments": int(ok.sum()),
                      "relevant": int(relevant.sum()), "worst_residual": worst,
                      "residual_q95": (float(np.quantile(resid[ok], 0.95)) if ok.any()
                                       else None),
                      "_resid": resid}
    for h in held.values():
        r = h.pop("_resid", None)
        if r is not None:
            ok = np.isfinite(r)
            h["coverage_with_offset"] = float((r[ok] <= offset + 1e-12).mean())
            h["coverage_without_offset"] = float((r[ok] <= 0.0).mean())
    report = {
        "experiments": len(recs),
        "labels": {"bracketed": int((np.isfinite(lo) & np.isfinite(hi)).sum()),
                   "drops_at_full_vacuum": int((~np.isfinite(lo)).sum()),
                   "holds_at_lowest_vacuum": int((~np.isfinite(hi)).sum())},
        "coefficients": dict(zip(model.feature_names_, model.coef_.tolist(), strict=True)),
        "intercept": model.intercept_, "offset": offset,
        "safety_factor": math.exp(offset), "relevant_fos": relevant_fos,
        "held_out": held, "packages": sorted(set(packages.tolist())),
        "path_families": sorted(set(families.tolist())),
    }
    logger.info("margin model: %d experiments, offset %.3f (factor %.3f)", len(recs),
                offset, math.exp(offset))
    return MarginFit(model, offset, report)
