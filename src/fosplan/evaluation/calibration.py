"""Calibration of the testbed's curvature model on real motion-capture recordings.

The tool motion of each real run drives the testbed's swing and curvature model
(:func:`fosplan.testbed.calibration.replay_curvature`, mass and envelope of the run);
the edge curvatures extracted from the envelope markers
(:func:`fosplan.perception.mocap.mocap_curvature_series`) are the target. Each run and
edge keeps its own static offset θ0, the median of its first valid frames, as the
method does at pickup; the model predicts the *change* from it. The swing frequency,
damping ratio, sag compliance and swing gain are fitted by least squares
(scipy ``least_squares``) on the per-frame residuals of the training runs; the test
runs are only predicted. The baseline holds each edge at θ0 (no model).

Method, split and results: ``docs/testbed.md``, "Calibration on real recordings".
"""

from __future__ import annotations

import logging
import os
import shlex
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.numerics import ForwardDifferences
from fosplan.data.mocap import read_mocap_run
from fosplan.errors import ValidationError
from fosplan.perception.grasp import N_EDGES
from fosplan.perception.mocap import mocap_curvature_series
from fosplan.testbed.calibration import (
    REPLAY_BOUNDS,
    MocapReplayData,
    ReplayParameters,
    replay_batch,
    replay_data,
)

__all__ = [
    "DEFAULT_TEST_RUNS",
    "DEFAULT_TRAIN_RUNS",
    "FIXED_PIVOT_LENGTH_M",
    "FIXED_STATIC_GAIN",
    "FREE_PARAMETERS",
    "CalibrationReport",
    "RunCalibration",
    "calibrate_on_runs",
    "prepare_run",
    "regenerate_command",
]

logger = logging.getLogger(__name__)

#: Training runs: 8 of 13, stratified over the velocity level (4th letter: H 4 of 6,
#: M 3 of 5, L 1 of 2) and spread over mass and final roll.
DEFAULT_TRAIN_RUNS: Final = ("HHHHH", "HHLHL", "HHLHM", "HHMHL", "HHHMM", "HHMMH", "HHMML",
                             "HHLLL")
#: Test runs: the other 5 (H 2, M 2, L 1), never used in the fit.
DEFAULT_TEST_RUNS: Final = ("HHLHH", "HHMHM", "HHLMH", "HHMMM", "HHHLM")

#: Pivot length L, m, held fixed: the disc-position fits of the fast runs give
#: 0.02-0.06 m (``fit_swing``); curvature alone barely constrains it.
FIXED_PIVOT_LENGTH_M: Final = 0.045
#: Static gain ρ held fixed: median of the disc-position fits of the fast runs
#: (0.57-0.68). Curvature sees only the product of ρ and the swing gain.
FIXED_STATIC_GAIN: Final = 0.62
#: Fitted coordinates of :meth:`ReplayParameters.to_vector` (ρ is index 0, fixed).
FREE_PARAMETERS: Final = ("natural_frequency_ratio", "damping_ratio", "sag_compliance_rad_n",
                          "swing_gain")
_FREE_INDEX: Final = np.array([1, 2, 3, 4])

#: Fewest valid frames, as a share of the run, for an edge to enter the fit and the table.
MIN_VALID_FRACTION: Final = 0.5


@dataclass(frozen=True, eq=False)
class _Prepared:
    name: str
    velocity: str
    mass_kg: float
    data: MocapReplayData
    theta: np.ndarray          # (N, 4) measured, rad, NaN where invalid
    theta0: np.ndarray         # (4,) rad
    mask: np.ndarray           # (N, 4) frames and edges used


def prepare_run(path: str | os.PathLike[str]) -> _Prepared:
    """Read a run, extract its curvatures and prepare its tool drive for the replay."""
    run = read_mocap_run(path)
    series = mocap_curvature_series(run)
    theta0, _ = series.initial()
    ok = series.ok & np.isfinite(series.theta)
    edge_ok = (ok.mean(axis=0) >= MIN_VALID_FRACTION) & np.isfinite(theta0)
    mask = ok & edge_ok[None, :]
    return _Prepared(run.name, str(run.levels.get("velocity", "?")), run.mass_kg,
                     replay_data(run), np.asarray(series.theta), theta0, mask)


@dataclass(frozen=True)
class RunCalibration:
    """Curvature errors of one run.

    Parameters
    ----------
    run : str
    role : {"train", "test"}
    velocity : str
        Velocity level of the run (low, medium, high).
    mass_kg : float
    edges : list of int
        Edges (1-4) with enough valid frames; the others are left out.
    n_samples : int
        Valid (frame, edge) samples.
    rms_model_rad : float
        RMS of measured minus modelled curvature over the samples, rad.
    rms_baseline_rad : float
        RMS of measured curvature minus θ0 (no model), rad.
    rms_model_edge_rad, rms_baseline_edge_rad : list of float or None
        The same per edge (None for edges left out), rad.
    """

    run: str
    role: str
    velocity: str
    mass_kg: float
    edges: list[int]
    n_samples: int
    rms_model_rad: float
    rms_baseline_rad: float
    rms_model_edge_rad: list[float | None]
    rms_baseline_edge_rad: list[float | None]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


@dataclass(frozen=True)
class CalibrationReport:
    """Result of :func:`calibrate_on_runs`.

    Parameters
    ----------
    params : ReplayParameters
        Fitted parameters (L and ρ fixed).
    ci95 : dict
        Approximate 95 % intervals of the fitted parameters (natural_frequency_hz,
        damping_ratio, sag_compliance_rad_n, swing_gain): Gauss-Newton standard errors
        inflated for the frames' autocorrelation (see ``docs/testbed.md``).
    runs : list of RunCalibration
    train, test : list of str
        The split.
    rms_train_model_rad, rms_train_baseline_rad, rms_test_model_rad, rms_test_baseline_rad
        Pooled RMS over all samples of the training / test runs, rad.
    n_evaluations : int
        Batched replays of the training runs.
    converged : bool
    message : str
    """

    params: ReplayParameters
    ci95: dict[str, tuple[float, float]]
    runs: list[RunCalibration]
    train: list[str]
    test: list[str]
    rms_train_model_rad: float
    rms_train_baseline_rad: float
    rms_test_model_rad: float
    rms_test_baseline_rad: float
    n_evaluations: int
    converged: bool
    message: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the layout of the shipped defaults file)."""
        return {
            "kind": "mailer-envelope",
            "parameters": self.params.to_dict(),
            "fixed": ["pivot_length_m", "static_gain"],
            "ci95": {k: list(v) for k, v in self.ci95.items()},
            "split": {"train": self.train, "test": self.test},
            "rms_rad": {"train_model": self.rms_train_model_rad,
                        "train_baseline": self.rms_train_baseline_rad,
                        "test_model": self.rms_test_model_rad,
                        "test_baseline": self.rms_test_baseline_rad},
            "runs": [r.to_dict() for r in self.runs],
            "n_evaluations": self.n_evaluations,
            "converged": self.converged,
            "message": self.message,
        }


def _residuals(p: _Prepared, theta_model: np.ndarray) -> np.ndarray:
    """Measured minus predicted curvature over the used samples, shape (..., n_samples)."""
    pred = p.theta0 + (theta_model - theta_model[..., :1, :])
    return (p.theta - pred)[..., p.mask]


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def _run_table(p: _Prepared, role: str, theta_model: np.ndarray) -> RunCalibration:
    pred = p.theta0 + (theta_model - theta_model[:1])
    model_e: list[float | None] = []
    base_e: list[float | None] = []
    for j in range(N_EDGES):
        m = p.mask[:, j]
        model_e.append(_rms(p.theta[m, j] - pred[m, j]) if m.any() else None)
        base_e.append(_rms(p.theta[m, j] - p.theta0[j]) if m.any() else None)
    base = (p.theta - p.theta0)[p.mask]
    return RunCalibration(p.name, role, p.velocity, p.mass_kg,
                          [j + 1 for j in range(N_EDGES) if p.mask[:, j].any()],
                          int(p.mask.sum()), _rms(_residuals(p, theta_model)), _rms(base),
                          model_e, base_e)


def _by_name(paths: Sequence[str | os.PathLike[str]]) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for q in paths:
        path = Path(q)
        out[path.name.removesuffix(".npz").removesuffix(".json")] = path
    return out


def calibrate_on_runs(run_paths: Sequence[str | os.PathLike[str]], *,
                      train: Sequence[str] = DEFAULT_TRAIN_RUNS,
                      test: Sequence[str] = DEFAULT_TEST_RUNS,
                      x0: ReplayParameters | None = None, max_nfev: int = 25,
                      prepared: Sequence[_Prepared] | None = None) -> CalibrationReport:
    """Fit the testbed's curvature model to real runs and test it on others.

    Parameters
    ----------
    run_paths : sequence of path
        Recordings (``NAME.npz``; ``list_mocap_runs`` gives them).
    train, test : sequence of str
        Run names of the split (disjoint; each must be among ``run_paths``).
    x0 : ReplayParameters, optional
        Start of the fit (default f = 0.7 f_max, ζ = 1, c = 0.01 rad/N, g = 0, with the
        fixed L and ρ); its L and ρ are kept fixed.
    max_nfev : int, default 25
        Budget of residual evaluations (each replays every training run once, with
        the point and its forward-difference perturbations in one batch).
    prepared : sequence, optional
        Runs already prepared with :func:`prepare_run` (used instead of reading
        ``run_paths``; tests pass synthetic ones).

    Returns
    -------
    CalibrationReport

    Raises
    ------
    ValidationError
        If the split overlaps, is empty, or names a run that is not given.
    """
    from scipy.optimize import least_squares

    train, test = list(train), list(test)
    if not train:
        raise ValidationError("train names no run; the fit needs at least one")
    overlap = sorted(set(train) & set(test))
    if overlap:
        raise ValidationError(f"runs {overlap} are in both train and test")
    if prepared is None:
        paths = _by_name(run_paths)
        missing = sorted(set(train + test) - set(paths))
        if missing:
            raise ValidationError(f"runs {missing} of the split are not among the "
                                  f"{len(paths)} given ({sorted(paths)})")
        runs = {n: prepare_run(paths[n]) for n in train + test}
    else:
        runs = {p.name: p for p in prepared}
        missing = sorted(set(train + test) - set(runs))
        if missing:
            raise ValidationError(f"runs {missing} of the split are not prepared")
    start = x0 if x0 is not None else ReplayParameters.from_vector(
        np.array([FIXED_STATIC_GAIN, 0.7, 1.0, 0.01, 0.0]), FIXED_PIVOT_LENGTH_M)
    if not isinstance(start, ReplayParameters):
        raise ValidationError(f"x0 must be ReplayParameters, got {type(start).__name__}")
    L = start.pivot_length_m
    full0 = start.to_vector()
    lo, hi = (b[_FREE_INDEX] for b in REPLAY_BOUNDS)
    weights = {n: 1.0 / np.sqrt(max(int(runs[n].mask.sum()), 1)) for n in train}

    def full(x: np.ndarray) -> np.ndarray:
        v = full0.copy()
        v[_FREE_INDEX] = x
        return v

    def batch(X: np.ndarray) -> np.ndarray:
        # One batched replay per run of a point and its forward-difference steps.
        full_x = np.vstack([full(x) for x in X])
        return np.concatenate([weights[n] * _residuals(runs[n], replay_batch(
            runs[n].data, full_x, L)) for n in train], axis=1)

    fd = ForwardDifferences(batch, hi, min_step=1e-4)
    sol = least_squares(fd.residuals, np.clip(full0[_FREE_INDEX], lo, hi),
                        jac=fd.jacobian, bounds=(lo, hi), max_nfev=int(max_nfev),
                        x_scale=np.array([0.1, 0.3, 0.005, 0.2]))
    best = ReplayParameters.from_vector(full(sol.x), L)
    ci = _confidence(sol, best, [runs[n] for n in train])
    table: list[RunCalibration] = []
    pooled: dict[str, list[np.ndarray]] = {"train": [], "test": [], "btrain": [], "btest": []}
    for role, names in (("train", train), ("test", test)):
        for n in names:
            p = runs[n]
            th = replay_batch(p.data, best.to_vector()[None], L)[0]
            table.append(_run_table(p, role, th))
            pooled[role].append(_residuals(p, th))
            pooled["b" + role].append((p.theta - p.theta0)[p.mask])
            logger.info("%s (%s): rms %.4f rad, baseline %.4f rad", n, role,
                        table[-1].rms_model_rad, table[-1].rms_baseline_rad)
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in pooled.items()}
    return CalibrationReport(best, ci, table, train, test, _rms(cat["train"]),
                             _rms(cat["btrain"]), _rms(cat["test"]), _rms(cat["btest"]),
                             fd.n_evaluations, bool(sol.status > 0), str(sol.message))


def _confidence(sol: Any, best: ReplayParameters, runs: Sequence[_Prepared]
                ) -> dict[str, tuple[float, float]]:
    """Approximate 95 % intervals from the Gauss-Newton covariance.

    Frames 1/240 s apart are far from independent: the covariance is inflated by
    ``(1 + φ) / (1 - φ)``, φ the lag-1 autocorrelation of the residuals, the variance
    factor of an AR(1) series. The frequency interval maps that of f / f_max.
    """
    J, r = sol.jac, sol.fun
    n, k = J.shape
    s2 = float(r @ r) / max(n - k, 1)
    phi = float(np.clip(np.corrcoef(r[:-1], r[1:])[0, 1], 0.0, 0.999)) if n > 2 else 0.0
    try:
        cov = np.linalg.pinv(J.T @ J) * s2 * (1.0 + phi) / (1.0 - phi)
    except np.linalg.LinAlgError:  # pragma: no cover - pinv always converges in practice
        cov = np.full((k, k), np.nan)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    x = sol.x
    f_max = best.point_mass_frequency_hz
    names = ("natural_frequency_hz", "damping_ratio", "sag_compliance_rad_n", "swing_gain")
    scale = (f_max, 1.0, 1.0, 1.0)
    return {nm: (float((x[i] - 1.96 * se[i]) * scale[i]), float((x[i] + 1.96 * se[i]) * scale[i]))
            for i, nm in enumerate(names)}


def regenerate_command(mocap_dir: str | os.PathLike[str], out: str | os.PathLike[str]) -> str:
    """The shell command that regenerates the shipped defaults file."""
    return (f"fosplan calibrate --mocap-dir {shlex.quote(str(mocap_dir))} "
            f"--out {shlex.quote(str(out))}")
