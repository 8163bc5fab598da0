"""The camera's value types and depth files: exact geometry and errors that name the value."""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from fosplan.data.camera import (
    MAX_DEPTH_IMAGE_PIXELS,
    MAX_FRAME_OFFSET_M,
    QUATERNION_NORM_TOL,
    ROTATION_TOL,
    CameraExtrinsics,
    CameraIntrinsics,
    read_depth_image,
    write_depth_image,
)
from fosplan.errors import FileFormatError, FosplanError, ShapeError, ValidationError


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


R = rot_z(0.5) @ rot_x(0.15)
T = np.array([0.04, -0.03, -0.45])
INTR = CameraIntrinsics(fx=200.0, fy=210.0, cx=15.5, cy=11.0, width=32, height=24,
                        depth_scale=0.001)


# ---------------------------------------------------------------- extrinsics


def test_matrix_and_pose_forms_agree_and_round_trip() -> None:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = R, T
    a = CameraExtrinsics.from_matrix(m)
    # quaternion of a rotation by angle phi about unit axis n: (n sin(phi/2), cos(phi/2));
    # about z by 0.5 rad: (0, 0, sin 0.25, cos 0.25)
    qz = CameraExtrinsics.from_pose(T, [0.0, 0.0, np.sin(0.25), np.cos(0.25)])
    np.testing.assert_allclose(qz.rotation, rot_z(0.5), atol=1e-15)
    b = CameraExtrinsics.from_pose(T, a.as_quaternion_xyzw())
    np.testing.assert_allclose(b.as_matrix(), m, atol=1e-15)
    assert a.as_quaternion_xyzw()[3] >= 0
    for form in ("matrix", "pose"):
        c = CameraExtrinsics.from_dict(a.to_dict(form))
        np.testing.assert_allclose(c.as_matrix(), m, atol=1e-15)
    assert a.rotation.flags.writeable is False


def test_apply_inverse_and_compose_are_exact() -> None:
    x = CameraExtrinsics(R, T)
    p = np.random.default_rng(0).uniform(-0.2, 0.2, (100, 3))
    np.testing.assert_allclose(x.apply(p), p @ R.T + T, atol=1e-15)
    np.testing.assert_allclose(x.inverse().apply(x.apply(p)), p, atol=1e-15)
    np.testing.assert_allclose(x.compose(x.inverse()).as_matrix(), np.eye(4), atol=1e-15)
    assert np.isnan(x.apply([[np.nan, 0.0, 0.0]])).all()  # a no-return row stays one
    dt, da = x.difference(CameraExtrinsics(R @ rot_x(1e-3), T + np.array([0.0, 0.002, 0.0])))
    assert dt == pytest.approx(0.002) and da == pytest.approx(1e-3, rel=1e-6)
    with pytest.raises(ShapeError, match=r"points has shape \(3,\), expected \(N, 3\)"):
        x.apply([1.0, 2.0, 3.0])


def test_shepperd_branches() -> None:
    # rotations by pi about x, y, z and near-pi angles take the four pivots
    for axis in np.eye(3):
        for angle in (np.pi, np.pi - 1e-3, 2.0):
            k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                          [-axis[1], axis[0], 0]])
            rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k  # Rodrigues
            q = CameraExtrinsics(rot, np.zeros(3)).as_quaternion_xyzw()
            back = CameraExtrinsics.from_pose(np.zeros(3), q)
            np.testing.assert_allclose(back.rotation, rot, atol=1e-14)


def _matrix(rot: np.ndarray, t: object = T) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return m


@pytest.mark.parametrize(("matrix", "message"), [
    (_matrix(np.diag([1.0, 1.0, -1.0])), r"camera_to_tcp: det\(R\) = -1, a reflection"),
    (_matrix(R * 1.01), r"not orthonormal, max \|R\^T R - I\| = 0.0201 exceeds the tolerance "
                        "1e-05"),
    (_matrix(R + 1e-3 * np.eye(3)[[1, 2, 0]]), "not orthonormal"),
    (_matrix(R, [np.nan, 0.0, 0.0]), r"camera_to_tcp\[0\]\[3\] = nan is not finite"),
    (_matrix(R, [0.0, np.inf, 0.0]), r"camera_to_tcp\[1\]\[3\] = inf is not finite"),
    (_matrix(R, [0.0, 0.0, 450.0]), r"\|translation\| = 450 m is outside the valid range "
                                     r"\[0, 2\] m \(is it in millimetres"),
    (np.vstack([_matrix(R)[:3], [0.0, 0.0, 0.5, 1.0]]),
     r"bottom row \[0.0, 0.0, 0.5, 1.0\] of a homogeneous transform must be \[0, 0, 0, 1\]"),
    (np.eye(3), r"camera_to_tcp has shape \(3, 3\), expected \(4, 4\)"),
    ("eye", "must be a numeric array of shape"),
])
def test_invalid_matrices_are_refused_naming_the_value(matrix, message: str) -> None:
    with pytest.raises(ValidationError, match=message) as info:
        CameraExtrinsics.from_matrix(matrix, field="camera_to_tcp")
    assert info.value.field is not None and info.value.field.startswith("camera_to_tcp")


def test_tolerances_admit_rounding_and_not_more() -> None:
    rounded = np.round(R, 6)  # 6 decimals: |R^T R - I| about 1e-6, inside ROTATION_TOL
    assert np.abs(rounded.T @ rounded - np.eye(3)).max() < ROTATION_TOL
    np.testing.assert_allclose(CameraExtrinsics(rounded, T).rotation, R, atol=2e-6)
    q = CameraExtrinsics(R, T).as_quaternion_xyzw()
    CameraExtrinsics.from_pose(T, np.round(q, 3))  # tf2_echo precision
    with pytest.raises(ValidationError, match=r"quaternion_xyzw = .* has norm 1.1; a rotation "
                       r"quaternion has norm 1 within 0.001"):
        CameraExtrinsics.from_pose(T, q * 1.1, field="camera_to_tcp")
    with pytest.raises(ValidationError, match="has norm 0"):
        CameraExtrinsics.from_pose(T, [0.0, 0.0, 0.0, 0.0])
    assert QUATERNION_NORM_TOL > 5e-4  # three decimals of four components
    CameraExtrinsics(R, T * MAX_FRAME_OFFSET_M / np.linalg.norm(T))  # on the bound


def test_pose_dict_keys_are_checked() -> None:
    with pytest.raises(ValidationError, match=r"camera_to_tcp has keys \['quaternion', "
                       r"'translation_m'\]"):
        CameraExtrinsics.from_dict({"translation_m": [0, 0, 0], "quaternion": [0, 0, 0, 1]},
                                   field="camera_to_tcp")


# ---------------------------------------------------------------- intrinsics


def test_backprojection_inverts_the_pinhole_projection() -> None:
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.3, 0.9, (24, 32))
    depth[3, 4] = 0.0  # no return
    depth[5, 6] = np.nan
    pts = INTR.backproject(depth)
    assert pts.shape == (24 * 32 - 2, 3)
    # projecting each point again gives its pixel: u = fx x / z + cx, v = fy y / z + cy
    u = INTR.fx * pts[:, 0] / pts[:, 2] + INTR.cx
    v = INTR.fy * pts[:, 1] / pts[:, 2] + INTR.cy
    vv, uu = np.nonzero(np.isfinite(depth) & (depth > 0))
    np.testing.assert_allclose(u, uu, atol=1e-12)
    np.testing.assert_allclose(v, vv, atol=1e-12)
    np.testing.assert_array_equal(pts[:, 2], depth[vv, uu])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"fx": 0.0}, r"camera_intrinsics.fx = 0 px is outside the valid range \(0, 1e\+06\] px"),
    ({"fy": np.nan}, r"camera_intrinsics.fy = nan px is outside"),
    ({"cx": 40.0}, r"camera_intrinsics.cx = 40 px is outside the valid range \[0, 32\] px"),
    ({"width": 32.0}, "camera_intrinsics.width = 32.0 must be an integer number of pixels"),
    ({"height": 0}, "camera_intrinsics.height = 0 px must be >= 1 px"),
    ({"width": 4096, "height": 2048, "cx": 10.0},
     f"width x height = 4096 x 2048 = 8388608 pixels exceeds the {MAX_DEPTH_IMAGE_PIXELS}"),
    ({"depth_scale": 2.0}, r"depth_scale = 2 m per unit is outside the valid range \[1e-06, 1\]"),
])
def test_invalid_intrinsics_name_the_value(kwargs: dict, message: str) -> None:
    base = {**INTR.to_dict(), **kwargs}
    with pytest.raises(ValidationError, match=message):
        CameraIntrinsics(**base)


def test_bad_depths_are_refused_naming_the_pixel() -> None:
    depth = np.full((24, 32), 0.5)
    depth[2, 7] = -0.1
    with pytest.raises(ValidationError, match=r"pixel \(u=7, v=2\) = -0.1 m is outside the "
                       r"valid range \[0, 10\] m"):
        INTR.backproject(depth)
    with pytest.raises(ShapeError, match=r"depth_m has shape \(32, 24\)"):
        INTR.backproject(depth.T)


# ---------------------------------------------------------------- depth files


@pytest.mark.parametrize(("name", "scale", "bound"), [
    ("d.png", 0.001, 0.0005),  # rounded to whole millimetres: at most half a unit off
    ("d.npy", 1.0, 0.9 * 2.0**-24),  # float32 metres: half an ulp of a depth < 0.9 m
])
def test_depth_files_round_trip_within_their_quantisation(tmp_path: Path, name: str,
                                                         scale: float, bound: float) -> None:
    intr = CameraIntrinsics(**{**INTR.to_dict(), "depth_scale": scale})
    depth = np.random.default_rng(3).uniform(0.3, 0.9, (24, 32))
    depth[0, 0] = 0.0
    sha = write_depth_image(tmp_path / name, depth, intr)
    back = read_depth_image(tmp_path / name, intr, sha256=sha)
    assert back.shape == (24, 32) and back[0, 0] == 0.0
    assert np.abs(back - depth).max() <= bound


def _png(width: int, height: int, *, depth: int = 16, colour: int = 0,
         body: bytes | None = None) -> bytes:
    def chunk(kind: bytes, payload: bytes) -> bytes:
        return (struct.pack(">I", len(payload)) + kind + payload
                + struct.pack(">I", zlib.crc32(kind + payload)))
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    data = body if body is not None else zlib.compress(b"\0" * (height * (1 + 2 * width)))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", data)
            + chunk(b"IEND", b""))


def test_a_png_written_by_another_encoder_is_read(tmp_path: Path) -> None:
    # Pillow (under matplotlib) encodes with adaptive filters (Sub, Up, Average, Paeth)
    from PIL import Image

    units = np.random.default_rng(4).integers(0, 65535, (24, 32), dtype=np.uint16)
    buf = io.BytesIO()
    Image.fromarray(units).save(buf, format="PNG", optimize=True)
    (tmp_path / "d.png").write_bytes(buf.getvalue())
    back = read_depth_image(tmp_path / "d.png", INTR)
    np.testing.assert_array_equal(back, units * 0.001)


@pytest.mark.parametrize(("data", "message"), [
    (b"GIF89a" + b"\0" * 40, "not a PNG file"),
    (_png(32, 24, depth=8), "PNG is 8-bit greyscale; a depth image must be 16-bit greyscale"),
    (_png(32, 24, colour=2), "PNG is 16-bit RGB"),
    (_png(64, 24), "depth image is 64 x 24 pixels but camera_intrinsics say 32 x 24"),
    # a 1 Gi-pixel header in 60 bytes: refused before anything is decompressed
    (_png(32768, 32768), "32768 x 32768 = 1073741824 pixels exceeds the 4194304"),
    (_png(32, 24, body=b"not deflate data"), "truncated or corrupt PNG"),
    (_png(32, 24)[:45], "truncated or corrupt PNG"),
])
def test_bad_pngs_are_refused_before_decoding(tmp_path: Path, data: bytes, message: str) -> None:
    (tmp_path / "d.png").write_bytes(data)
    with pytest.raises(FileFormatError, match=message):
        read_depth_image(tmp_path / "d.png", INTR)


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


@pytest.mark.parametrize(("data", "message"), [
    (_npy(np.zeros((24, 32), dtype=np.int64)), "holds dtype int64"),
    (_npy(np.zeros((24, 32, 3), dtype=np.float32)), r"has shape \(24, 32, 3\); a depth image"),
    (_npy(np.zeros((2049, 2048), dtype=np.uint16)), "exceeds the 4194304 pixels"),
    (_npy(np.zeros((24, 32), dtype=np.float32))[:-8], "truncated .npy"),
    (_npy(np.array([None, 1], dtype=object)), "holds dtype object"),
    (b"\x93NUMPY\x01\x00" + b"\xff" * 20, "malformed .npy header"),
])
def test_bad_npys_are_refused(tmp_path: Path, data: bytes, message: str) -> None:
    (tmp_path / "d.npy").write_bytes(data)
    with pytest.raises(FileFormatError, match=message):
        read_depth_image(tmp_path / "d.npy", INTR)


def test_depth_files_refuse_what_they_cannot_hold(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match=r"depth 0.07 m is 70000 units of depth_scale "
                       r"1e-06 m; a 16-bit PNG stores at most 65535 units \(0.065535 m\)"):
        write_depth_image(tmp_path / "d.png", np.full((24, 32), 0.07),
                          CameraIntrinsics(**{**INTR.to_dict(), "depth_scale": 1e-6}))
    with pytest.raises(FileFormatError, match="unknown depth-image extension '.tif'"):
        write_depth_image(tmp_path / "d.tif", np.zeros((24, 32)), INTR)
    sha = write_depth_image(tmp_path / "d.png", np.full((24, 32), 0.5), INTR)
    with pytest.raises(FileFormatError, match="sha256 .* differs from the recorded"):
        read_depth_image(tmp_path / "d.png", INTR, sha256="0" * 64)
    assert len(sha) == 64
    assert issubclass(FileFormatError, FosplanError)
