"""Point-cloud files: PLY and PCD readers and an atomic writer.

The format is chosen by the file extension (``.ply`` or ``.pcd``, any case). Parsing
is delegated to :mod:`plyfile` (PLY: ASCII, binary little and big endian) and
:mod:`pypcd4` (PCD: ascii, binary, binary_compressed); this module checks what they
return and turns every malformed input into a :class:`~fosplan.errors.FileFormatError`
that names the file and the problem.

Coordinates are taken as metres in whatever frame the file was written in (PLY and
PCD carry no unit). Rows holding NaN are kept: depth sensors mark pixels without a
return that way, and the curvature estimator downstream counts and drops them.
Infinite coordinates are rejected.

Reading is bounded before any parser runs: only a regular file of at most
:data:`MAX_POINT_CLOUD_BYTES` is read (:func:`fosplan.core.io.read_bounded_bytes`), and
the point count a header declares is checked against :data:`MAX_POINT_CLOUD_POINTS`
and against the bytes that follow the header (a PLY claiming 4e9 vertices in a few
bytes is refused, not allocated).
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import struct
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, BinaryIO, Final

import numpy as np
import plyfile

from fosplan.core.io import atomic_write, read_bounded_bytes
from fosplan.errors import FileFormatError, ShapeError, ValidationError

if TYPE_CHECKING:  # pypcd4 pulls in pydantic: imported on first PCD use only
    import pypcd4

__all__ = ["MAX_POINT_CLOUD_BYTES", "MAX_POINT_CLOUD_POINTS", "POINT_CLOUD_PATH_PATTERN",
           "POINT_CLOUD_SUFFIXES", "read_point_cloud", "write_point_cloud"]

logger = logging.getLogger(__name__)

#: File extensions understood by :func:`read_point_cloud` and :func:`write_point_cloud`.
POINT_CLOUD_SUFFIXES: Final[tuple[str, ...]] = (".ply", ".pcd")
#: A point-cloud file named relative to the file that refers to it (an observation.json):
#: path segments of [A-Za-z0-9_.-] that do not start with a dot (so no '..' and no
#: hidden file), separated by '/', ending in .ply or .pcd (any case).
POINT_CLOUD_PATH_PATTERN: Final = (r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*"
                                   r"\.([pP][lL][yY]|[pP][cC][dD])$")
#: Most points of a cloud: 4 Mi (4 194 304), more than a 2048 x 1536 depth image
#: (3.1 million pixels); the pickup camera of the virtual cell gives about 12 000.
MAX_POINT_CLOUD_POINTS: Final = 4 * 1024 * 1024
#: Largest point-cloud file, bytes: 256 MiB (MAX_POINT_CLOUD_POINTS rows of x, y, z in
#: ASCII at about 60 characters a row).
MAX_POINT_CLOUD_BYTES: Final = 256 * 1024 * 1024
#: Longest PLY header, bytes: 64 KiB (a header is a few hundred bytes).
MAX_PLY_HEADER_BYTES: Final = 64 * 1024
#: Most elements of a PLY header: 16 (a cloud has one, a mesh two or three).
MAX_PLY_ELEMENTS: Final = 16
#: Largest PCD point record, bytes: 4 KiB (x, y, z with colour, normals and a
#: 300-bin descriptor are under 1.3 KiB).
MAX_PCD_POINT_BYTES: Final = 4096
# Sizes of the PLY scalar types, bytes, under every name plyfile accepts.
_PLY_SIZES: Final = {
    **dict.fromkeys(("char", "uchar", "int8", "uint8", "i1", "u1", "b1"), 1),
    **dict.fromkeys(("short", "ushort", "int16", "uint16", "i2", "u2"), 2),
    **dict.fromkeys(("int", "uint", "int32", "uint32", "float", "float32", "i4", "u4", "f4"), 4),
    **dict.fromkeys(("double", "float64", "f8"), 8),
}
_PLY_FORMATS: Final = ("ascii", "binary_little_endian", "binary_big_endian")

_XYZ: Final[tuple[str, str, str]] = ("x", "y", "z")
_PCD_DEFAULT_VIEWPOINT: Final[tuple[float, ...]] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
# Errors plyfile and pypcd4 raise on bad bytes, besides their own classes: pydantic's
# ValidationError and UnicodeDecodeError are ValueErrors, a short LZF block raises
# ValueError, a short size prefix raises struct.error, an unknown SIZE/TYPE pair KeyError.
_PARSER_ERRORS: Final = (
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    struct.error,
    RuntimeError,
    EOFError,
)


def _pypcd4() -> ModuleType:
    """Import pypcd4 on first use (it pulls in pydantic, about 0.2 s)."""
    import pypcd4

    return pypcd4


def _suffix(path: Path) -> str:
    """Return ``.ply`` or ``.pcd`` for ``path`` or raise FileFormatError."""
    suffix = path.suffix.lower()
    if suffix not in POINT_CLOUD_SUFFIXES:
        raise FileFormatError(
            path,
            f"unknown point-cloud extension {path.suffix or '(none)'!r}; expected one of "
            f"{', '.join(POINT_CLOUD_SUFFIXES)} (any case)",
        )
    return suffix


def read_point_cloud(path: str | os.PathLike[str], *, sha256: str | None = None) -> np.ndarray:
    """Read the x, y, z coordinates of every point of a PLY or PCD file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.ply`` file (ASCII, binary little or big endian) with a ``vertex`` element,
        or a ``.pcd`` file (``DATA ascii``, ``binary`` or ``binary_compressed``). The
        extension decides the format, case-insensitively. A regular file of at most
        :data:`MAX_POINT_CLOUD_BYTES`.
    sha256 : str, optional
        The file's expected sha256 (64 hex digits), e.g. as recorded in an
        ``observation.json``; the bytes read are checked against it before parsing.

    Returns
    -------
    points : ndarray, shape (N, 3), float64
        Point coordinates, m, in the order stored in the file, ``1 <= N <=``
        :data:`MAX_POINT_CLOUD_POINTS`. The scalar fields ``x``, ``y``, ``z`` may have
        any integer or floating type; other fields (colour, normals, intensity, faces)
        are ignored. Rows containing NaN are kept (a sensor's "no return"); callers
        that need finite points drop them. A PCD ``VIEWPOINT`` is not applied: the
        points are returned as stored.

    Raises
    ------
    FileFormatError
        If the extension is unknown, the path is missing, a directory, a FIFO or
        device, empty or too large, the sha256 differs, the header is malformed or
        declares more points than allowed or than the file holds, the data are
        truncated or do not match the header, there is no ``vertex`` element (PLY), a
        field ``x``, ``y`` or ``z`` is missing or not a scalar, the file holds zero
        points, or a coordinate is infinite.
    """
    p = Path(path)
    suffix = _suffix(p)
    data = read_bounded_bytes(p, MAX_POINT_CLOUD_BYTES, "point-cloud")
    if sha256 is not None:
        actual = hashlib.sha256(data).hexdigest()
        if actual != sha256:
            raise FileFormatError(
                p, f"sha256 {actual[:16]}... differs from the recorded {str(sha256)[:16]}...: "
                "the cloud belongs to another pickup or was altered")
    points = _read_ply(data, p) if suffix == ".ply" else _read_pcd(data, p)
    if points.shape[0] == 0:
        raise FileFormatError(p, "holds zero points")
    inf = np.isinf(points)
    if inf.any():
        row, col = (int(i) for i in np.argwhere(inf)[0])
        raise FileFormatError(
            p,
            f"point {row} has {_XYZ[col]} = {points[row, col]}; coordinates must be finite "
            "(or NaN for a missing return)",
        )
    n_nan = int(np.isnan(points).any(axis=1).sum())
    logger.debug("read %d points (%d with NaN) from %s", points.shape[0], n_nan, p)
    return points


def _ply_layout(data: bytes, path: Path) -> tuple[str, list[tuple[str, int, int, int]], int]:
    """Parse a PLY header: (format, [(element, count, properties, min row bytes)], start).

    Only what bounds the data is read here; plyfile parses the file afterwards.
    """
    if not data.startswith(b"ply"):
        raise FileFormatError(path, "malformed PLY: the file does not start with 'ply'")
    end = data.find(b"end_header", 0, MAX_PLY_HEADER_BYTES)
    if end < 0:
        if len(data) < MAX_PLY_HEADER_BYTES:
            raise FileFormatError(path, "truncated PLY: the header has no end_header line")
        raise FileFormatError(path, f"malformed PLY: no end_header line in the first "
                              f"{MAX_PLY_HEADER_BYTES} bytes")
    newline = data.find(b"\n", end)
    start = len(data) if newline < 0 else newline + 1
    try:
        lines = data[:end].decode("ascii").splitlines()[1:]
    except UnicodeDecodeError:
        raise FileFormatError(path, "malformed PLY: the header is not ASCII text") from None
    fmt, elements = "", []
    for k, line in enumerate(lines, start=2):
        words = line.split()
        bad = FileFormatError(path, f"malformed PLY header, line {k}: {line[:80]!r}")
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) != 3 or words[1] not in _PLY_FORMATS:
                raise bad
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit() or len(elements) >= MAX_PLY_ELEMENTS:
                raise bad
            elements.append([words[1], int(words[2]), 0, 0])
        elif words[0] == "property" and elements:
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_SIZES \
                    and words[3] in _PLY_SIZES:
                size = _PLY_SIZES[words[2]]  # an empty list: its length only
            elif len(words) == 3 and words[1] in _PLY_SIZES:
                size = _PLY_SIZES[words[1]]
            else:
                raise bad
            elements[-1][2] += 1
            elements[-1][3] += size
        else:
            raise bad
    if not fmt:
        raise FileFormatError(path, "malformed PLY: the header has no format line")
    return fmt, [(str(e[0]), int(e[1]), int(e[2]), int(e[3])) for e in elements], start


def _check_ply_counts(data: bytes, path: Path) -> None:
    """Refuse a PLY whose declared rows exceed the caps or the bytes after the header."""
    fmt, elements, start = _ply_layout(data, path)
    rows = sum(count for _, count, _, _ in elements)
    if rows > MAX_POINT_CLOUD_POINTS:
        declared = ", ".join(f"{count} {name}" for name, count, _, _ in elements)
        raise FileFormatError(path, f"the header declares {declared} rows; a point cloud may "
                              f"have at most {MAX_POINT_CLOUD_POINTS} rows in all")
    if fmt == "ascii":  # a row needs a character and a separator per property
        need = max(0, sum(count * 2 * n_props for _, count, n_props, _ in elements) - 1)
    else:
        need = sum(count * row for _, count, _, row in elements)
    available = len(data) - start
    if need > available:
        declared = ", ".join(f"{count} {name}" for name, count, _, _ in elements)
        raise FileFormatError(path, f"truncated PLY: the header declares {declared} rows "
                              f"(at least {need} bytes of {fmt} data) but only {available} "
                              "bytes follow")


def _read_ply(data: bytes, path: Path) -> np.ndarray:
    """Parse a PLY file with plyfile and return its vertex coordinates."""
    _check_ply_counts(data, path)
    try:
        ply = plyfile.PlyData.read(io.BytesIO(data))
    except (plyfile.PlyParseError, *_PARSER_ERRORS) as exc:
        what = "truncated PLY" if "end-of-file" in str(exc) else "malformed PLY"
        raise FileFormatError(path, f"{what}: {exc}") from exc
    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise FileFormatError(path, f"no 'vertex' element (elements found: {names or 'none'})")
    vertex = ply["vertex"]
    props = {prop.name: prop for prop in vertex.properties}
    missing = [c for c in _XYZ if c not in props]
    if missing:
        raise FileFormatError(
            path,
            f"vertex element lacks propert{'y' if len(missing) == 1 else 'ies'} "
            f"{', '.join(missing)} (properties found: {', '.join(props) or 'none'})",
        )
    for c in _XYZ:
        if isinstance(props[c], plyfile.PlyListProperty):
            raise FileFormatError(path, f"vertex property {c!r} is a list, expected a scalar")
    data = vertex.data
    out = np.empty((len(data), 3), dtype=np.float64)
    for j, c in enumerate(_XYZ):
        out[:, j] = data[c]
    return out


def _read_pcd_header(fp: BinaryIO, path: Path) -> pypcd4.MetaData:
    """Read the header lines the way pypcd4 does and parse them with pypcd4."""
    lines: list[str] = []
    for raw in fp:
        line = raw.decode("utf-8").strip()
        if not line or line.startswith("#"):
            continue
        lines.append(line)
        if line.startswith("DATA") or len(lines) >= 10:
            break
    if not lines or not lines[-1].startswith("DATA"):
        raise FileFormatError(path, "malformed PCD header: no DATA line")
    try:
        return _pypcd4().MetaData.parse_header(lines)
    except ValueError as exc:
        raise FileFormatError(path, f"malformed PCD header: {_short(exc)}") from exc


def _short(exc: Exception) -> str:
    """One-line summary of a parser exception (pydantic errors are multi-line)."""
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            items = errors()
            return "; ".join(
                f"{'.'.join(str(x) for x in e.get('loc', ())) or 'header'}: {e.get('msg', '')}"
                for e in items
            )
        except Exception:  # pragma: no cover - a foreign errors() we cannot read
            pass
    return " ".join(str(exc).split())


def _check_pcd_counts(meta: pypcd4.MetaData, fp: BinaryIO, path: Path, size: int,
                      data_start: int) -> np.dtype:
    """Check the declared points and record size against the caps and the bytes left."""
    fields = list(meta.fields)
    if not len(fields) == len(meta.size) == len(meta.type) == len(meta.count):
        raise FileFormatError(path, f"malformed PCD header: {len(fields)} FIELDS but "
                              f"{len(meta.size)} SIZE, {len(meta.type)} TYPE and "
                              f"{len(meta.count)} COUNT entries")
    missing = [c for c in _XYZ if c not in fields]
    if missing:
        raise FileFormatError(
            path,
            f"lacks field{'' if len(missing) == 1 else 's'} {', '.join(missing)} "
            f"(FIELDS {' '.join(fields)})",
        )
    for c in _XYZ:
        count = meta.count[fields.index(c)]
        if count != 1:
            raise FileFormatError(path, f"field {c!r} has COUNT {count}, expected 1")
    record = sum(int(sz) * int(n) for sz, n in zip(meta.size, meta.count, strict=True))
    if record > MAX_PCD_POINT_BYTES:
        raise FileFormatError(path, f"a point of FIELDS {' '.join(fields)[:80]} takes {record} "
                              f"bytes; at most {MAX_PCD_POINT_BYTES} are accepted")
    if meta.points > MAX_POINT_CLOUD_POINTS:
        raise FileFormatError(path, f"header declares POINTS {meta.points}; a point cloud may "
                              f"have at most {MAX_POINT_CLOUD_POINTS}")
    try:
        dtype = meta.build_dtype()
    except KeyError as exc:
        raise FileFormatError(
            path, f"malformed PCD header: unsupported TYPE/SIZE pair {exc}"
        ) from exc
    encoding = meta.data.value
    available = size - data_start
    if encoding == "binary" and available < meta.points * dtype.itemsize:
        raise FileFormatError(
            path,
            f"truncated binary data: header declares {meta.points} points "
            f"({meta.points * dtype.itemsize} bytes) but only {available} bytes follow",
        )
    if encoding == "ascii":
        need = max(0, meta.points * 2 * sum(int(n) for n in meta.count) - 1)
        if available < need:
            raise FileFormatError(
                path, f"header declares POINTS {meta.points} (at least {need} bytes of ascii "
                f"data) but only {available} bytes follow (truncated or inconsistent file)")
    if encoding == "binary_compressed" and meta.points > 0:
        head = fp.read(8)
        fp.seek(data_start)
        if len(head) < 8:
            raise FileFormatError(path, "truncated or corrupt binary_compressed data: the "
                                  "8-byte size prefix is cut off")
        packed, unpacked = struct.unpack("<II", head)
        if unpacked != meta.points * dtype.itemsize or packed > available - 8:
            raise FileFormatError(
                path, f"truncated or corrupt binary_compressed data: the block declares "
                f"{packed} compressed and {unpacked} uncompressed bytes; the header's "
                f"{meta.points} points need {meta.points * dtype.itemsize} and "
                f"{available - 8} bytes follow")
    return dtype


def _read_pcd(raw: bytes, path: Path) -> np.ndarray:
    """Parse a PCD file with pypcd4 and return its x, y, z coordinates."""
    with io.BytesIO(raw) as fp:
        try:
            meta = _read_pcd_header(fp, path)
        except UnicodeDecodeError as exc:
            raise FileFormatError(path, "malformed PCD header: not UTF-8 text") from exc
        _check_pcd_counts(meta, fp, path, len(raw), fp.tell())
        encoding = meta.data.value
        fp.seek(0)
        try:
            cloud = _pypcd4().PointCloud.from_fileobj(fp)
        except _PARSER_ERRORS as exc:
            what = "malformed" if encoding == "ascii" else "truncated or corrupt"
            raise FileFormatError(path, f"{what} {encoding} data: {_short(exc)}") from exc
    data = np.atleast_1d(cloud.pc_data)
    if data.shape[0] != meta.points:
        raise FileFormatError(
            path,
            f"header declares POINTS {meta.points} but the {encoding} data hold "
            f"{data.shape[0]} points (truncated or inconsistent file)",
        )
    if tuple(meta.viewpoint) != _PCD_DEFAULT_VIEWPOINT:
        logger.warning(
            "%s: VIEWPOINT %s is not applied; points are returned as stored",
            path,
            " ".join(f"{v:g}" for v in meta.viewpoint),
        )
    out = np.empty((data.shape[0], 3), dtype=np.float64)
    for j, c in enumerate(_XYZ):
        out[:, j] = data[c]
    return out


def _as_points(points: object) -> np.ndarray:
    """Validate ``points`` for writing; keep float32, store anything else as float64."""
    a = np.asarray(points)
    if a.dtype.kind not in "fiu":
        raise ValidationError(f"points must be an integer or floating array, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ShapeError.expected("points", a.shape, "(N, 3)")
    if a.shape[0] == 0:
        raise ValidationError("points is empty (shape (0, 3)); a point cloud needs N >= 1")
    if a.shape[0] > MAX_POINT_CLOUD_POINTS:
        raise ValidationError(f"points holds {a.shape[0]} rows; a point-cloud file holds at "
                              f"most {MAX_POINT_CLOUD_POINTS}")
    dtype = np.float32 if a.dtype == np.float32 else np.float64
    a = np.ascontiguousarray(a, dtype=dtype)
    inf = np.isinf(a)
    if inf.any():
        row, col = (int(i) for i in np.argwhere(inf)[0])
        raise ValidationError(
            f"points[{row}, {col}] = {a[row, col]} m is not finite (NaN is allowed, "
            "infinity is not)"
        )
    return a


def write_point_cloud(
    path: str | os.PathLike[str], points: np.ndarray, *, binary: bool = True
) -> str:
    """Write points to a PLY or PCD file, atomically.

    The data go to a temporary file in the same directory which replaces ``path``
    only once it is complete; on any error the temporary file is removed and an
    existing ``path`` is left as it was.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.ply`` or ``.pcd`` file (extension chosen case-insensitively). Its
        directory must exist.
    points : array_like, shape (N, 3)
        Coordinates, m, ``N >= 1``; NaN is allowed (written as is), infinity is not.
        float32 data are stored as float32 (PLY ``float``, PCD ``F 4``), any other
        integer or float type as float64 (PLY ``double``, PCD ``F 8``).
    binary : bool, default True
        Binary little-endian PLY / PCD ``DATA binary`` if true, ASCII otherwise. ASCII
        values are written with enough digits (9 for float32, 17 for float64) that
        :func:`read_point_cloud` returns them bit for bit.

    Returns
    -------
    str
        The sha256 of the bytes written (64 hex digits), for
        ``read_point_cloud(path, sha256=...)``.

    Raises
    ------
    FileFormatError
        If the extension is unknown, ``path`` is a directory or its directory does
        not exist.
    ShapeError
        If ``points`` is not of shape (N, 3).
    ValidationError
        If ``points`` is empty, has more than :data:`MAX_POINT_CLOUD_POINTS` rows, is
        not numeric or holds an infinite value.
    """
    p = Path(path)
    suffix = _suffix(p)
    pts = _as_points(points)
    if p.is_dir():
        raise FileFormatError(p, "is a directory, cannot write a point cloud over it")
    if not p.parent.is_dir():
        raise FileFormatError(p, f"directory {p.parent} does not exist")
    buf = io.BytesIO()
    if suffix == ".ply":
        _write_ply(buf, pts, binary=binary)
    else:
        _write_pcd(buf, pts, binary=binary)
    payload = buf.getvalue()
    with atomic_write(p, "wb") as fp:
        fp.write(payload)
    logger.debug("wrote %d points to %s (%s)", pts.shape[0], p, "binary" if binary else "ascii")
    return hashlib.sha256(payload).hexdigest()


def _write_ply(fp: BinaryIO, pts: np.ndarray, *, binary: bool) -> None:
    vertex = np.empty(pts.shape[0], dtype=[(c, pts.dtype) for c in _XYZ])
    for j, c in enumerate(_XYZ):
        vertex[c] = pts[:, j]
    element = plyfile.PlyElement.describe(vertex, "vertex")
    # plyfile writes ASCII values with '%.18g': exact for float32 and float64.
    plyfile.PlyData([element], text=not binary, byte_order="<", comments=["units: m"]).write(fp)


def _write_pcd(fp: BinaryIO, pts: np.ndarray, *, binary: bool) -> None:
    pypcd4 = _pypcd4()
    cloud = pypcd4.PointCloud.from_points(pts, _XYZ, (pts.dtype,) * 3)
    if binary:
        cloud.save(fp, encoding=pypcd4.Encoding.BINARY)
        return
    # pypcd4's ASCII writer formats floats with '%.10f' (ten decimals), which loses
    # small and large values; write its header, then the values with round-trip
    # precision (9 significant digits for float32, 17 for float64, IEEE 754 §5.12.2).
    fp.write(cloud.metadata.compose_header(data=pypcd4.Encoding.ASCII).encode("ascii"))
    fmt = "%.9g" if pts.dtype == np.float32 else "%.17g"
    np.savetxt(fp, pts, fmt=fmt, delimiter=" ")
