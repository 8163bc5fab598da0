"""``observation.json``: what a cell knows of a package after pickup, as a file.

A real cell writes it after imaging and weighing a picked package; ``fosplan pickup``
writes it for the virtual cell. ``fosplan plan --observation`` reads it.

Format (JSON object, :class:`~fosplan.data.schemas.ObservationDocument`, schema in
``docs/schemas/observation.schema.json``; unknown keys are rejected)::

    {
      "format": "fosplan-observation", "version": 3,
      "package": {PackageSpec.to_dict(): name, mass_kg, envelope_m, content_m,
                  edge_distances_m, grasp_point_m},
      "mass_estimate_kg": 1.43,
      "point_cloud": "cloud.ply",        # PLY or PCD, relative to this file; optional
      "point_cloud_sha256": "9f2c...",   # sha256 of that file (version 2)
      "point_cloud_frame": "tcp",        # frame of the cloud: tcp, camera or base
      "pickup_id": "5be1...",            # shared by the files of a pickup folder; optional
      "camera_to_tcp": [[...], ...],     # hand-eye calibration, 4 x 4 or
                                         # {"translation_m", "quaternion_xyzw"} (version 3)
      "tcp_to_base": {...},              # TCP pose at imaging, for a "base" cloud (version 3)
      "depth_image": "depth.png",        # instead of point_cloud: 16-bit PNG or .npy (version 3)
      "depth_image_sha256": "41d0...",   # sha256 of that file (version 3)
      "camera_intrinsics": {"fx", "fy", "cx", "cy", "width", "height", "depth_scale"}
    }

Versions 1 (without ``point_cloud_sha256`` and ``pickup_id``) and 2 (without the camera
keys) are still read. The cloud and the depth image are named relative to this file
without ``..`` and must resolve inside its folder; their sha256 ties them to this file,
so that a file of another pickup is refused.

Whatever the file holds, the observation read carries its cloud in the TCP frame: a
camera-frame cloud is mapped by ``camera_to_tcp``, a depth image is back-projected through
``camera_intrinsics`` (:class:`~fosplan.data.camera.CameraIntrinsics`) and then mapped
the same way, a base-frame cloud is mapped by the inverse of ``tcp_to_base``. A cell
whose files do not record the hand-eye calibration passes it to :func:`read_observation`
(``camera_to_tcp=``); when the file records one too, the two must agree.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from fosplan.core import PackageSpec
from fosplan.core.io import (
    MAX_JSON_BYTES,
    atomic_write,
    file_error,
    parse_json,
    read_bounded_bytes,
)
from fosplan.data.camera import (
    DEPTH_IMAGE_PATH_PATTERN,
    DEPTH_IMAGE_SUFFIXES,
    CameraExtrinsics,
    CameraIntrinsics,
    read_depth_image,
    write_depth_image,
)
from fosplan.data.pointcloud import (
    POINT_CLOUD_PATH_PATTERN,
    POINT_CLOUD_SUFFIXES,
    read_point_cloud,
    write_point_cloud,
)
from fosplan.data.recording import PackageObservation
from fosplan.errors import FileFormatError, FosplanError, ValidationError

__all__ = ["CALIBRATION_AGREEMENT_M", "CALIBRATION_AGREEMENT_RAD", "OBSERVATION_FORMAT",
           "OBSERVATION_VERSION", "READABLE_OBSERVATION_VERSIONS", "ObservationFile",
           "read_observation", "read_observation_file", "write_observation"]

logger = logging.getLogger(__name__)

OBSERVATION_FORMAT: Final = "fosplan-observation"
#: Version written: 2 added ``point_cloud_sha256`` and ``pickup_id``; 3 the camera keys
#: (``camera_to_tcp``, ``tcp_to_base``, ``depth_image``, ``depth_image_sha256``,
#: ``camera_intrinsics``).
OBSERVATION_VERSION: Final = 3
#: Versions read.
READABLE_OBSERVATION_VERSIONS: Final = (1, 2, 3)
#: How far a ``camera_to_tcp`` passed to :func:`read_observation` may be from the one
#: the file records: 1e-6 m and 1e-6 rad (the same calibration, written with at least
#: 7 significant digits; a recalibration moves the camera by millimetres).
CALIBRATION_AGREEMENT_M: Final = 1e-6
CALIBRATION_AGREEMENT_RAD: Final = 1e-6
_CAMERA_KEYS: Final = ("camera_to_tcp", "tcp_to_base", "depth_image", "depth_image_sha256",
                       "camera_intrinsics")


@dataclass(frozen=True)
class ObservationFile:
    """An ``observation.json`` as read: the observation and what ties it to its folder.

    Attributes
    ----------
    observation : PackageObservation
        Its cloud (if any) in the TCP frame, whatever frame the file holds it in.
    path : Path
        The file.
    sha256 : str
        sha256 of the file's bytes as read and parsed.
    version : int
        Its format version.
    pickup_id : str or None
        The pickup id it records (version 2), else None.
    point_cloud_sha256 : str or None
        The sha256 of the cloud it names (checked against the cloud), else None.
    source_frame : {"tcp", "camera", "base"}
        Frame of the points in the file (a depth image: "camera").
    camera_to_tcp : CameraExtrinsics or None
        The hand-eye transform applied (the file's, or the one passed in), else None.
    depth_image_sha256 : str or None
        The sha256 of the depth image it names (checked against the image), else None.
    camera_intrinsics : CameraIntrinsics or None
        The intrinsics of that depth image, else None.
    """

    observation: PackageObservation
    path: Path
    sha256: str
    version: int
    pickup_id: str | None
    point_cloud_sha256: str | None
    source_frame: str = "tcp"
    camera_to_tcp: CameraExtrinsics | None = None
    depth_image_sha256: str | None = None
    camera_intrinsics: CameraIntrinsics | None = None


def _check_transform(value: object, name: str) -> CameraExtrinsics | None:
    if value is not None and not isinstance(value, CameraExtrinsics):
        raise ValidationError(f"{name} must be a CameraExtrinsics (CameraExtrinsics."
                              f"from_matrix or from_pose), got {type(value).__name__}",
                              field=name)
    return value


def write_observation(path: str | os.PathLike[str], observation: PackageObservation, *,
                      cloud_name: str = "cloud.ply", pickup_id: str | None = None,
                      camera_to_tcp: CameraExtrinsics | None = None,
                      tcp_to_base: CameraExtrinsics | None = None,
                      depth_image: np.ndarray | None = None,
                      camera_intrinsics: CameraIntrinsics | None = None,
                      depth_name: str = "depth.png",
                      transform_form: Literal["matrix", "pose"] = "matrix") -> Path:
    """Write ``observation`` to ``path`` (JSON) and its cloud or depth image beside it.

    Every file is written atomically. The JSON records the sha256 of the cloud or depth
    image, so a reader refuses one that was replaced on its own.

    Parameters
    ----------
    path : str or os.PathLike
        The JSON file; its folder is created.
    observation : PackageObservation
        Its cloud is written as it is, in its ``point_cloud_frame``: ``"tcp"``,
        ``"camera"`` (record ``camera_to_tcp``, or the reader must be given it) or
        ``"base"`` (``tcp_to_base`` required). Without a cloud, ``depth_image`` may be
        given instead.
    cloud_name : str
        The cloud's file name beside ``path`` (``.ply`` or ``.pcd``).
    pickup_id : str, optional
        32 hex digits tying the file to the other files of a pickup folder.
    camera_to_tcp : CameraExtrinsics, optional
        Hand-eye calibration, recorded with a camera-frame cloud or a depth image.
    tcp_to_base : CameraExtrinsics, optional
        TCP pose in the robot base frame at imaging, recorded with a base-frame cloud.
    depth_image : ndarray, shape (height, width), optional
        z-depth, m (0 or NaN: no return), written to ``depth_name``; needs
        ``camera_intrinsics`` and an observation without a cloud.
    camera_intrinsics : CameraIntrinsics, optional
        Pinhole model and depth units of ``depth_image``.
    depth_name : str
        The depth image's file name beside ``path``: ``.png`` (16-bit, depth rounded to
        whole units of ``depth_scale``) or ``.npy`` (float32).
    transform_form : {"matrix", "pose"}
        How transforms are written: 4 x 4 matrix or translation and quaternion.

    Returns
    -------
    Path
        The JSON file.

    Raises
    ------
    ValidationError
        A combination the reader would refuse: a depth image with a cloud or without
        intrinsics, a base-frame cloud without ``tcp_to_base``, a transform that goes
        with neither the cloud's frame nor a depth image.
    """
    p = Path(path)
    camera_to_tcp = _check_transform(camera_to_tcp, "camera_to_tcp")
    tcp_to_base = _check_transform(tcp_to_base, "tcp_to_base")
    frame = "camera" if depth_image is not None else observation.point_cloud_frame
    if depth_image is not None:
        if observation.point_cloud is not None:
            raise ValidationError("depth_image and a point cloud: an observation.json holds "
                                  "one of them", field="depth_image")
        if not isinstance(camera_intrinsics, CameraIntrinsics):
            raise ValidationError("depth_image needs camera_intrinsics (a CameraIntrinsics)",
                                  field="camera_intrinsics")
    elif camera_intrinsics is not None:
        raise ValidationError("camera_intrinsics without depth_image", field="camera_intrinsics")
    _check_frame_keys(frame, camera_to_tcp is not None, tcp_to_base is not None,
                      lambda msg, key: ValidationError(msg, field=key))
    if frame == "base" and tcp_to_base is None and observation.point_cloud is not None:
        raise ValidationError(_NEEDS_TCP_TO_BASE, field="tcp_to_base")
    p.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"format": OBSERVATION_FORMAT, "version": OBSERVATION_VERSION,
                           "package": observation.spec.to_dict(),
                           "mass_estimate_kg": observation.mass_estimate_kg,
                           "point_cloud_frame": frame}
    if pickup_id is not None:
        doc["pickup_id"] = pickup_id
    if observation.point_cloud is not None:
        _check_name(p, cloud_name, "point_cloud")
        cloud = np.asarray(observation.point_cloud)
        doc["point_cloud"] = cloud_name
        doc["point_cloud_sha256"] = write_point_cloud(p.parent / cloud_name,
                                                      cloud[np.isfinite(cloud).all(axis=1)])
    if depth_image is not None and camera_intrinsics is not None:
        _check_name(p, depth_name, "depth_image")
        doc["depth_image"] = depth_name
        doc["depth_image_sha256"] = write_depth_image(p.parent / depth_name, depth_image,
                                                      camera_intrinsics)
        doc["camera_intrinsics"] = camera_intrinsics.to_dict()
    if camera_to_tcp is not None:
        doc["camera_to_tcp"] = camera_to_tcp.to_dict(transform_form)
    if tcp_to_base is not None:
        doc["tcp_to_base"] = tcp_to_base.to_dict(transform_form)
    with atomic_write(p) as fh:
        fh.write(json.dumps(doc, indent=2) + "\n")
    return p


_NEEDS_TCP_TO_BASE: Final = (
    "point_cloud_frame = 'base' needs tcp_to_base, the TCP pose in the robot base frame "
    "when the cloud was imaged (from the robot's forward kinematics), to bring the cloud "
    "into the TCP frame")


def _check_frame_keys(frame: str, has_camera: bool, has_base: bool, error: Any) -> None:
    """Refuse a transform that goes with neither the data's frame nor a depth image.

    A transform beside a cloud of another frame is most likely a cloud whose frame was
    left at its default ("tcp") by mistake: it would be used untransformed.
    """
    if has_camera and frame != "camera":
        raise error(f"camera_to_tcp is given but point_cloud_frame = {frame!r}: it maps "
                    "camera-frame points; set point_cloud_frame to 'camera' if the cloud is in "
                    "the camera frame, or drop camera_to_tcp", "camera_to_tcp")
    if has_base and frame != "base":
        raise error(f"tcp_to_base is given but point_cloud_frame = {frame!r}: it maps "
                    "base-frame points; set point_cloud_frame to 'base' if the cloud is in the "
                    "robot base frame, or drop tcp_to_base", "tcp_to_base")


def _check_name(p: Path, name: object, key: str) -> Path:
    """The file ``name`` beside ``p``, refusing absolute paths, '..' and escapes."""
    pattern, suffixes = ((POINT_CLOUD_PATH_PATTERN, POINT_CLOUD_SUFFIXES) if key == "point_cloud"
                         else (DEPTH_IMAGE_PATH_PATTERN, DEPTH_IMAGE_SUFFIXES))
    if not isinstance(name, str) or not re.fullmatch(pattern, name):
        raise file_error(
            p, f"{key} = {str(name)[:80]!r} must name a {' or '.join(suffixes)} file relative "
            "to this file: path segments of [A-Za-z0-9_.-] not starting with a dot, no "
            "absolute path, no '..'", field=key)
    folder = p.parent.resolve()
    target = (folder / name).resolve()
    if not target.is_relative_to(folder):
        raise file_error(p, f"{key} {name!r} resolves to {target}, outside the folder "
                         f"{folder} of this file", field=key)
    return p.parent / name


def _existing(p: Path, name: str, key: str) -> Path:
    target = _check_name(p, name, key)
    if not target.exists():
        raise FileFormatError(p, f"{key} {name!r} not found next to it ({target})")
    return target


def _transform(p: Path, value: object, key: str) -> CameraExtrinsics:
    """The file's transform ``key`` (a validated matrix or pose document)."""
    raw = value.model_dump() if hasattr(value, "model_dump") else value
    try:
        return CameraExtrinsics.from_dict(raw, field=key)
    except FosplanError as exc:
        raise file_error(p, str(exc), field=getattr(exc, "field", None) or key) from None


def _check_versions(p: Path, version: int, doc: Any) -> None:
    if version == 1 and (doc.pickup_id is not None or doc.point_cloud_sha256 is not None):
        raise FileFormatError(p, "pickup_id and point_cloud_sha256 need version 2")
    given = [k for k in _CAMERA_KEYS if getattr(doc, k) is not None]
    if version < 3 and given:
        raise FileFormatError(p, f"{', '.join(given)} need version 3 (this file has version "
                                 f"{version})")


def _hand_eye(p: Path, doc: Any, camera_to_tcp: CameraExtrinsics | None,
              source: str) -> CameraExtrinsics:
    """The camera-to-TCP transform: the file's, the caller's, and both must agree."""
    recorded = None if doc.camera_to_tcp is None else _transform(p, doc.camera_to_tcp,
                                                                  "camera_to_tcp")
    if recorded is not None and camera_to_tcp is not None:
        dt, da = recorded.difference(camera_to_tcp)
        if dt > CALIBRATION_AGREEMENT_M or da > CALIBRATION_AGREEMENT_RAD:
            raise file_error(
                p, f"camera_to_tcp recorded in the file and the one passed in differ by {dt:.3g}"
                f" m and {da:.3g} rad (tolerance {CALIBRATION_AGREEMENT_M:g} m, "
                f"{CALIBRATION_AGREEMENT_RAD:g} rad): the image was taken with another "
                "calibration than the cell's; drop one of them", field="camera_to_tcp")
    found = recorded if recorded is not None else camera_to_tcp
    if found is None:
        raise file_error(
            p, f"{source} is in the camera frame but no camera_to_tcp (hand-eye calibration) is "
            "known: record it in the file or pass read_observation(path, camera_to_tcp=...)",
            field="camera_to_tcp")
    return found


def _points(p: Path, doc: Any, version: int,
            camera_to_tcp: CameraExtrinsics | None) -> tuple[np.ndarray | None, str,
                                                               CameraExtrinsics | None]:
    """The file's points in the TCP frame, the frame they were stored in, the hand-eye used."""
    if doc.point_cloud is not None and doc.depth_image is not None:
        raise FileFormatError(p, "point_cloud and depth_image: an observation holds one of them")
    if doc.point_cloud is None and doc.point_cloud_sha256 is not None:
        raise FileFormatError(p, "point_cloud_sha256 without point_cloud")
    if doc.depth_image is None:
        for key in ("depth_image_sha256", "camera_intrinsics"):
            if getattr(doc, key) is not None:
                raise file_error(p, f"{key} without depth_image", field=key)
    frame = doc.point_cloud_frame
    if doc.depth_image is not None:
        if "point_cloud_frame" in doc.model_fields_set and frame != "camera":
            raise file_error(p, f"point_cloud_frame = {frame!r} with a depth_image, which is "
                             "in the camera frame: set it to 'camera' or drop it",
                             field="point_cloud_frame")
        frame = "camera"
    _check_frame_keys(frame, doc.camera_to_tcp is not None, doc.tcp_to_base is not None,
                      lambda msg, key: file_error(p, msg, field=key))
    if doc.depth_image is not None:
        for key in ("depth_image_sha256", "camera_intrinsics"):
            if getattr(doc, key) is None:
                raise file_error(p, f"missing key {key!r} (required with depth_image)",
                                 field=key)
        image_path = _existing(p, doc.depth_image, "depth_image")
        hand_eye = _hand_eye(p, doc, camera_to_tcp, f"depth_image {doc.depth_image!r}")
        try:
            intrinsics = CameraIntrinsics.from_dict(doc.camera_intrinsics.model_dump())
            depth = read_depth_image(image_path, intrinsics, sha256=doc.depth_image_sha256)
            points = intrinsics.backproject(depth)
        except FileFormatError:
            raise
        except FosplanError as exc:
            raise file_error(p, str(exc), field=getattr(exc, "field", None)) from None
        if points.shape[0] == 0:
            raise FileFormatError(image_path, "depth image has no valid pixel (every depth is "
                                  "0 or not finite)")
        logger.debug("%s: %d of %d pixels back-projected", image_path, points.shape[0],
                     intrinsics.width * intrinsics.height)
        return hand_eye.apply(points), frame, hand_eye
    if doc.point_cloud is None:
        return None, frame, None
    cloud_path = _existing(p, doc.point_cloud, "point_cloud")
    if version >= 2 and doc.point_cloud_sha256 is None:
        raise FileFormatError(p, "missing key 'point_cloud_sha256' (required with "
                                 f"point_cloud in version {version})")
    if frame == "camera":
        hand_eye = _hand_eye(p, doc, camera_to_tcp, f"point_cloud {doc.point_cloud!r}")
        return (hand_eye.apply(read_point_cloud(cloud_path, sha256=doc.point_cloud_sha256)),
                frame, hand_eye)
    if frame == "base":
        if doc.tcp_to_base is None:
            raise file_error(p, _NEEDS_TCP_TO_BASE, field="tcp_to_base")
        base_to_tcp = _transform(p, doc.tcp_to_base, "tcp_to_base").inverse()
        return (base_to_tcp.apply(read_point_cloud(cloud_path, sha256=doc.point_cloud_sha256)),
                frame, None)
    return read_point_cloud(cloud_path, sha256=doc.point_cloud_sha256), frame, None


def read_observation_file(path: str | os.PathLike[str], *,
                          camera_to_tcp: CameraExtrinsics | None = None) -> ObservationFile:
    """Read an ``observation.json`` (and its cloud or depth image), validating every field.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    camera_to_tcp : CameraExtrinsics, optional
        The cell's hand-eye calibration, used when the file holds camera-frame data and
        records none; when it records one, the two must agree within
        :data:`CALIBRATION_AGREEMENT_M` and :data:`CALIBRATION_AGREEMENT_RAD`. Unused
        for a TCP- or base-frame cloud.

    Returns
    -------
    ObservationFile
        Its observation carries the cloud in the TCP frame (``point_cloud_frame`` =
        "tcp"), m, NaN rows of the file kept.

    Raises
    ------
    FileFormatError
        Naming the file and the offending key: not a regular file or too large,
        unreadable JSON, another format or version, unknown, missing or mistyped keys,
        an invalid package, a mass estimate out of range or far from the package's
        mass, a cloud or depth-image path outside the folder, a missing file, a file
        whose sha256 differs from the recorded one, camera-frame data without a
        hand-eye transform or with one that differs from ``camera_to_tcp``, a
        base-frame cloud without ``tcp_to_base``, an invalid transform (a reflection,
        not orthonormal, too far) or intrinsics, a depth image of another size than its
        intrinsics or beyond the pixel limit.
    ValidationError
        ``camera_to_tcp`` is not a :class:`~fosplan.data.camera.CameraExtrinsics`.
    """
    camera_to_tcp = _check_transform(camera_to_tcp, "camera_to_tcp")
    p = Path(path)
    data = read_bounded_bytes(p, MAX_JSON_BYTES, "observation")
    raw = parse_json(data, p)
    if not isinstance(raw, dict):
        raise FileFormatError(p, "the top level must be a JSON object")
    if raw.get("format") != OBSERVATION_FORMAT:
        raise FileFormatError(p, f"format = {str(raw.get('format'))[:80]!r}, expected "
                                 f"{OBSERVATION_FORMAT!r}")
    version = raw.get("version")
    if isinstance(version, bool) or version not in READABLE_OBSERVATION_VERSIONS:
        raise FileFormatError(p, f"version = {str(version)[:20]}; this fosplan reads versions "
                                 f"{', '.join(map(str, READABLE_OBSERVATION_VERSIONS))}")
    from fosplan.data.schemas import ObservationDocument, validate_document

    doc = validate_document(ObservationDocument, raw, p)
    _check_versions(p, int(version), doc)
    try:
        spec = PackageSpec.from_dict(doc.package.model_dump(exclude_none=True))
    except FosplanError as exc:
        raise file_error(p, f"package: {exc}", field=_field("package", exc)) from None
    cloud, source_frame, hand_eye = _points(p, doc, int(version), camera_to_tcp)
    try:
        obs = PackageObservation(spec, doc.mass_estimate_kg, point_cloud=cloud,
                                 point_cloud_frame="tcp",
                                 point_cloud_ref=doc.point_cloud or doc.depth_image)
    except FosplanError as exc:
        raise file_error(p, str(exc), field=getattr(exc, "field", None)) from None
    intrinsics = None
    if doc.camera_intrinsics is not None:
        intrinsics = CameraIntrinsics.from_dict(doc.camera_intrinsics.model_dump())
    return ObservationFile(obs, p, hashlib.sha256(data).hexdigest(), int(version),
                           doc.pickup_id, doc.point_cloud_sha256, source_frame, hand_eye,
                           doc.depth_image_sha256, intrinsics)


def _field(prefix: str, exc: Exception) -> str:
    """``prefix.field`` of an error about a part of a document (``package.mass_kg``)."""
    inner = getattr(exc, "field", None)
    return f"{prefix}.{inner}" if inner else prefix


def read_observation(path: str | os.PathLike[str], *,
                     camera_to_tcp: CameraExtrinsics | None = None) -> PackageObservation:
    """Read an ``observation.json`` (and its cloud or depth image), validating every field.

    See :func:`read_observation_file`, of which this is the observation: its cloud is
    in the TCP frame, whatever frame the file holds it in.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    camera_to_tcp : CameraExtrinsics, optional
        The cell's hand-eye calibration, for a file with camera-frame data that records
        none (if it records one, the two must agree).

    Raises
    ------
    FileFormatError
        Naming the file and the offending key.
    ValidationError
        ``camera_to_tcp`` is not a :class:`~fosplan.data.camera.CameraExtrinsics`.
    """
    return read_observation_file(path, camera_to_tcp=camera_to_tcp).observation
