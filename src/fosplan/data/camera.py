"""The pickup camera: its hand-eye transform, its pinhole model and its depth images.

A real cell images the picked package with a depth camera. What it records is in the
camera's own (optical) frame; the curvature estimate at the cup needs the TCP frame.
This module holds the three pieces that connect the two:

* :class:`CameraExtrinsics`: a rigid transform ``p_target = R p_source + t`` between
  two frames of the cell, e.g. ``camera_to_tcp`` from hand-eye calibration (the pose of
  the camera in the TCP frame) or ``tcp_to_base`` (the TCP pose in the robot base frame
  at imaging, from forward kinematics). Built from a 4 x 4 homogeneous matrix or from a
  translation and a unit quaternion, and checked to be a proper rotation.
* :class:`CameraIntrinsics`: the pinhole model (focal lengths and principal point in
  pixels, image size, metres per stored depth unit) and its back-projection of a depth
  image into points of the camera frame.
* :func:`read_depth_image` and :func:`write_depth_image`: depth images as 16-bit
  greyscale PNG (stored units, e.g. millimetres with ``depth_scale`` = 0.001) or as
  ``.npy`` (float32 metres with ``depth_scale`` = 1), bounded before decoding.

Camera frame convention (OpenCV's optical frame): x to the right of the image, y down,
z along the optical axis into the scene. Pixel (u, v) is column u, row v, row 0 at the
top, pixel centres at integer coordinates. Depth is the z coordinate of the point (the
"z-depth" that depth cameras report), not its distance along the ray.
"""

from __future__ import annotations

import hashlib
import io
import logging
import math
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from fosplan.core import rotation
from fosplan.core.checks import readonly
from fosplan.core.io import atomic_write, read_bounded_bytes
from fosplan.data.pointcloud import MAX_POINT_CLOUD_POINTS
from fosplan.errors import FileFormatError, ShapeError, ValidationError

__all__ = [
    "DEPTH_IMAGE_PATH_PATTERN",
    "DEPTH_IMAGE_SUFFIXES",
    "DEPTH_SCALE_RANGE_M",
    "MAX_DEPTH_IMAGE_BYTES",
    "MAX_DEPTH_IMAGE_PIXELS",
    "MAX_DEPTH_M",
    "MAX_FOCAL_LENGTH_PX",
    "MAX_FRAME_OFFSET_M",
    "QUATERNION_NORM_TOL",
    "ROTATION_TOL",
    "CameraExtrinsics",
    "CameraIntrinsics",
    "read_depth_image",
    "write_depth_image",
]

logger = logging.getLogger(__name__)

#: Largest translation of a transform between frames of the cell (camera, TCP, robot
#: base), m: 2. The KUKA LBR iiwa 7 R800 reaches 0.8 m (datasheet), so the TCP lies
#: within about 1.1 m of the base and a wrist or cell camera within 2 m of the TCP; a
#: larger value is a unit error (millimetres given as metres).
MAX_FRAME_OFFSET_M: Final = 2.0
#: Tolerance of a rotation matrix: max |R^T R - I| (entries) and |det R - 1|. A matrix
#: stored with 6 significant digits passes (rounding of 5e-7 per entry gives < 2e-6);
#: a rotation 1e-5 off moves a point 1 m away by 10 um, 1 % of a depth camera's noise.
ROTATION_TOL: Final = 1e-5
#: Tolerance of a quaternion's norm: | |q| - 1 | <= 1e-3; it is normalised afterwards.
#: A quaternion printed with 3 decimals (``tf2_echo``'s default) is off by up to 1e-3;
#: the rotation it then carries is off by about 2e-3 rad, 0.6 mm at 0.3 m.
QUATERNION_NORM_TOL: Final = 1e-3
#: Most pixels of a depth image: :data:`~fosplan.data.pointcloud.MAX_POINT_CLOUD_POINTS`
#: (4 Mi, e.g. 2048 x 2048), so that its back-projection is a cloud the readers accept.
MAX_DEPTH_IMAGE_PIXELS: Final = MAX_POINT_CLOUD_POINTS
#: Largest depth-image file, bytes: 64 MiB (4 Mi pixels of float64 in ``.npy`` are
#: 32 MiB; an uncompressed 16-bit PNG 8 MiB).
MAX_DEPTH_IMAGE_BYTES: Final = 64 * 1024 * 1024
#: Largest depth accepted, m: 10 (the far limit of structured-light and time-of-flight
#: cameras, e.g. 10 m for the Intel RealSense D435); the package is within 1-2 m.
MAX_DEPTH_M: Final = 10.0
#: Largest focal length, px: 1e6 (a 4096-pixel sensor with a 0.25 deg field of view).
MAX_FOCAL_LENGTH_PX: Final = 1e6
#: Smallest and largest ``depth_scale``, m per stored unit: 1e-6 (micrometres) to 1
#: (metres); 1e-3 for depth in millimetres.
DEPTH_SCALE_RANGE_M: Final = (1e-6, 1.0)
#: File extensions of depth images.
DEPTH_IMAGE_SUFFIXES: Final[tuple[str, ...]] = (".png", ".npy")
#: A depth image named relative to the observation.json that refers to it: path segments
#: of [A-Za-z0-9_.-] not starting with a dot, separated by '/', ending in .png or .npy.
DEPTH_IMAGE_PATH_PATTERN: Final = (r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*"
                                   r"\.([pP][nN][gG]|[nN][pP][yY])$")

_PNG_SIGNATURE: Final = b"\x89PNG\r\n\x1a\n"
_PNG_COLOUR_TYPES: Final = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale with alpha",
                            6: "RGBA"}
_UINT16_MAX: Final = 65535
# dtypes a depth .npy may hold: float metres (times depth_scale) or raw 16-bit units
_NPY_DTYPES: Final = (np.dtype(np.float32), np.dtype(np.float64), np.dtype(np.uint16))
# errors matplotlib / Pillow raise on a PNG they cannot decode (SyntaxError: a bad chunk)
_PNG_ERRORS: Final = (OSError, ValueError, SyntaxError, EOFError, zlib.error, struct.error)


# ---------------------------------------------------------------- extrinsics


def _finite_array(value: object, shape: tuple[int, ...], field: str, unit: str) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` with finite entries, else an error naming it."""
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValidationError(f"{field} must be a numeric array of shape {shape}, got "
                              f"{str(value)[:80]}", field=field) from None
    if a.shape != shape:
        raise ShapeError.expected(field, a.shape, str(shape))
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        idx = tuple(int(i) for i in bad[0])
        where = "".join(f"[{i}]" for i in idx)
        u = f" {unit}" if unit else ""
        raise ValidationError(f"{field}{where} = {a[idx]}{u} is not finite", field=field)
    return a


def _check_translation(t: np.ndarray, field: str) -> None:
    norm = float(np.linalg.norm(t))
    if norm > MAX_FRAME_OFFSET_M:
        hint = ""
        if norm / 1000.0 <= MAX_FRAME_OFFSET_M:
            hint = " (is it in millimetres? translations are in metres)"
        raise ValidationError(
            f"{field}: |translation| = {norm:g} m is outside the valid range "
            f"[0, {MAX_FRAME_OFFSET_M:g}] m{hint}; a camera or TCP further than "
            f"{MAX_FRAME_OFFSET_M:g} m from the frame it is calibrated to is not in the cell",
            field=field)


def _check_rotation(r: np.ndarray, field: str) -> np.ndarray:
    """The nearest rotation to ``r`` once ``r`` is checked orthonormal with det +1."""
    det = float(np.linalg.det(r))
    if det < 0:
        raise ValidationError(
            f"{field}: det(R) = {det:.6g}, a reflection (a left-handed frame); a rotation has "
            f"det +1 within {ROTATION_TOL:g}", field=field)
    dev = float(np.abs(r.T @ r - np.eye(3)).max())
    if dev > ROTATION_TOL:
        raise ValidationError(
            f"{field}: R is not orthonormal, max |R^T R - I| = {dev:.3g} exceeds the tolerance "
            f"{ROTATION_TOL:g} (is the matrix scaled, sheared or transposed row by row?)",
            field=field)
    if abs(det - 1.0) > ROTATION_TOL:
        raise ValidationError(f"{field}: det(R) = {det:.9g}; a rotation has det +1 within "
                              f"{ROTATION_TOL:g}", field=field)
    u, _, vt = np.linalg.svd(r)  # polar projection onto SO(3): exact rigidity downstream
    return u @ vt


@dataclass(frozen=True, eq=False)
class CameraExtrinsics:
    """A rigid transform between two frames of the cell: ``p_target = R p_source + t``.

    ``camera_to_tcp`` (hand-eye calibration) maps camera-frame points into the TCP frame:
    ``R`` holds the camera axes in TCP coordinates and ``t`` is the camera's optical
    centre in the TCP frame. The same type carries ``tcp_to_base``, the TCP pose in the
    robot base frame. Build it with :meth:`from_matrix` or :meth:`from_pose`.

    Parameters
    ----------
    rotation : ndarray, shape (3, 3)
        ``R``: orthonormal with det +1 within :data:`ROTATION_TOL`; stored as the nearest
        rotation (polar projection), read-only.
    translation_m : ndarray, shape (3,)
        ``t``, m; ``|t| <=`` :data:`MAX_FRAME_OFFSET_M`. Read-only.
    field : str
        Name used in error messages (``"camera_to_tcp"``).

    Raises
    ------
    ValidationError
        A non-finite entry, a reflection (det -1), a matrix that is not orthonormal, a
        translation beyond :data:`MAX_FRAME_OFFSET_M`; each message names the value,
        the bound and the unit.
    """

    rotation: np.ndarray
    translation_m: np.ndarray
    field: str = "transform"

    def __post_init__(self) -> None:
        r = _finite_array(self.rotation, (3, 3), f"{self.field}.rotation", "")
        t = _finite_array(self.translation_m, (3,), f"{self.field}.translation_m", "m")
        r = _check_rotation(r, self.field)
        _check_translation(t, self.field)
        object.__setattr__(self, "rotation", readonly(r))
        object.__setattr__(self, "translation_m", readonly(t))

    @classmethod
    def identity(cls, field: str = "transform") -> CameraExtrinsics:
        """The transform that leaves points where they are."""
        return cls(np.eye(3), np.zeros(3), field)

    @classmethod
    def from_matrix(cls, matrix: object, *, field: str = "transform") -> CameraExtrinsics:
        """From a 4 x 4 homogeneous matrix ``[[R, t], [0, 0, 0, 1]]`` (t in m).

        Parameters
        ----------
        matrix : array_like, shape (4, 4)
            Finite; the bottom row is ``[0, 0, 0, 1]`` within :data:`ROTATION_TOL`.
        field : str
            Name used in error messages.

        Raises
        ------
        ShapeError, ValidationError
            Naming the entry, the value and the bound.
        """
        m = _finite_array(matrix, (4, 4), field, "")
        bottom = m[3]
        if np.abs(bottom - (0.0, 0.0, 0.0, 1.0)).max() > ROTATION_TOL:
            raise ValidationError(
                f"{field}: the bottom row {np.round(bottom, 9).tolist()} of a homogeneous "
                f"transform must be [0, 0, 0, 1] within {ROTATION_TOL:g}", field=field)
        return cls(m[:3, :3], m[:3, 3], field)

    @classmethod
    def from_pose(cls, translation_m: object, quaternion_xyzw: object, *,
                  field: str = "transform") -> CameraExtrinsics:
        """From a translation (m) and a unit quaternion (x, y, z, w), scalar last.

        Parameters
        ----------
        translation_m : array_like, shape (3,)
            ``t``, m.
        quaternion_xyzw : array_like, shape (4,)
            Hamilton quaternion, scalar last (ROS's and SciPy's order); its norm is 1
            within :data:`QUATERNION_NORM_TOL` and it is normalised.
        field : str
            Name used in error messages.

        Raises
        ------
        ShapeError, ValidationError
            Naming the value and the bound.
        """
        q = _finite_array(quaternion_xyzw, (4,), f"{field}.quaternion_xyzw", "")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOL:
            raise ValidationError(
                f"{field}.quaternion_xyzw = {np.round(q, 9).tolist()} has norm {norm:.6g}; a "
                f"rotation quaternion has norm 1 within {QUATERNION_NORM_TOL:g}",
                field=f"{field}.quaternion_xyzw")
        return cls(rotation.as_matrix(q), translation_m, field)

    @classmethod
    def from_dict(cls, value: object, *, field: str = "transform") -> CameraExtrinsics:
        """From the JSON form: a 4 x 4 nested list, or ``{translation_m, quaternion_xyzw}``."""
        if isinstance(value, dict):
            keys = set(value)
            if keys != {"translation_m", "quaternion_xyzw"}:
                raise ValidationError(
                    f"{field} has keys {sorted(keys)}; expected translation_m and "
                    "quaternion_xyzw, or a 4 x 4 matrix", field=field)
            return cls.from_pose(value["translation_m"], value["quaternion_xyzw"], field=field)
        return cls.from_matrix(value, field=field)

    def as_matrix(self) -> np.ndarray:
        """The 4 x 4 homogeneous matrix, ndarray of shape (4, 4), translation in m."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation_m
        return m

    def as_quaternion_xyzw(self) -> np.ndarray:
        """The rotation as a unit quaternion (x, y, z, w) with w >= 0, shape (4,)."""
        q = rotation.from_matrix(self.rotation)
        return -q if q[3] < 0 else q

    def to_dict(self, form: Literal["matrix", "pose"] = "matrix") -> Any:
        """The JSON form: a 4 x 4 nested list, or ``{translation_m, quaternion_xyzw}``."""
        if form == "matrix":
            return self.as_matrix().tolist()
        if form == "pose":
            return {"translation_m": self.translation_m.tolist(),
                    "quaternion_xyzw": self.as_quaternion_xyzw().tolist()}
        raise ValidationError(f"form = {form!r}; valid: 'matrix', 'pose'", field="form")

    def apply(self, points: object) -> np.ndarray:
        """Map points of the source frame into the target frame.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            Source-frame coordinates, m; NaN rows (no return) stay NaN.

        Returns
        -------
        ndarray, shape (N, 3), float64
            ``R p + t`` for each row, m.
        """
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ShapeError.expected("points", p.shape, "(N, 3)")
        return p @ self.rotation.T + self.translation_m

    def inverse(self) -> CameraExtrinsics:
        """The transform back, ``p_source = R^T (p_target - t)``."""
        rt = self.rotation.T
        return CameraExtrinsics(rt, -rt @ self.translation_m, self.field)

    def compose(self, inner: CameraExtrinsics) -> CameraExtrinsics:
        """``self ∘ inner``: apply ``inner`` first, then ``self``."""
        return CameraExtrinsics(self.rotation @ inner.rotation,
                                self.rotation @ inner.translation_m + self.translation_m,
                                self.field)

    def difference(self, other: CameraExtrinsics) -> tuple[float, float]:
        """How far ``other`` is from ``self``: (translation distance m, rotation angle rad)."""
        dt = float(np.linalg.norm(self.translation_m - other.translation_m))
        c = (float(np.trace(self.rotation.T @ other.rotation)) - 1.0) / 2.0
        return dt, math.acos(min(1.0, max(-1.0, c)))

    def __repr__(self) -> str:
        q = np.round(self.as_quaternion_xyzw(), 6).tolist()
        t = np.round(self.translation_m, 6).tolist()
        return f"CameraExtrinsics(translation_m={t}, quaternion_xyzw={q}, field={self.field!r})"


# ---------------------------------------------------------------- intrinsics


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"camera_intrinsics.{name} = {value!r} must be an integer number "
                              "of pixels", field=f"camera_intrinsics.{name}")
    if value < 1:
        raise ValidationError(f"camera_intrinsics.{name} = {value} px must be >= 1 px",
                              field=f"camera_intrinsics.{name}")
    return int(value)


def _real(name: str, value: object, lower: float, upper: float, unit: str,
          *, open_lower: bool = False) -> float:
    field = f"camera_intrinsics.{name}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValidationError(f"{field} = {value!r} must be a number ({unit})", field=field)
    v = float(value)
    if not math.isfinite(v) or v < lower or v > upper or (open_lower and v == lower):
        lo = "(" if open_lower else "["
        raise ValidationError(f"{field} = {v:g} {unit} is outside the valid range "
                              f"{lo}{lower:g}, {upper:g}] {unit}", field=field)
    return v


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole model of a depth camera and the scale of its stored depth.

    Parameters
    ----------
    fx, fy : float
        Focal lengths, px, in (0, :data:`MAX_FOCAL_LENGTH_PX`].
    cx, cy : float
        Principal point, px, in [0, width] and [0, height] (pixel centres at integers).
    width, height : int
        Image size, px; ``width * height <=`` :data:`MAX_DEPTH_IMAGE_PIXELS`.
    depth_scale : float
        Metres per stored depth unit, in [1e-6, 1]: 0.001 for a PNG in millimetres, 1 for
        an ``.npy`` in metres.

    Raises
    ------
    ValidationError
        A value out of its range, naming it, the bound and the unit.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 0.001

    def __post_init__(self) -> None:
        w = _positive_int("width", self.width)
        h = _positive_int("height", self.height)
        if w * h > MAX_DEPTH_IMAGE_PIXELS:
            raise ValidationError(
                f"camera_intrinsics: width x height = {w} x {h} = {w * h} pixels exceeds the "
                f"{MAX_DEPTH_IMAGE_PIXELS} pixels a depth image may have",
                field="camera_intrinsics.width")
        values = {
            "fx": _real("fx", self.fx, 0.0, MAX_FOCAL_LENGTH_PX, "px", open_lower=True),
            "fy": _real("fy", self.fy, 0.0, MAX_FOCAL_LENGTH_PX, "px", open_lower=True),
            "cx": _real("cx", self.cx, 0.0, float(w), "px"),
            "cy": _real("cy", self.cy, 0.0, float(h), "px"),
            "depth_scale": _real("depth_scale", self.depth_scale, *DEPTH_SCALE_RANGE_M,
                                 "m per unit"),
            "width": w, "height": h,
        }
        for k, v in values.items():
            object.__setattr__(self, k, v)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraIntrinsics:
        """From ``{fx, fy, cx, cy, width, height, depth_scale}`` (the JSON form)."""
        keys = ("fx", "fy", "cx", "cy", "width", "height", "depth_scale")
        if not isinstance(d, dict) or set(d) != set(keys):
            got = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise ValidationError(f"camera_intrinsics has keys {got}; expected "
                                  f"{list(keys)}", field="camera_intrinsics")
        return cls(**{k: d[k] for k in keys})

    def to_dict(self) -> dict[str, Any]:
        """``{fx, fy, cx, cy, width, height, depth_scale}``, for JSON."""
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "width": self.width, "height": self.height, "depth_scale": self.depth_scale}

    def backproject(self, depth_m: object) -> np.ndarray:
        """Points of the camera frame seen by each pixel with a valid depth.

        ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``, ``z = depth[v, u]`` (pinhole
        model, no lens distortion: undistort the image first).

        Parameters
        ----------
        depth_m : array_like, shape (height, width)
            z-depth, m. Zero and non-finite pixels (no return) are dropped.

        Returns
        -------
        ndarray, shape (N, 3), float64
            Camera-frame points, m, in row-major pixel order; N is the number of valid
            pixels (possibly 0).

        Raises
        ------
        ShapeError
            ``depth_m`` is not of shape (height, width).
        ValidationError
            A negative depth, or one beyond :data:`MAX_DEPTH_M`, naming the pixel.
        """
        z = np.asarray(depth_m, dtype=np.float64)
        if z.shape != (self.height, self.width):
            raise ShapeError.expected("depth_m", z.shape,
                                      f"(height, width) = ({self.height}, {self.width})")
        valid = np.isfinite(z) & (z != 0.0)
        bad = valid & ((z < 0.0) | (z > MAX_DEPTH_M))
        if bad.any():
            v, u = (int(i) for i in np.argwhere(bad)[0])
            raise ValidationError(
                f"depth at pixel (u={u}, v={v}) = {z[v, u]:g} m is outside the valid range "
                f"[0, {MAX_DEPTH_M:g}] m (0 marks no return)", field="depth_image")
        v, u = np.nonzero(valid)
        d = z[v, u]
        return np.column_stack([(u - self.cx) * d / self.fx, (v - self.cy) * d / self.fy, d])


# ---------------------------------------------------------------- depth files


def _depth_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in DEPTH_IMAGE_SUFFIXES:
        raise FileFormatError(path, f"unknown depth-image extension {path.suffix or '(none)'!r};"
                              f" expected one of {', '.join(DEPTH_IMAGE_SUFFIXES)} (any case)")
    return suffix


def _check_size(path: Path, width: int, height: int, intrinsics: CameraIntrinsics) -> None:
    if width * height > MAX_DEPTH_IMAGE_PIXELS:
        raise FileFormatError(path, f"depth image of {width} x {height} = {width * height} "
                              f"pixels exceeds the {MAX_DEPTH_IMAGE_PIXELS} pixels allowed")
    if (width, height) != (intrinsics.width, intrinsics.height):
        raise FileFormatError(path, f"depth image is {width} x {height} pixels but "
                              f"camera_intrinsics say {intrinsics.width} x {intrinsics.height}")


def _read_png(data: bytes, path: Path, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Stored units (uint16) of a 16-bit greyscale PNG, its header checked before decoding."""
    if not data.startswith(_PNG_SIGNATURE):
        raise FileFormatError(path, "not a PNG file (bad signature)")
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise FileFormatError(path, "malformed PNG: the first chunk is not a complete IHDR")
    width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", data[16:29])
    if (depth, colour) != (16, 0):
        kind = _PNG_COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise FileFormatError(path, f"PNG is {depth}-bit {kind}; a depth image must be 16-bit "
                              "greyscale (depth in units of depth_scale, e.g. millimetres)")
    _check_size(path, width, height, intrinsics)
    import matplotlib.image  # lazy: matplotlib (and Pillow under it) cost ~0.3 s

    try:
        grey = matplotlib.image.imread(io.BytesIO(data), format="png")
    except _PNG_ERRORS as exc:
        raise FileFormatError(path, f"truncated or corrupt PNG: {' '.join(str(exc).split())}"
                              ) from None
    if grey.shape != (height, width):
        raise FileFormatError(path, f"PNG decoded to shape {grey.shape}, expected "
                              f"({height}, {width}) from its header")
    # matplotlib returns v / 65535 as float32: 24 mantissa bits recover v exactly
    logger.debug("read %d x %d PNG depth image (interlace %d) from %s", width, height,
                 interlace, path)
    return np.rint(np.asarray(grey, dtype=np.float64) * _UINT16_MAX).astype(np.uint16)


def _read_npy(data: bytes, path: Path, intrinsics: CameraIntrinsics) -> np.ndarray:
    """The 2-D array of a ``.npy``, its header checked before any allocation."""
    fp = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, TypeError, SyntaxError, struct.error, EOFError) as exc:
        raise FileFormatError(path, f"malformed .npy header: {' '.join(str(exc).split())[:200]}"
                              ) from None
    if dtype not in _NPY_DTYPES:
        raise FileFormatError(path, f".npy holds dtype {dtype}; a depth image is float32 or "
                              "float64 (metres times depth_scale) or uint16 (stored units)")
    if len(shape) != 2:
        raise FileFormatError(path, f".npy has shape {shape}; a depth image is 2-D (height, "
                              "width)")
    height, width = (int(n) for n in shape)
    _check_size(path, width, height, intrinsics)
    need = width * height * dtype.itemsize
    if len(data) - fp.tell() < need:
        raise FileFormatError(path, f"truncated .npy: shape {shape} of {dtype} needs {need} "
                              f"bytes, {len(data) - fp.tell()} follow the header")
    fp.seek(0)
    try:
        arr = np.load(fp, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise FileFormatError(path, f"corrupt .npy: {' '.join(str(exc).split())[:200]}") from None
    return np.asarray(arr) if not fortran else np.ascontiguousarray(arr)


def read_depth_image(path: str | os.PathLike[str], intrinsics: CameraIntrinsics, *,
                     sha256: str | None = None) -> np.ndarray:
    """Read a depth image and convert it to metres.

    Parameters
    ----------
    path : str or os.PathLike
        ``.png``: 16-bit greyscale (any PNG filter or interlacing), stored units.
        ``.npy``: a 2-D float32, float64 or uint16 array, stored units. A regular file
        of at most :data:`MAX_DEPTH_IMAGE_BYTES`; its size is checked against
        :data:`MAX_DEPTH_IMAGE_PIXELS` and ``intrinsics`` before it is decoded.
    intrinsics : CameraIntrinsics
        Gives the expected size and ``depth_scale``.
    sha256 : str, optional
        The file's expected sha256 (as recorded in an ``observation.json``).

    Returns
    -------
    ndarray, shape (height, width), float64
        z-depth, m: the stored values times ``depth_scale``; 0 or NaN where the camera
        had no return.

    Raises
    ------
    FileFormatError
        An unknown extension, a missing, oversize or altered file, a PNG that is not
        16-bit greyscale, an ``.npy`` of another dtype or rank, a size that differs from
        the intrinsics, truncated or corrupt data.
    """
    p = Path(path)
    suffix = _depth_suffix(p)
    data = read_bounded_bytes(p, MAX_DEPTH_IMAGE_BYTES, "depth-image")
    if sha256 is not None:
        actual = hashlib.sha256(data).hexdigest()
        if actual != sha256:
            raise FileFormatError(
                p, f"sha256 {actual[:16]}... differs from the recorded {str(sha256)[:16]}...: "
                "the depth image belongs to another pickup or was altered")
    raw = _read_png(data, p, intrinsics) if suffix == ".png" else _read_npy(data, p, intrinsics)
    return raw.astype(np.float64) * intrinsics.depth_scale


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return (struct.pack(">I", len(payload)) + kind + payload
            + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF))


def _encode_png(units: np.ndarray) -> bytes:
    """A 16-bit greyscale PNG of ``units`` (uint16, shape (H, W)): filter 0 on every row."""
    h, w = units.shape
    rows = np.zeros((h, 1 + 2 * w), dtype=np.uint8)  # filter byte 0 (None), then big-endian
    rows[:, 1:] = units.astype(">u2").view(np.uint8).reshape(h, 2 * w)
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    return (_PNG_SIGNATURE + _png_chunk(b"IHDR", ihdr)
            + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + _png_chunk(b"IEND", b""))


def write_depth_image(path: str | os.PathLike[str], depth_m: object,
                      intrinsics: CameraIntrinsics) -> str:
    """Write a depth image (metres) atomically, in units of ``intrinsics.depth_scale``.

    Parameters
    ----------
    path : str or os.PathLike
        ``.png`` (16-bit greyscale: depth rounded to whole units, at most 65535 units,
        i.e. 65.535 m at 1 mm) or ``.npy`` (float32 of depth / depth_scale). Its
        directory must exist.
    depth_m : array_like, shape (height, width)
        z-depth, m, in [0, :data:`MAX_DEPTH_M`]; 0 or NaN where there is no return.
    intrinsics : CameraIntrinsics

    Returns
    -------
    str
        sha256 of the bytes written (64 hex digits).

    Raises
    ------
    FileFormatError
        An unknown extension, or the directory does not exist.
    ShapeError, ValidationError
        A depth image of another shape, a negative depth or one beyond the range.
    """
    p = Path(path)
    suffix = _depth_suffix(p)
    z = np.asarray(depth_m, dtype=np.float64)
    intrinsics.backproject(z)  # checks the shape and the range of every valid pixel
    if not p.parent.is_dir():
        raise FileFormatError(p, f"directory {p.parent} does not exist")
    units = np.where(np.isfinite(z), z, 0.0) / intrinsics.depth_scale
    if suffix == ".png":
        top = float(units.max(initial=0.0))
        if np.rint(top) > _UINT16_MAX:
            raise ValidationError(
                f"depth {top * intrinsics.depth_scale:g} m is {top:.0f} units of depth_scale "
                f"{intrinsics.depth_scale:g} m; a 16-bit PNG stores at most {_UINT16_MAX} "
                f"units ({_UINT16_MAX * intrinsics.depth_scale:g} m)", field="depth_image")
        payload = _encode_png(np.rint(units).astype(np.uint16))
    else:
        buf = io.BytesIO()
        np.save(buf, units.astype(np.float32), allow_pickle=False)
        payload = buf.getvalue()
    with atomic_write(p, "wb") as fp:
        fp.write(payload)
    logger.debug("wrote %d x %d depth image to %s", intrinsics.width, intrinsics.height, p)
    return hashlib.sha256(payload).hexdigest()
