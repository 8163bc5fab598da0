"""Curvature time series from MoCap recordings: synthetic ground truth and the real runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fosplan.data.mocap import MocapRun, read_mocap_run
from fosplan.perception.base import LocalCloud
from fosplan.perception.grasp import GraspFrame, StripGeometry
from fosplan.perception.mocap import (
    CurvatureSeries,
    MocapLayout,
    edge_reach,
    mocap_curvature_series,
    quasi_static_mask,
)
from fosplan.perception.surface import SurfaceFitEstimator

ANGLES = np.array([0.30, 0.12, 0.05, 0.40])  # sag per edge, rad
CUP = np.array([0.022, -0.139, -0.008])  # tool frame, m


def _synthetic_run(n: int = 60, roll_deg: float = 40.0) -> MocapRun:
    """Markers on a radial cone below the cup (tool frame), tool rolling about tool x."""
    rng = np.random.default_rng(0)
    t = np.arange(n) / 240.0
    rot = Rotation.from_euler("x", np.linspace(0, roll_deg, n)[:, None], degrees=True)
    pos = np.column_stack([0.2 + 0.1 * t, 0.4 + 0 * t, -0.4 + 0 * t])
    layout = MocapLayout()
    g = layout.grasp_rotation  # grasp axes in tool coordinates
    world, counts = [], []
    for i in range(n):
        k = 30 + i % 7
        xy = rng.uniform(-0.15, 0.15, (k, 2))
        r = np.hypot(xy[:, 0], xy[:, 1])
        quadrant = np.round(np.arctan2(xy[:, 1], xy[:, 0]) / (np.pi / 2)).astype(int) % 4
        h = -np.tan(ANGLES[quadrant]) * np.clip(r - 0.02, 0, None)
        tool = CUP + np.c_[xy, h] @ g.T
        world.append(rot[i].apply(tool) + pos[i])
        counts.append(k)
    zeros = np.zeros((n, 3))
    arrays = dict(
        t=t, tool_pos=pos, tool_quat_xyzw=rot.as_quat(),
        tool_vel=np.hstack([np.gradient(pos, t, axis=0),
                            np.tile([np.deg2rad(roll_deg) / t[-1] * (n - 1) / n, 0, 0], (n, 1))]),
        tool_acc=np.zeros((n, 6)),
        object_pos=pos, object_vel=zeros, object_acc=zeros,
        marker_xyz=np.concatenate(world),
        marker_offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        suction_cup_pos0=rot[0].apply(CUP) + pos[0],
    )
    meta = {
        "run": "HHMML", "source": "synthetic", "frame_rate_hz": 240.0, "n_frames": n,
        "duration_s": float(t[-1]), "total_mass_kg": 0.448194, "envelope_mass_kg": 0.022,
        "inner_object_mass_kg": 0.426194, "envelope_dims_m": [0.254, 0.3048],
        "inner_object": "disc", "inner_object_diameter_m": 0.16,
        "levels": {"package_size": "high", "object_size": "high", "object_mass": "medium",
                   "velocity": "medium", "final_orientation": "low"},
        "outcome": "success",
    }
    return MocapRun(name="HHMML", metadata=meta, **arrays)


def test_synthetic_run_recovers_every_edge_and_the_tilt() -> None:
    run = _synthetic_run()
    s = mocap_curvature_series(run, MocapLayout(d_f=0.30), method="huber")
    # Random sparse markers leave a sector too short now and then (DEGENERATE, NaN).
    assert s.ok.mean() > 0.9
    assert np.isnan(s.theta[~s.ok]).all()
    # Exact cone, exact transforms: the angle comes back to round-off in every valid frame.
    np.testing.assert_allclose(s.theta[s.ok], np.broadcast_to(ANGLES, s.theta.shape)[s.ok],
                               atol=1e-9)
    theta0, spread = s.initial(20)
    np.testing.assert_allclose(theta0, ANGLES, atol=1e-9)
    np.testing.assert_allclose(spread, 0, atol=1e-9)
    # Roll about tool +x by φ (world y up): edge 2 (tool -z) rises, edge 4 (tool +z) dips.
    roll = np.deg2rad(np.linspace(0, 40.0, run.n_frames))
    np.testing.assert_allclose(s.tilt[:, 1], -roll, atol=1e-9)
    np.testing.assert_allclose(s.tilt[:, 3], roll, atol=1e-9)
    np.testing.assert_allclose(s.tilt[:, [0, 2]], 0, atol=1e-9)


def test_surface_fit_on_an_exact_quadratic() -> None:
    # h = c . [1, x, y, x^2, xy, y^2]; along v_j the profile is a_j w^2 + b_j w + c0 and
    # the least-squares line over [d_c, d_f] has slope b_j + a_j (d_c + d_f) (tangent at
    # the midpoint), so θ_j = arctan(-(b_j + a_j (d_c + d_f))). The fit is exact for
    # noise-free points; with 1 mm noise it stays within 0.02 rad (tolerance: a few
    # standard errors for ~40 points over 0.15 m).
    c = np.array([0.0, -0.1, 0.05, -1.5, 0.4, -0.8])
    rng = np.random.default_rng(4)
    xy = rng.uniform(-0.15, 0.15, (40, 2))
    x, y = xy.T
    h = np.c_[np.ones_like(x), x, y, x * x, x * y, y * y] @ c
    d_c, d_f = 0.02, np.array([0.15, 0.12, 0.14, 0.13])
    dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], float)
    a = c[3] * dirs[:, 0] ** 2 + c[4] * dirs[:, 0] * dirs[:, 1] + c[5] * dirs[:, 1] ** 2
    b = dirs @ c[1:3]
    expected = np.arctan(-(b + a * (d_c + d_f)))
    grasp = GraspFrame(center=np.zeros(3))
    strips = StripGeometry(d_c=d_c, d_f=d_f)
    est = SurfaceFitEstimator(min_reach_fraction=0.0).estimate(np.c_[xy, h], grasp, strips)
    assert est.all_ok
    np.testing.assert_allclose(est.theta, expected, atol=1e-9)
    noisy = np.c_[xy, h + rng.normal(0, 0.001, h.size)]
    est = SurfaceFitEstimator(min_reach_fraction=0.0).estimate(noisy, grasp, strips)
    np.testing.assert_allclose(est.theta, expected, atol=0.02)
    assert (est.stderr < 0.02).all()
    # a sector without points is reported, not extrapolated
    est = SurfaceFitEstimator().estimate(np.c_[xy, h][xy[:, 0] < 0.01], grasp, strips)
    assert est.edges[0].status.value == "empty_strip"
    assert np.isnan(est.theta[0])


def test_quasi_static_needs_a_calm_hold() -> None:
    run = _synthetic_run(n=240)
    mask = quasi_static_mask(run, hold_s=0.25)
    # acceleration zero, roll at about 40 deg per second = 0.70 rad/s > 0.6 rad/s: not calm
    assert not mask.any()
    slow = quasi_static_mask(run, max_angular_speed=1.0, hold_s=0.25)
    # 240 Hz, calm from frame 0: frame 60 (t = 0.25 s) is the first calm for 0.25 s
    assert not slow[:60].any() and slow[60:].all()


def test_real_run_initial_curvature_is_repeatable_and_sagging(mocap_dir: Path) -> None:
    # Edge 1 faces the long overhang (about 0.17 m of envelope beyond the cup): it sags
    # (θ > 0) and is seen in nearly every frame. Twenty consecutive static frames agree
    # within a few hundredths of a radian (marker noise of about a millimetre over
    # 0.1-0.15 m of lever).
    run = read_mocap_run(mocap_dir / "HHHLM.npz")
    s = mocap_curvature_series(run)
    assert s.ok[:, 0].mean() > 0.9
    theta0, spread = s.initial(20)
    assert 0.1 < theta0[0] < 0.6
    assert spread[0] < 0.02
    # Frame to frame the surface fit moves smoothly: at 240 Hz the median change of θ1
    # between consecutive valid frames stays below 0.01 rad.
    both = s.ok[1:, 0] & s.ok[:-1, 0]
    assert np.median(np.abs(np.diff(s.theta[:, 0]))[both]) < 0.01


def _frame_by_frame(run: MocapRun, idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """θ, its standard error, counts and validity from per-frame clouds and the per-frame fit."""
    layout = MocapLayout()
    grasp = GraspFrame(center=run.suction_cup_in_tool_frame(), rotation=layout.grasp_rotation)
    strips = StripGeometry(d_c=layout.d_c, d_f=edge_reach(run, layout),
                           sector_half_angle_rad=layout.sector_half_angle_rad)
    clouds = [LocalCloud(f"clouds[{i}]", grasp.to_local(run.markers_in_tool_frame(int(i))), 0)
              for i in idx]
    res = SurfaceFitEstimator()._estimate_frames_one_by_one(clouds, strips)
    return (np.array([r.theta for r in res]), np.array([r.stderr for r in res]),
            np.array([r.n_points for r in res]), np.array([r.ok for r in res]))


def _assert_series_matches(s: CurvatureSeries, ref: tuple[np.ndarray, ...]) -> None:
    theta, stderr, n_points, ok = ref
    np.testing.assert_array_equal(s.ok, ok)
    np.testing.assert_array_equal(s.n_points, n_points)
    np.testing.assert_allclose(s.theta, theta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.stderr, stderr, rtol=0, atol=1e-12)


def test_surface_series_equals_the_frame_by_frame_path() -> None:
    # the series rotates all markers at once and fits the frames in batches: the same
    # numbers as rotating each frame's markers and fitting one frame at a time
    run = _synthetic_run(n=120)
    stacked = run.all_markers_in_tool_frame()
    off = run.marker_offsets
    for i in range(run.n_frames):
        np.testing.assert_allclose(stacked[off[i]:off[i + 1]], run.markers_in_tool_frame(i),
                                   rtol=0, atol=1e-15)
    s = mocap_curvature_series(run)
    assert s.ok.mean() > 0.5
    _assert_series_matches(s, _frame_by_frame(run, np.arange(run.n_frames)))
    picked = np.array([5, 0, 77, 76, 119])
    sub = mocap_curvature_series(run, frames=picked)
    _assert_series_matches(sub, _frame_by_frame(run, picked))
    np.testing.assert_array_equal(sub.t, run.t[picked])


def test_real_run_series_equals_the_frame_by_frame_path(mocap_dir: Path) -> None:
    run = read_mocap_run(mocap_dir / "HHHLM.npz")
    idx = np.arange(0, run.n_frames, 9)  # about 580 frames spread over the run
    s = mocap_curvature_series(run, frames=idx)
    assert s.ok.mean() > 0.8
    _assert_series_matches(s, _frame_by_frame(run, idx))


def _resampled(run: MocapRun, frames: np.ndarray, markers: list[np.ndarray],
               **metadata: object) -> MocapRun:
    """``run`` with only ``frames`` and the given markers of each (a real run's variant)."""
    keys = ("t", "tool_pos", "tool_quat_xyzw", "tool_vel", "tool_acc", "object_pos",
            "object_vel", "object_acc")
    arrays = {k: np.asarray(getattr(run, k))[frames] for k in keys}
    arrays["marker_xyz"] = np.concatenate(markers)
    arrays["marker_offsets"] = np.concatenate(
        [[0], np.cumsum([len(m) for m in markers])]).astype(np.int64)
    arrays["suction_cup_pos0"] = np.asarray(run.suction_cup_pos0)
    return MocapRun(name=run.name, metadata=dict(run.metadata) | metadata, **arrays)


def test_real_run_at_half_the_rate_or_with_an_occlusion_gap_gives_the_same_curvature(
        mocap_dir: Path) -> None:
    # A recording at 120 Hz instead of 240 Hz, or one whose markers are all hidden for
    # one second, holds the same frames otherwise: the curvature of those frames is the
    # same, and hidden frames are invalid, not fitted. The fit is per frame; only the
    # edges' reach (a quantile of the distances of all the run's markers) moves with the
    # markers left out, which moves θ by less than 1 mrad, the repeatability of θ over
    # static frames of the best-seen edge (0.7 mrad).
    run = read_mocap_run(mocap_dir / "HHHLM.npz")
    off = run.marker_offsets
    markers = [np.asarray(run.marker_xyz)[off[i]:off[i + 1]] for i in range(run.n_frames)]
    full = mocap_curvature_series(run)
    even = np.arange(0, run.n_frames, 2)
    half = mocap_curvature_series(_resampled(run, even, [markers[i] for i in even],
                                             frame_rate_hz=120.0, n_frames=int(even.size)))
    np.testing.assert_array_equal(half.ok, full.ok[even])
    np.testing.assert_allclose(half.theta[half.ok], full.theta[even][half.ok], rtol=0,
                               atol=1e-3)
    hidden = slice(1000, 1240)
    gap = [m[:0] if hidden.start <= i < hidden.stop else m for i, m in enumerate(markers)]
    occluded = mocap_curvature_series(_resampled(run, np.arange(run.n_frames), gap))
    assert not occluded.ok[hidden].any()
    rest = np.ones(run.n_frames, dtype=bool)
    rest[hidden] = False
    np.testing.assert_array_equal(occluded.ok[rest], full.ok[rest])
    ok = occluded.ok & rest[:, None]
    np.testing.assert_allclose(occluded.theta[ok], full.theta[ok], rtol=0, atol=1e-3)
    np.testing.assert_allclose(occluded.initial(20)[0], full.initial(20)[0], atol=1e-3)
