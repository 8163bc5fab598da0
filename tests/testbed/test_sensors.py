"""Sensors: the depth cloud supports Eq. 1, noise levels are as documented."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import PackageSpec
from fosplan.perception import estimate_curvature
from fosplan.testbed import (
    DepthCamera,
    HiddenParameters,
    MassSensor,
    MotionCapture,
    PackageInstance,
    WrenchSensor,
)


def instance(spec: PackageSpec, tau: float = 0.55) -> PackageInstance:
    return PackageInstance(spec, HiddenParameters(0.035, np.full(4, tau), 0.3, 0.95))


def strip_slope(points: np.ndarray, v: np.ndarray, d_c: float, d_f: float) -> float:
    """Eq. 1 on the strip along v: a trimmed least-squares line, θ = arctan(-dh/dw)."""
    w = points[:, :2] @ v[:2]
    across = points[:, :2] @ np.array([-v[1], v[0]])
    h = -points[:, 2]                      # TCP z points down into the package
    sel = (w >= d_c) & (w <= d_f) & (np.abs(across) <= 0.015)
    w, h = w[sel], h[sel]
    keep = np.ones(w.size, dtype=bool)
    for _ in range(5):
        k, b = np.polyfit(w[keep], h[keep], 1)
        res = h - (k * w + b)
        mad = 1.4826 * np.median(np.abs(res[keep] - np.median(res[keep])))
        keep = np.abs(res) < 3 * mad
    return float(np.arctan(-k))


def test_cloud_is_partial_noisy_and_in_the_tcp_frame(specs: dict[str, PackageSpec]) -> None:
    inst = instance(specs["P8"])
    cam = DepthCamera()
    pts = cam.capture(inst, np.random.default_rng(0))
    assert pts.ndim == 2 and pts.shape[1] == 3 and pts.shape[0] > 3000
    # the gripper plate hides the cups
    inside = (np.abs(pts[:, 0]) < 0.05) & (np.abs(pts[:, 1]) < 0.03)
    assert not inside.any()
    # flying pixels: ~5 % lie more than 5 mm off the (noise-free) surface
    clean = DepthCamera(depth_sd_m=0, lateral_sd_m=0, outlier_fraction=0, n_holes=0,
                        wrinkle_amplitude_m=0).capture(inst, np.random.default_rng(0))
    assert clean.shape[0] > pts.shape[0]          # holes removed pixels
    # the noise-free surface drops from 0 at the lips by at most the overhangs' drops
    z_max = (inst.overhang_m * np.sin(inst.sag0_rad)).max() * 2
    assert clean[:, 2].min() >= -1e-12 and clean[:, 2].max() <= z_max + 1e-12
    # flying pixels: a few percent of the noisy cloud lies far (> 5 mm) from its neighbours
    assert pts[:, 2].min() < -0.004 and pts[:, 2].max() > clean[:, 2].max() + 0.004


def test_eq1_on_the_cloud_recovers_the_hidden_sag(specs: dict[str, PackageSpec]) -> None:
    errors = []
    for name, tau in (("P1", 0.7), ("P8", 0.5), ("P19", 0.6)):
        inst = instance(specs[name], tau)
        pts = DepthCamera().capture(inst, np.random.default_rng(1))
        for j, v in enumerate(inst.spec.edge_directions):
            est = strip_slope(pts, v, inst.cup_reach_m[j], inst.spec.edge_extent_m[j])
            errors.append(est - inst.sag0_rad[j])
    # wrinkles (0.8 mm) and depth noise keep Eq. 1 about 0.01 rad from the truth; the
    # paper's Model 1 test RMSE was 0.0145 rad
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert 0.001 < rms < 0.03


def test_cloud_feeds_the_perception_estimator(specs: dict[str, PackageSpec]) -> None:
    inst = instance(specs["P8"])
    pts = DepthCamera().capture(inst, np.random.default_rng(2))
    # grasp frame: x along TCP x, z up = -TCP z, hence y = -TCP y: edges 1..4 of the
    # grasp frame are TCP edges 1, 4, 3, 2
    order = [0, 3, 2, 1]
    est = estimate_curvature(pts, np.zeros(3), np.diag([1.0, -1.0, -1.0]),
                             d_c=inst.cup_reach_m[order], d_f=inst.spec.edge_extent_m[order])
    assert est.all_ok
    np.testing.assert_allclose(est.theta[order], inst.sag0_rad, atol=0.05)


def test_mocap_mass_and_wrench_noise() -> None:
    rng = np.random.default_rng(0)
    th = np.full((20000, 4), 0.3)
    meas = MotionCapture().measure(th, rng)
    assert np.std(meas - meas.mean(axis=0)) == pytest.approx(0.008, rel=0.05)
    assert np.isnan(MotionCapture().measure(np.full((3, 4), np.nan), rng)).all()
    m = np.array([MassSensor().measure(1.5, rng) for _ in range(4000)])
    assert m.mean() == pytest.approx(1.5, abs=0.005)
    assert m.std() == pytest.approx(np.hypot(0.025 * 1.5, 0.010), rel=0.08)
    w = WrenchSensor().measure(np.zeros((5000, 6)), rng)
    np.testing.assert_allclose(w.std(axis=0), [1, 1, 1, 0.1, 0.1, 0.1], rtol=0.05)
