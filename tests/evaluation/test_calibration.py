"""Calibration of the testbed's curvature model on real recordings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fosplan.core import PackageSpec
from fosplan.data.mocap import find_mocap_dir
from fosplan.errors import ValidationError
from fosplan.evaluation.calibration import (
    DEFAULT_TEST_RUNS,
    DEFAULT_TRAIN_RUNS,
    FIXED_PIVOT_LENGTH_M,
    FIXED_STATIC_GAIN,
    _Prepared,
    _run_table,
    calibrate_on_runs,
    prepare_run,
)
from fosplan.testbed import (
    GRAVITY_M_S2,
    MocapReplayData,
    MocapSwingData,
    PackagePrior,
    ReplayParameters,
    ToolDrive,
    calibrated_defaults,
    package_kind,
    replay_curvature,
    table_one,
)
from fosplan.testbed.calibration import replay_batch

MOCAP = find_mocap_dir(Path(__file__)) or Path(__file__).parent / "no-recordings"
needs_data = pytest.mark.skipif(not (MOCAP / "HHMHM.npz").exists(),
                                reason="real MoCap recordings not available")


def synthetic_run(name: str, roll_rad: float, acc_m_s2: float, truth: ReplayParameters,
                  rng: np.random.Generator, noise_rad: float = 0.005) -> _Prepared:
    """A recording-like run (roll about tool x, lateral shake) with known curvature."""
    rate = 240.0
    t = np.arange(int(3.0 * rate) + 1) / rate
    s = np.clip(t - 0.4, 0, 1.5) / 1.5
    roll = roll_rad * (10 * s**3 - 15 * s**4 + 6 * s**5)
    roll_d = np.gradient(roll, t)
    R = Rotation.from_euler("x", roll[:, None]).as_matrix() @ np.diag([1.0, -1.0, -1.0])
    acc = np.zeros((t.size, 3))
    acc[:, 0] = acc_m_s2 * np.sin(2 * np.pi * 1.1 * t) * (t < 1.8)
    w = np.column_stack([roll_d, np.zeros_like(t), np.zeros_like(t)])
    e = np.column_stack([np.gradient(roll_d, t), np.zeros_like(t), np.zeros_like(t)])
    drive = ToolDrive.from_rotations(rate, R[None], acc[None], w[None], e[None],
                                     np.array([0.0, 0.0, -GRAVITY_M_S2]))
    swing = MocapSwingData(name, rate, t, drive, np.zeros((t.size, 3)),
                           np.array([0.0, 0.0, 0.1]), 0.45)
    data = MocapReplayData(swing, np.array([0.254, 0.3048, 0.254, 0.3048]))
    theta = replay_curvature(data, truth)
    theta0 = np.array([0.2, 0.1, 0.0, 0.15])
    meas = theta0 + theta - theta[:1] + noise_rad * rng.standard_normal(theta.shape)
    mask = np.ones(meas.shape, dtype=bool)
    mask[rng.random(meas.shape) < 0.1] = False        # dropped frames, as with occlusions
    meas[~mask] = np.nan
    return _Prepared(name, "high", 0.45, data, meas, theta0, mask)


def test_synthetic_fit_recovers_known_parameters() -> None:
    rng = np.random.default_rng(7)
    truth = ReplayParameters.from_vector(
        np.array([FIXED_STATIC_GAIN, 0.6, 1.5, 0.01, -0.4]), FIXED_PIVOT_LENGTH_M)
    runs = [synthetic_run("A", 0.9, 2.0, truth, rng), synthetic_run("B", 0.6, 3.0, truth, rng)]
    rep = calibrate_on_runs([], train=["A"], test=["B"], prepared=runs, max_nfev=30)
    p = rep.params
    # 5 mrad of white noise on ~700 frames: the parameters come back within a few per
    # cent; the tolerances below leave a margin of about 3x over what the fit reaches.
    assert p.natural_frequency_hz == pytest.approx(truth.natural_frequency_hz, rel=0.05)
    assert p.damping_ratio == pytest.approx(truth.damping_ratio, rel=0.15)
    assert p.swing_gain == pytest.approx(truth.swing_gain, abs=0.03)
    assert p.sag_compliance_rad_n == pytest.approx(truth.sag_compliance_rad_n, abs=0.003)
    # the test run is predicted down to the noise
    test = next(r for r in rep.runs if r.role == "test")
    assert test.rms_model_rad < 0.0065 < test.rms_baseline_rad
    lo, hi = rep.ci95["damping_ratio"]
    assert lo < p.damping_ratio < hi


def test_split_is_validated() -> None:
    with pytest.raises(ValidationError, match="both train and test"):
        calibrate_on_runs([], train=["A"], test=["A"], prepared=[])
    with pytest.raises(ValidationError, match="not among"):
        calibrate_on_runs([MOCAP / "HHHHH.npz"], train=["HHHHH"], test=["NOPE"])


def test_defaults_file_and_prior() -> None:
    d = calibrated_defaults("mailer-envelope")
    params = ReplayParameters.from_dict(d["parameters"])
    assert d["split"] == {"train": list(DEFAULT_TRAIN_RUNS), "test": list(DEFAULT_TEST_RUNS)}
    assert d["command"].startswith("fosplan calibrate --mocap-dir")
    assert {"train_model", "train_baseline", "test_model", "test_baseline"} <= set(d["rms_rad"])
    mailer = PackageSpec(name="mailer", mass_kg=0.45, envelope_m=np.array([0.254, 0.3048]),
                         content_m=np.array([0.16, 0.16, 0.02]),
                         edge_distances_m=np.full(4, 0.08))
    assert package_kind(mailer) == "mailer-envelope"
    prior = PackagePrior.for_package(mailer)
    assert prior.damping_median == pytest.approx(params.damping_ratio)
    assert PackagePrior.calibrated().damping_median == pytest.approx(params.damping_ratio)
    # the paper's 1.1-1.8 kg packages keep the oscillating default
    assert package_kind(table_one()["P8"]) is None
    assert PackagePrior.for_package(table_one()["P8"]) == PackagePrior()
    with pytest.raises(ValidationError, match="unknown package kind"):
        calibrated_defaults("crate")


@needs_data
def test_shipped_fit_on_a_test_run() -> None:
    """On a held-out run the shipped parameters beat holding θ0, by a gain that transfers.

    Everything is recomputed from the recording and the model's definition (Eq. C3,
    ``θ_j = Θ(β λ ω_j) + g arcsin(u · v_j)``); no figure is read from the defaults file.
    """
    assert "HHMHM" in DEFAULT_TEST_RUNS and "HHMHM" not in DEFAULT_TRAIN_RUNS
    params = ReplayParameters.from_dict(calibrated_defaults("mailer-envelope")["parameters"])
    p = prepare_run(MOCAP / "HHMHM.npz")
    theta = replay_curvature(p.data, params)
    pred = p.theta0 + theta - theta[:1]
    rms = float(np.sqrt(np.mean((p.theta - pred)[p.mask] ** 2)))
    b = (p.theta - p.theta0)[p.mask]                  # measured change from θ0
    base = float(np.sqrt(np.mean(b**2)))
    # The run table the defaults file is written from follows the definitions above:
    # pooled and per-edge RMS over the used samples.
    row = _run_table(p, "test", theta)
    assert row.n_samples == int(p.mask.sum()) > 1000
    assert row.rms_model_rad == pytest.approx(rms, rel=1e-12)
    assert row.rms_baseline_rad == pytest.approx(base, rel=1e-12)
    for j in range(4):
        m = p.mask[:, j]
        assert row.rms_model_edge_rad[j] == pytest.approx(
            np.sqrt(np.mean((p.theta[m, j] - pred[m, j]) ** 2)), rel=1e-12)
        assert row.rms_baseline_edge_rad[j] == pytest.approx(
            np.sqrt(np.mean((p.theta[m, j] - p.theta0[j]) ** 2)), rel=1e-12)
    # Same swing (f, ζ, L, ρ), no sag term (c = 0): with g = 0 the model predicts no
    # change, with g = 1 the change is the swing projection Δs_j = Δ arcsin(u · v_j).
    v = params.to_vector()
    rows = np.array([[*v[:3], 0.0, 0.0], [*v[:3], 0.0, 1.0]])
    flat, unit = replay_batch(p.data, rows, params.pivot_length_m)
    np.testing.assert_array_equal(flat - flat[:1], 0.0)
    ds = (unit - unit[:1])[p.mask]
    # The shipped c (~1e-11 rad/N) adds ~1e-10 rad: the shipped prediction is g Δs.
    np.testing.assert_allclose((theta - theta[:1])[p.mask], params.swing_gain * ds, atol=1e-8)
    assert rms < base
    # Least squares over g alone on this held-out run: g* = <Δθ, Δs> / <Δs, Δs>. The
    # gain fitted on the training runs has its sign (negative: the envelope flattens on
    # the side the disc moves to) and reaches most of the best possible improvement;
    # the residual is quadratic in g, so the share reached is 1 - ((g - g*) / g*)^2.
    g_star = float(b @ ds / (ds @ ds))
    best = float(np.sqrt(np.mean((b - g_star * ds) ** 2)))
    assert g_star < 0 and params.swing_gain < 0
    share = (base**2 - rms**2) / (base**2 - best**2)
    assert share == pytest.approx(1 - ((params.swing_gain - g_star) / g_star) ** 2, rel=1e-6)
    assert share > 0.9
    # ...but the physics explains little (docs/testbed.md): no swing gain removes even
    # half of the mean-square change on this run.
    assert best**2 > 0.5 * base**2


@pytest.mark.slow
@needs_data
def test_full_calibration_reproduces_shipped_file() -> None:  # about 3 minutes
    from fosplan.data.mocap import list_mocap_runs

    rep = calibrate_on_runs(list_mocap_runs(MOCAP))
    shipped = json.loads(json.dumps(calibrated_defaults("mailer-envelope")))
    for k, v in shipped["parameters"].items():
        assert rep.params.to_dict()[k] == pytest.approx(v, rel=1e-4, abs=1e-6)
    assert rep.rms_test_model_rad < rep.rms_test_baseline_rad
