"""observation.json from a camera: camera-frame clouds, base-frame clouds and depth images.

Ground truth: the envelope top is the paraboloid ``z = K (x^2 + y^2) / 2`` of the TCP frame
(z down into the package, so the sheet sags away from the cup). It is sampled in the TCP
frame, moved into the camera frame by a known hand-eye transform, or rendered into a
depth image by intersecting each pixel's ray with it in closed form. Reading the file
must give back the TCP-frame surface, and Eq. 1 at the cup (``pickup_curvature``, what
``PackageState.from_observation`` and so ``fosplan plan --observation`` use) the same
curvatures as from the TCP-frame cloud.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import GripperSpec, PackageSpec
from fosplan.data.camera import CameraExtrinsics, CameraIntrinsics
from fosplan.data.observation import read_observation, read_observation_file, write_observation
from fosplan.data.recording import PackageObservation
from fosplan.errors import FileFormatError, ValidationError
from fosplan.models.predictor import PackageState
from fosplan.perception.pickup import pickup_curvature

SPEC = PackageSpec("P8", 1.5, [0.30, 0.25], [0.16, 0.14, 0.05], [0.09, 0.065, 0.09, 0.065])
HALF = np.array([0.15, 0.125])  # m, half the envelope
K = 2.0  # 1/m, curvature of the paraboloid (radius 0.5 m)
GRIPPER = GripperSpec.paper_cell()


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# camera 0.45 m behind the suction face, looking down TCP z, tilted 8.6 deg and yawed
CAMERA_TO_TCP = CameraExtrinsics(rot_z(0.5) @ rot_x(0.15), [0.04, -0.03, -0.45],
                                 field="camera_to_tcp")
INTR = CameraIntrinsics(fx=200.0, fy=200.0, cx=159.5, cy=119.5, width=320, height=240,
                        depth_scale=0.001)


def sag(xy: np.ndarray) -> np.ndarray:
    return 0.5 * K * (xy[:, 0] ** 2 + xy[:, 1] ** 2)


@pytest.fixture(scope="module")
def tcp_cloud() -> np.ndarray:
    xy = np.random.default_rng(0).uniform(-1.0, 1.0, (20_000, 2)) * HALF
    return np.c_[xy, sag(xy)]


@pytest.fixture(scope="module")
def tcp_theta(tcp_cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = pickup_curvature(tcp_cloud, SPEC, GRIPPER)
    assert est.all_ok
    return est.theta, est.stderr


def render(intr: CameraIntrinsics, x: CameraExtrinsics) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """Exact z-depth of the paraboloid seen through ``intr`` from ``x`` (0 off the package).

    A pixel's ray is ``p(s) = c + s d`` with ``d = R (xn, yn, 1)``; since the camera-frame
    direction has z = 1, s is the z-depth. On the surface ``c_z + s d_z = K |c + s d|_xy^2
    / 2``: ``A s^2 + B s + C = 0``, nearest root ``s = 2 C / (-B + sqrt(B^2 - 4 A C))``.

    Returns the depth image (height, width), m, the exact TCP points of the pixels that
    see the package (row-major) and the norm of their rays ``|(xn, yn, 1)|``.
    """
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    ray = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)],
                   axis=-1).reshape(-1, 3)
    d, c = ray @ x.rotation.T, x.translation_m
    a = 0.5 * K * (d[:, 0] ** 2 + d[:, 1] ** 2)
    b = K * (c[0] * d[:, 0] + c[1] * d[:, 1]) - d[:, 2]
    cc = 0.5 * K * (c[0] ** 2 + c[1] ** 2) - c[2]
    disc = b * b - 4.0 * a * cc
    s = np.where(disc >= 0, 2.0 * cc / (-b + np.sqrt(np.clip(disc, 0.0, None))), np.nan)
    pts = c + s[:, None] * d
    seen = (np.abs(pts[:, 0]) <= HALF[0]) & (np.abs(pts[:, 1]) <= HALF[1]) & (s > 0)
    depth = np.where(seen, s, 0.0).reshape(intr.height, intr.width)
    return depth, pts[seen], np.linalg.norm(ray[seen], axis=1)


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


def _put(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc))


# ---------------------------------------------------------------- camera-frame clouds


@pytest.mark.parametrize("form", ["matrix", "pose"])
def test_a_camera_cloud_reads_back_as_the_tcp_cloud(tmp_path: Path, tcp_cloud: np.ndarray,
                                                    tcp_theta, form: str) -> None:
    cam = CAMERA_TO_TCP.inverse().apply(tcp_cloud)
    assert np.abs(cam - tcp_cloud).max() > 0.4  # the frames really differ
    path = write_observation(tmp_path / "o" / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=cam,
                                                point_cloud_frame="camera"),
                             camera_to_tcp=CAMERA_TO_TCP, transform_form=form)
    doc = _doc(path)
    assert doc["version"] == 3 and doc["point_cloud_frame"] == "camera"
    assert isinstance(doc["camera_to_tcp"], list if form == "matrix" else dict)
    read = read_observation_file(path)
    obs = read.observation
    assert obs.point_cloud_frame == "tcp" and read.source_frame == "camera"
    # float64 PLY and one rotation each way: rounding of order 1e-16 m on 0.5 m
    assert np.abs(obs.point_cloud - tcp_cloud).max() < 1e-12
    est = pickup_curvature(obs.point_cloud, SPEC, GRIPPER)
    np.testing.assert_allclose(est.theta, tcp_theta[0], rtol=0, atol=1e-10)
    state = PackageState.from_observation(obs)  # the entry of fosplan plan --observation
    np.testing.assert_allclose(state.theta0, tcp_theta[0], rtol=0, atol=1e-10)


def test_the_tcp_curvature_is_the_paraboloid_s(tcp_theta) -> None:
    # Eq. 1 fits a line to the sag between the cup lip d_c and the edge d_f; the least-
    # squares slope of K w^2 / 2 over uniform w in [d_c, d_f] is K (d_c + d_f) / 2. The
    # robust fit weighs the parabola's misfit (a few mm) differently: within 2e-3 rad.
    v = SPEC.edge_directions
    d_c = np.array([GRIPPER.reach_m(vj) for vj in v])
    expected = np.arctan(K * (d_c + SPEC.edge_extent_m) / 2.0)
    np.testing.assert_allclose(tcp_theta[0], expected, atol=2e-3)


def test_the_cells_calibration_is_used_when_the_file_has_none(tmp_path: Path,
                                                              tcp_cloud: np.ndarray) -> None:
    cam = CAMERA_TO_TCP.inverse().apply(tcp_cloud[:500])
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=cam,
                                                point_cloud_frame="camera"))
    with pytest.raises(FileFormatError, match=r"point_cloud 'cloud.ply' is in the camera frame "
                       r"but no camera_to_tcp \(hand-eye calibration\) is known: record it in "
                       r"the file or pass read_observation\(path, camera_to_tcp=...\)") as info:
        read_observation(path)
    assert info.value.field == "camera_to_tcp" and "observation.json" in str(info.value)
    obs = read_observation(path, camera_to_tcp=CAMERA_TO_TCP)
    assert np.abs(obs.point_cloud - tcp_cloud[:500]).max() < 1e-12
    with pytest.raises(ValidationError, match="camera_to_tcp must be a CameraExtrinsics"):
        read_observation(path, camera_to_tcp=np.eye(4))  # type: ignore[arg-type]


def test_a_calibration_that_disagrees_with_the_files_is_refused(tmp_path: Path,
                                                                tcp_cloud: np.ndarray) -> None:
    cam = CAMERA_TO_TCP.inverse().apply(tcp_cloud[:500])
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=cam,
                                                point_cloud_frame="camera"),
                             camera_to_tcp=CAMERA_TO_TCP)
    same = CameraExtrinsics.from_matrix(CAMERA_TO_TCP.as_matrix())
    assert read_observation(path, camera_to_tcp=same).point_cloud is not None
    moved = CameraExtrinsics(CAMERA_TO_TCP.rotation, CAMERA_TO_TCP.translation_m + 0.002)
    with pytest.raises(FileFormatError, match=r"camera_to_tcp recorded in the file and the one "
                       r"passed in differ by 0.00346 m and 0 rad"):
        read_observation(path, camera_to_tcp=moved)


def test_a_tcp_cloud_ignores_the_cells_calibration(tmp_path: Path,
                                                   tcp_cloud: np.ndarray) -> None:
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=tcp_cloud[:300]))
    obs = read_observation(path, camera_to_tcp=CAMERA_TO_TCP)
    np.testing.assert_array_equal(obs.point_cloud, tcp_cloud[:300])


def test_a_base_cloud_is_brought_in_by_the_tcp_pose(tmp_path: Path,
                                                    tcp_cloud: np.ndarray) -> None:
    # TCP 0.6 m in front of the base, 0.3 m up, pointing down (180 deg about x), yawed
    tcp_to_base = CameraExtrinsics(rot_z(0.3) @ rot_x(np.pi), [0.6, 0.1, 0.3])
    base = tcp_to_base.apply(tcp_cloud[:800])
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=base,
                                                point_cloud_frame="base"),
                             tcp_to_base=tcp_to_base, transform_form="pose")
    read = read_observation_file(path)
    assert read.source_frame == "base" and read.camera_to_tcp is None
    assert np.abs(read.observation.point_cloud - tcp_cloud[:800]).max() < 1e-12
    doc = _doc(path)
    del doc["tcp_to_base"]
    _put(path, doc)
    with pytest.raises(FileFormatError, match="point_cloud_frame = 'base' needs tcp_to_base, the "
                       "TCP pose in the robot base frame when the cloud was imaged"):
        read_observation(path)
    with pytest.raises(ValidationError, match="needs tcp_to_base"):
        write_observation(tmp_path / "w" / "observation.json",
                          PackageObservation(SPEC, 1.5, point_cloud=base,
                                             point_cloud_frame="base"))


# ---------------------------------------------------------------- depth images


@pytest.mark.parametrize(("name", "scale"), [("depth.png", 0.001), ("depth.npy", 1.0)])
def test_a_depth_image_back_projects_onto_the_surface(tmp_path: Path, tcp_theta, name: str,
                                                      scale: float) -> None:
    intr = CameraIntrinsics(**{**INTR.to_dict(), "depth_scale": scale})
    depth, exact, ray_norm = render(intr, CAMERA_TO_TCP)
    assert exact.shape[0] > 10_000
    path = write_observation(tmp_path / "observation.json", PackageObservation(SPEC, 1.5),
                             camera_to_tcp=CAMERA_TO_TCP, depth_image=depth,
                             camera_intrinsics=intr, depth_name=name)
    read = read_observation_file(path)
    pts = read.observation.point_cloud
    assert read.source_frame == "camera" and read.camera_intrinsics == intr
    assert pts.shape == exact.shape
    # A stored depth is off by at most half a unit (PNG: 0.5 mm; float32 .npy: half an ulp,
    # 2^-24 z); the pixel's point moves along its ray, by that times |(xn, yn, 1)|.
    z = np.linalg.norm(exact - CAMERA_TO_TCP.translation_m, axis=1) / ray_norm  # z-depth, m
    dz = 0.5 * scale if name.endswith(".png") else 2.0**-24 * z
    err = np.linalg.norm(pts - exact, axis=1)
    assert (err <= dz * ray_norm * (1 + 1e-9) + 1e-12).all(), err.max()
    # and every point lies on the paraboloid within that distance (the surface's slope
    # is below 0.4 here, so the vertical residual is at most 1.1 times it)
    assert (np.abs(pts[:, 2] - sag(pts[:, :2])) <= 1.1 * dz * ray_norm + 1e-12).all()
    est = pickup_curvature(pts, SPEC, GRIPPER)
    assert est.all_ok
    # The image samples the parabola on its pixel grid, the TCP cloud at random points:
    # Eq. 1's line through the parabola differs by the misfit the stderr measures
    # (about 1e-3 rad; the 0.29 mm SD of the rounding adds a tenth of that): 3 stderr.
    tol = 3.0 * np.hypot(est.stderr, tcp_theta[1])
    assert (np.abs(est.theta - tcp_theta[0]) <= tol).all(), (est.theta, tcp_theta[0], tol)


def _depth_folder(tmp_path: Path, name: str = "depth.png") -> Path:
    depth, _, _ = render(INTR, CAMERA_TO_TCP)
    return write_observation(tmp_path / "pick" / "observation.json",
                             PackageObservation(SPEC, 1.5), camera_to_tcp=CAMERA_TO_TCP,
                             depth_image=depth, camera_intrinsics=INTR, depth_name=name)


def test_a_depth_image_without_calibration_needs_the_cells(tmp_path: Path) -> None:
    path = _depth_folder(tmp_path)
    doc = _doc(path)
    del doc["camera_to_tcp"]
    _put(path, doc)
    with pytest.raises(FileFormatError, match="depth_image 'depth.png' is in the camera frame "
                       "but no camera_to_tcp"):
        read_observation(path)
    assert read_observation(path, camera_to_tcp=CAMERA_TO_TCP).point_cloud.shape[0] > 10_000


@pytest.mark.parametrize("where", ["../outside/depth.png", "/tmp/depth.png", ".depth.png",
                                   "sub/../../depth.png", "depth.tif", ""])
def test_the_depth_image_must_stay_in_the_folder(tmp_path: Path, where: str) -> None:
    path = _depth_folder(tmp_path)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "depth.png").write_bytes((path.parent / "depth.png").read_bytes())
    doc = _doc(path)
    doc["depth_image"] = where
    _put(path, doc)
    with pytest.raises(FileFormatError, match="depth_image = .* must name a .png or .npy file "
                       "relative to this file"):
        read_observation(path)


def test_a_symlinked_depth_image_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    path = _depth_folder(tmp_path)
    (tmp_path / "elsewhere.png").write_bytes((path.parent / "depth.png").read_bytes())
    (path.parent / "link.png").symlink_to(tmp_path / "elsewhere.png")
    doc = _doc(path)
    doc["depth_image"] = "link.png"
    _put(path, doc)
    with pytest.raises(FileFormatError, match="depth_image 'link.png' resolves to .* outside"):
        read_observation(path)


def test_the_depth_image_is_tied_to_its_observation(tmp_path: Path) -> None:
    path = _depth_folder(tmp_path)
    depth = np.full((INTR.height, INTR.width), 0.5)
    (path.parent / "depth.png").unlink()
    from fosplan.data.camera import write_depth_image

    write_depth_image(path.parent / "depth.png", depth, INTR)
    with pytest.raises(FileFormatError, match=r"depth.png: sha256 .* differs from the recorded "
                       ".*another pickup"):
        read_observation(path)


def _edit(key: str, value: object):
    def edit(doc: dict) -> None:
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    return edit


def _intr(**kw: object):
    return lambda d: d["camera_intrinsics"].update(kw)


@pytest.mark.parametrize(("edit", "message"), [
    (_edit("camera_to_tcp", np.diag([1.0, 1.0, -1.0, 1.0]).tolist()),
     r"camera_to_tcp: det\(R\) = -1, a reflection"),
    (_edit("camera_to_tcp", (np.diag([1.0, 2.0, 1.0, 1.0])).tolist()),
     r"camera_to_tcp: R is not orthonormal, max \|R\^T R - I\| = 3"),
    (_edit("camera_to_tcp", {"translation_m": [0, 0, 450], "quaternion_xyzw": [0, 0, 0, 1]}),
     r"camera_to_tcp: \|translation\| = 450 m is outside the valid range \[0, 2\] m \(is it "
     "in millimetres"),
    (_edit("camera_to_tcp", {"translation_m": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 2]}),
     r"camera_to_tcp.quaternion_xyzw = \[0.0, 0.0, 0.0, 2.0\] has norm 2"),
    (_edit("camera_to_tcp", [[1, 0, 0, 0]] * 3), "camera_to_tcp = .*at least 4 items"),
    (_edit("camera_to_tcp", "identity"), "camera_to_tcp = 'identity'"),
    (_edit("depth_image_sha256", None), "missing key 'depth_image_sha256' .required with "
                                        "depth_image"),
    (_edit("camera_intrinsics", None), "missing key 'camera_intrinsics' .required with "
                                       "depth_image"),
    (_edit("point_cloud_frame", "tcp"), "point_cloud_frame = 'tcp' with a depth_image"),
    (_edit("point_cloud", "cloud.ply"), "point_cloud and depth_image"),
    (_edit("version", 2), r"camera_to_tcp, depth_image, depth_image_sha256, camera_intrinsics "
                          r"need version 3 \(this file has version 2\)"),
    (_intr(width=640), "depth image is 320 x 240 pixels but camera_intrinsics say 640 x 240"),
    (_intr(width=4096, height=2048), "4096 x 2048 = 8388608 pixels exceeds the 4194304"),
    (_intr(fx=-200.0), r"camera_intrinsics.fx = -200 px is outside the valid range"),
    (_intr(width=320.0), r"camera_intrinsics.width = 320.0: Input should be a valid integer"),
    (_intr(colour="red"), r"camera_intrinsics: unknown key\(s\) \['colour'\]"),
])
def test_bad_camera_keys_are_refused_naming_them(tmp_path: Path, edit, message: str) -> None:
    path = _depth_folder(tmp_path)
    doc = _doc(path)
    edit(doc)
    _put(path, doc)
    with pytest.raises(FileFormatError, match=message) as info:
        read_observation(path)
    # errors in the JSON name it, errors found in the image name the image
    assert info.value.path.name in ("observation.json", "depth.png")


def test_an_oversize_depth_png_is_refused_before_decoding(tmp_path: Path) -> None:
    import struct
    import zlib

    path = _depth_folder(tmp_path)
    ihdr = struct.pack(">IIBBBBB", 30000, 30000, 16, 0, 0, 0, 0)  # 900 Mpx in 60 bytes
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    (path.parent / "bomb.png").write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13)
                                           + b"IHDR" + ihdr + crc)
    doc = _doc(path)
    doc["depth_image"], doc["camera_intrinsics"]["width"] = "bomb.png", 30000
    doc["depth_image_sha256"] = __import__("hashlib").sha256(
        (path.parent / "bomb.png").read_bytes()).hexdigest()
    _put(path, doc)
    with pytest.raises(FileFormatError, match=r"camera_intrinsics: width x height = 30000 x 240"
                       r" = 7200000 pixels exceeds the 4194304"):
        read_observation(path)
    doc["camera_intrinsics"].update(width=320, height=240)
    _put(path, doc)
    with pytest.raises(FileFormatError, match="30000 x 30000 = 900000000 pixels exceeds"):
        read_observation(path)


def test_an_image_without_valid_pixels_is_refused(tmp_path: Path) -> None:
    path = write_observation(tmp_path / "observation.json", PackageObservation(SPEC, 1.5),
                             camera_to_tcp=CAMERA_TO_TCP, depth_image=np.zeros((240, 320)),
                             camera_intrinsics=INTR)
    with pytest.raises(FileFormatError, match="depth image has no valid pixel"):
        read_observation(path)


# ---------------------------------------------------------------- the frame keys


def test_a_transform_beside_a_cloud_of_another_frame_is_refused(tmp_path: Path) -> None:
    # the likely mistake: a camera cloud whose point_cloud_frame was left at "tcp"
    obs = PackageObservation(SPEC, 1.5, point_cloud=np.ones((4, 3)))
    with pytest.raises(ValidationError, match="camera_to_tcp is given but point_cloud_frame = "
                       "'tcp'"):
        write_observation(tmp_path / "observation.json", obs, camera_to_tcp=CAMERA_TO_TCP)
    path = write_observation(tmp_path / "observation.json", obs)
    pristine = path.read_text()
    for key, message in (("camera_to_tcp", "camera_to_tcp is given but point_cloud_frame = "
                          "'tcp': it maps camera-frame points"),
                         ("tcp_to_base", "tcp_to_base is given but point_cloud_frame = 'tcp'")):
        doc = json.loads(pristine)
        doc[key] = np.eye(4).tolist()
        _put(path, doc)
        with pytest.raises(FileFormatError, match=message):
            read_observation(path)


def test_writer_refuses_what_the_reader_would(tmp_path: Path) -> None:
    p = tmp_path / "observation.json"
    depth = np.full((240, 320), 0.5)
    with pytest.raises(ValidationError, match="depth_image and a point cloud"):
        write_observation(p, PackageObservation(SPEC, 1.5, point_cloud=np.ones((4, 3))),
                          depth_image=depth, camera_intrinsics=INTR)
    with pytest.raises(ValidationError, match="depth_image needs camera_intrinsics"):
        write_observation(p, PackageObservation(SPEC, 1.5), depth_image=depth)
    with pytest.raises(ValidationError, match="camera_intrinsics without depth_image"):
        write_observation(p, PackageObservation(SPEC, 1.5), camera_intrinsics=INTR)
    assert not p.exists()


# ---------------------------------------------------------------- older versions


@pytest.mark.parametrize("version", [1, 2])
def test_older_versions_still_read(tmp_path: Path, tcp_cloud: np.ndarray, version: int) -> None:
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=tcp_cloud[:100]),
                             pickup_id="ab" * 16)
    doc = _doc(path)
    doc["version"] = version
    if version == 1:
        del doc["point_cloud_sha256"], doc["pickup_id"]
    _put(path, doc)
    read = read_observation_file(path)
    assert read.version == version and read.source_frame == "tcp"
    np.testing.assert_array_equal(read.observation.point_cloud, tcp_cloud[:100])


def test_a_version_2_camera_cloud_reads_with_the_cells_calibration(
        tmp_path: Path, tcp_cloud: np.ndarray) -> None:
    cam = CAMERA_TO_TCP.inverse().apply(tcp_cloud[:100])
    path = write_observation(tmp_path / "observation.json",
                             PackageObservation(SPEC, 1.5, point_cloud=cam,
                                                point_cloud_frame="camera"))
    doc = _doc(path)
    doc["version"] = 2
    _put(path, doc)
    with pytest.raises(FileFormatError, match="no camera_to_tcp"):
        read_observation(path)
    obs = read_observation(path, camera_to_tcp=CAMERA_TO_TCP)
    assert np.abs(obs.point_cloud - tcp_cloud[:100]).max() < 1e-12
