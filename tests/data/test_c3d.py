"""C3D import: round trips through files the ``c3d`` package writes, against analytic motion.

The synthetic run is a tool moving on a slow sinusoid while turning at a constant
rate about a fixed axis, carrying a sagging grid of envelope markers: its velocities
and accelerations are known in closed form, so the derived ones can be checked.
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fosplan.data.c3d import (
    AxisMarkers,
    C3DImport,
    RigidBodyMarkers,
    ToolPose,
    fill_pose_gaps,
    import_c3d,
    kabsch,
    read_c3d_points,
    write_c3d,
)
from fosplan.data.mocap import read_mocap_run
from fosplan.data.mocap.build import RunInfo, derive_tool_motion, read_run_info, write_mocap_run
from fosplan.errors import FileFormatError, ValidationError
from fosplan.perception.mocap import mocap_curvature_series

logger = logging.getLogger(__name__)

RATE = 240.0
WRITTEN = C3DImport(tool=AxisMarkers("TOOL_O", "TOOL_X", "TOOL_Y"), envelope="ENV*",
                    object_label="OBJECT", cup_label="CUP")


def _quat_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest rotation angle between two quaternion series, rad."""
    return float(np.max((Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude()))


def _write_points(path, labels, xyz, *, units="mm", rate=RATE):
    """A C3D of raw point tracks (N, P, 3) in metres, NaN = occluded, via c3d.Writer."""
    import warnings

    import c3d

    scale = {"mm": 1e3, "m": 1.0}[units]
    n, p, _ = xyz.shape
    w = c3d.Writer(point_rate=rate, point_units=f"{units:<4}")
    w.set_point_labels(labels)
    frames = []
    for i in range(n):
        pts = np.zeros((p, 5), dtype=np.float32)
        ok = np.all(np.isfinite(xyz[i]), axis=1)
        pts[ok, :3] = xyz[i][ok] * scale
        pts[~ok, 3] = -1.0
        frames.append((pts, np.zeros((0, 0), dtype=np.float32)))
    w.add_frames(frames)
    with open(path, "wb") as fh, warnings.catch_warnings():
        warnings.filterwarnings("ignore", "No analog data", UserWarning)  # none is written
        w.write(fh)


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize("units", ["mm", "m"])
def test_synthetic_round_trip_recovers_poses_markers_and_derivatives(synthetic_mocap, tmp_path,
                                                                    units):
    run = synthetic_mocap.run(rng=np.random.default_rng(0))
    f = write_c3d(run, tmp_path / "synth.c3d", units=units)
    back = import_c3d(f, synthetic_mocap.info(), WRITTEN)
    # C3D stores float32: |x| < 1 m in m or < 1000 mm in mm is resolved to ~6e-8 m
    err = {k: float(np.max(np.abs(getattr(back, k) - getattr(run, k))))
           for k in ("t", "tool_pos", "object_pos", "marker_xyz", "suction_cup_pos0")}
    logger.info("C3D round trip (%s): max errors %s", units, err)
    assert max(err.values()) < 1e-6
    assert np.array_equal(back.marker_offsets, run.marker_offsets)
    assert _quat_error(back.tool_quat_xyzw, run.tool_quat_xyzw) < 1e-5
    # derivatives away from the filter's end transients (10 frames = 42 ms) match the
    # analytic ones: the 0.5 Hz motion is far below the 25 Hz cut-off; the central
    # difference error is A w^3 dt^2 / 6 < 1e-5 m/s and the float32 noise, twice
    # differentiated and filtered, stays under a few mm/s^2
    mid = slice(10, -10)
    assert np.max(np.abs(back.tool_vel[mid] - run.tool_vel[mid])) < 1e-3
    assert np.max(np.abs(back.tool_acc[mid, :3] - run.tool_acc[mid, :3])) < 2e-2
    assert np.max(np.abs(back.tool_acc[mid, 3:])) < 5e-2


def test_imported_run_is_valid_on_disk_and_read_by_the_curvature_extraction(synthetic_mocap,
                                                                            tmp_path):
    run = synthetic_mocap.run(rng=np.random.default_rng(1))
    back = import_c3d(write_c3d(run, tmp_path / "s.c3d"), synthetic_mocap.info(), WRITTEN)
    npz = write_mocap_run(back, tmp_path / "runs")
    again = read_mocap_run(npz)
    assert again.n_frames == run.n_frames
    meta = json.loads((tmp_path / "runs" / "SYNTH.json").read_text())
    assert meta["import"]["format"] == "c3d"
    assert meta["total_mass_kg"] == pytest.approx(0.022 + 0.426194)
    a, b = mocap_curvature_series(run), mocap_curvature_series(again)
    assert np.array_equal(a.ok, b.ok) and a.ok.any()
    assert np.nanmax(np.abs(a.theta[a.ok] - b.theta[b.ok])) < 1e-5  # rad


def test_refuses_to_overwrite_a_run(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=48, rng=np.random.default_rng(2))
    write_mocap_run(run, tmp_path)
    with pytest.raises(FileFormatError, match="exists"):
        write_mocap_run(run, tmp_path)
    write_mocap_run(run, tmp_path, overwrite=True)
    with pytest.raises(FileFormatError, match="exists"):
        write_c3d(run, tmp_path / "SYNTH.npz")


def test_real_run_round_trip(tmp_path, mocap_dir):
    orig = read_mocap_run(mocap_dir / "HHHHH.npz")
    back = import_c3d(write_c3d(orig, tmp_path / "HHHHH.c3d"),
                      RunInfo.from_mapping(dict(orig.metadata)), WRITTEN)
    err = {k: float(np.max(np.abs(getattr(back, k) - getattr(orig, k))))
           for k in ("tool_pos", "object_pos", "marker_xyz", "suction_cup_pos0")}
    logger.info("real run C3D round trip: max errors %s m", err)
    assert max(err.values()) < 1e-6
    # t of the published runs is rounded to the microsecond; C3D frames are i / rate
    assert np.max(np.abs(back.t - orig.t)) < 1e-6
    assert np.array_equal(back.marker_offsets, orig.marker_offsets)
    # the published linear velocity is the raw central difference, the acceleration
    # close to ours: the RMS difference is a few percent of the signal's RMS (0.73)
    rms = float(np.sqrt(np.mean((back.tool_acc[:, :3] - orig.tool_acc[:, :3]) ** 2)))
    assert rms < 0.05 * float(np.sqrt(np.mean(orig.tool_acc[:, :3] ** 2)))
    a, b = mocap_curvature_series(orig), mocap_curvature_series(back)
    assert np.array_equal(a.ok, b.ok)
    assert np.nanmax(np.abs(a.theta[a.ok] - b.theta[b.ok])) < 1e-4


# ------------------------------------------------------------------ tool pose


def test_rigid_body_fit_with_a_layout_equals_the_axis_markers(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=120, rng=np.random.default_rng(3))
    f = write_c3d(run, tmp_path / "s.c3d")
    layout = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    rigid = C3DImport(tool=RigidBodyMarkers(("TOOL_O", "TOOL_X", "TOOL_Y"), layout_m=layout),
                      envelope="ENV*", cup_label="CUP")
    back = import_c3d(f, synthetic_mocap.info(), rigid)
    assert np.max(np.abs(back.tool_pos - run.tool_pos)) < 1e-6
    assert _quat_error(back.tool_quat_xyzw, run.tool_quat_xyzw) < 1e-5


def test_rigid_body_without_layout_is_world_aligned_at_the_first_frame(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=120, rng=np.random.default_rng(4))
    f = write_c3d(run, tmp_path / "s.c3d")
    opts = C3DImport(tool=RigidBodyMarkers(("TOOL_O", "TOOL_X", "TOOL_Y", "CUP"),
                                           origin="TOOL_O"), envelope="ENV*")
    back = import_c3d(f, synthetic_mocap.info(), opts)
    assert np.max(np.abs(back.tool_pos - run.tool_pos)) < 1e-6
    # R_fit(i) = R(i) R(0)^-1: the tool frame is the world frame at frame 0
    want = run.tool_rotation() * run.tool_rotation()[0].inv()
    assert _quat_error(back.tool_quat_xyzw, want.as_quat()) < 1e-5
    # no object marker: the cup's path stands in, and the provenance says so
    assert "cup" in back.metadata["import"]["object"]


def test_kabsch_recovers_a_known_transform():
    rng = np.random.default_rng(5)
    layout = rng.normal(size=(5, 3))
    rot = Rotation.from_rotvec([0.3, -1.2, 2.0])
    p = np.array([1.0, -2.0, 0.5])
    r, q, rms = kabsch(layout, rot.apply(layout) + p)
    assert np.allclose(r, rot.as_matrix(), atol=1e-12) and np.allclose(q, p, atol=1e-12)
    assert rms < 1e-12


def test_occluded_tool_frames_are_bridged_and_long_gaps_refused(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=240, rng=np.random.default_rng(6))
    rot = run.tool_rotation()
    tracks = np.stack([run.tool_pos, run.tool_pos + rot.apply([0.1, 0, 0]),
                       run.tool_pos + rot.apply([0, 0.1, 0])], axis=1)
    env = np.stack([run.tool_pos + rot.apply([0.05 * k, -0.14, 0.0]) for k in range(4)], axis=1)
    xyz = np.concatenate([tracks, env], axis=1)
    xyz[100:110, 1] = np.nan  # 10 frames (42 ms) without the x-axis marker
    xyz[50, 4] = np.nan  # one envelope marker occluded once
    labels = ["TOOL_O", "TOOL_X", "TOOL_Y", "", "*1", "*2", "*3"]
    _write_points(tmp_path / "g.c3d", labels, xyz, units="m")
    opts = C3DImport(tool=AxisMarkers("TOOL_O", "TOOL_X", "TOOL_Y"), cup_offset_m=(0, 0, 0))
    back = import_c3d(tmp_path / "g.c3d", synthetic_mocap.info(), opts)
    assert back.metadata["import"]["tool_frames_filled"] == 10
    # slerp between poses 11 frames apart at 0.4 rad/s is exact for a constant rate
    assert _quat_error(back.tool_quat_xyzw, run.tool_quat_xyzw) < 1e-5
    counts = back.marker_counts
    assert counts[50] == 3 and np.all(np.delete(counts, 50) == 4)  # unlabelled included
    with pytest.raises(ValidationError, match=r"gap of .* exceeds"):
        import_c3d(tmp_path / "g.c3d", synthetic_mocap.info(),
                   C3DImport(tool=opts.tool, max_gap_s=0.02))


def test_fill_pose_gaps_refuses_a_missing_first_frame():
    t = np.arange(5) / RATE
    ok = np.array([False, True, True, True, True])
    pose = ToolPose(np.zeros((5, 3)), np.tile([0, 0, 0, 1.0], (5, 1)), ok, np.zeros(5))
    with pytest.raises(ValidationError, match="frame 0 .* trim it"):
        fill_pose_gaps(t, pose)


def test_derived_angular_velocity_of_a_constant_rate_is_exact():
    t = np.arange(200) / 100.0
    w = np.array([0.3, -0.2, 0.5])
    rot = Rotation.from_rotvec(t[:, None] * w)
    vel, acc = derive_tool_motion(t, np.zeros((200, 3)), rot.as_quat(), cutoff_hz=None)
    assert np.allclose(vel[:, 3:], w, atol=1e-12) and np.allclose(acc[:, 3:], 0.0, atol=1e-9)


# ------------------------------------------------------------------ errors


def test_missing_label_lists_the_labels(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=24, rng=np.random.default_rng(7))
    f = write_c3d(run, tmp_path / "s.c3d")
    opts = C3DImport(tool=AxisMarkers("TCP", "TOOL_X", "TOOL_Y"))
    with pytest.raises(FileFormatError, match=r"no point labelled 'TCP'; the labels are .*'CUP'"):
        import_c3d(f, synthetic_mocap.info(), opts)


def test_unknown_units_and_garbage_are_file_errors(tmp_path):
    xyz = np.zeros((3, 1, 3))
    _write_points(tmp_path / "a.c3d", ["A"], xyz, units="m")
    data = (tmp_path / "a.c3d").read_bytes().replace(b"m   ", b"in  ", 1)
    (tmp_path / "b.c3d").write_bytes(data)
    with pytest.raises(FileFormatError, match="POINT:UNITS = 'in'; accepted: mm, cm, m"):
        read_c3d_points(tmp_path / "b.c3d")
    (tmp_path / "c.c3d").write_bytes(b"\x00" * 700)
    with pytest.raises(FileFormatError, match="c.c3d"):
        read_c3d_points(tmp_path / "c.c3d")


def test_run_info_from_json_names_what_is_missing(synthetic_mocap, tmp_path):
    f = tmp_path / "info.json"
    f.write_text(json.dumps({"envelope_mass_kg": 0.02}))
    with pytest.raises(FileFormatError, match="lacks name, inner_object_mass_kg"):
        read_run_info(f)
    good = {k: v for k, v in synthetic_mocap.info().metadata(np.arange(3.0), 1.0, "x").items()}
    f.write_text(json.dumps(good))
    info = read_run_info(f, name="OTHER")
    assert info.name == "OTHER" and info.levels["velocity"] == "high"
    with pytest.raises(ValidationError, match="run name"):
        RunInfo.from_mapping(good, name="../evil")
