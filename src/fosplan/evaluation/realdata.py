"""Checks of curvature extraction and Model 1 against the real MoCap recordings."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fosplan.core.initial_state import THETA0_FRAMES
from fosplan.data.mocap import MocapRun, list_mocap_runs, read_mocap_run
from fosplan.errors import ValidationError
from fosplan.models.static import StaticCurvatureModel
from fosplan.models.training import StaticSamples, quasi_static_samples
from fosplan.perception.mocap import mocap_curvature_series, quasi_static_mask

__all__ = ["RealDataReport", "model1_on_runs"]

logger = logging.getLogger(__name__)

#: Figures of the paper's Model 1 evaluation (Sec. VI-B), for comparison only.
PAPER_KAPPA = 0.7465
PAPER_RMSE_RAD = 0.01455


@dataclass(frozen=True)
class RealDataReport:
    """Model 1 fitted on the quasi-static frames of real runs."""

    runs: list[dict]
    model: StaticCurvatureModel
    kappa_world: float
    n_frames_total: int
    seconds: float

    def to_dict(self) -> dict:
        return {
            "runs": self.runs,
            "model1": self.model.to_dict(),
            "kappa_world_referenced": self.kappa_world,
            "paper": {"kappa": PAPER_KAPPA, "rmse_rad": PAPER_RMSE_RAD},
            "frames": self.n_frames_total,
            "extraction_frames_per_s": self.n_frames_total / self.seconds,
        }


def model1_on_runs(
    runs: list[MocapRun | Path] | Path, *, n_initial: int = THETA0_FRAMES,
    random_state: int = 0
) -> RealDataReport:
    """Initial curvatures per run and κ fitted on quasi-static frames of all runs.

    Parameters
    ----------
    runs : list of MocapRun or paths, or a directory of recordings
    n_initial : int
        Valid frames at the start of a run from which θ^s(0) and its spread come.
    random_state : int
        Seeds the run-bootstrap interval of κ.
    """
    import time

    if isinstance(runs, Path):
        runs = list_mocap_runs(runs)
    per_run: list[dict] = []
    samples: list[StaticSamples] = []
    n_frames, seconds = 0, 0.0
    for item in runs:
        run = item if isinstance(item, MocapRun) else read_mocap_run(item)
        t0 = time.perf_counter()
        series = mocap_curvature_series(run)
        seconds += time.perf_counter() - t0
        n_frames += run.n_frames
        theta0, spread = series.initial(n_initial)
        qs = quasi_static_mask(run)
        s = quasi_static_samples(series.t, np.where(series.ok, series.theta, np.nan),
                                 series.tilt, qs, theta0, group=run.name)
        samples.append(s)
        per_run.append({
            "run": run.name,
            "mass_kg": run.mass_kg,
            "theta0_rad": [None if np.isnan(x) else round(float(x), 4) for x in theta0],
            "theta0_spread_rad": [None if np.isnan(x) else round(float(x), 4) for x in spread],
            "valid_fraction": np.round(series.ok.mean(axis=0), 3).tolist(),
            "quasi_static_frames": int(qs.sum()),
            "max_quasi_static_tilt_rad": float(np.abs(series.tilt[qs]).max()) if qs.any() else 0.0,
            "model1_samples": len(s),
        })
    pooled = StaticSamples.concat(samples)
    if not len(pooled):
        raise ValidationError(
            f"no quasi-static frame of the {len(per_run)} runs has an estimable edge "
            "curvature (TCP acceleration < 0.3 m/s^2 and angular speed < 0.6 rad/s for "
            "0.25 s), so Model 1 has no sample to fit", field="runs")
    th0, tilt, theta = pooled.theta0, pooled.tilt, pooled.theta
    model = StaticCurvatureModel(random_state=random_state).fit(
        th0, tilt, theta, groups=pooled.groups
    )
    # The same samples with θ measured against the world horizontal instead of the
    # suction face: θ_world = θ_tool + Δα, so κ_world = κ + 1 exactly for this fit.
    world = StaticCurvatureModel(n_bootstrap=1).fit(th0, tilt, theta + tilt)
    return RealDataReport(per_run, model, world.kappa_, n_frames, seconds)
