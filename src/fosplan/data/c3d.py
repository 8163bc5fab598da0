"""MoCap runs from C3D files.

A C3D file (the format motion-capture systems export: Vicon, OptiTrack Motive,
Qualisys) holds labelled 3-D points per frame, each with a residual; a negative
residual marks an occluded point. :func:`import_c3d` turns one into a
:class:`~fosplan.data.mocap.MocapRun`:

- the **tool pose** comes from labelled tool markers, either three markers naming
  the tool origin and its +x and +y axes (:class:`AxisMarkers`) or three or more
  markers of a rigid body whose pose is fitted per frame by the Kabsch/SVD method
  against their layout (:class:`RigidBodyMarkers`);
- the **envelope markers** are every other point whose label matches a pattern
  (unlabelled points included); occluded ones are dropped frame by frame;
- the **inner object** and the **suction cup** are optional labelled points;
- velocities and accelerations are **derived** by central differences with a
  zero-phase Butterworth low-pass
  (:func:`fosplan.data.mocap.build.derive_tool_motion`);
- what a C3D file does not hold (masses, dimensions, factor levels) comes from a
  :class:`~fosplan.data.mocap.build.RunInfo`, usually a small JSON file
  (:func:`~fosplan.data.mocap.build.read_run_info`).

:func:`write_c3d` writes a run back to C3D (for round trips). The derivation, the
assembly and the run writer are :mod:`fosplan.data.mocap.build`'s, which
:mod:`fosplan.data.rosbag_import` shares. ``docs/import.md`` describes the options.
"""

from __future__ import annotations

import fnmatch
import io
import logging
import os
import struct
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np

from fosplan.core.checks import as_array
from fosplan.core.io import atomic_write, read_bounded_bytes
from fosplan.data.mocap import MocapRun
from fosplan.data.mocap.build import (
    LOWPASS_CUTOFF_HZ,
    RunInfo,
    assemble_run,
)
from fosplan.errors import FileFormatError, ValidationError

__all__ = [
    "C3D_UNITS",
    "MAX_C3D_BYTES",
    "MAX_POSE_GAP_S",
    "AxisMarkers",
    "C3DImport",
    "C3DPoints",
    "RigidBodyMarkers",
    "ToolPose",
    "fill_pose_gaps",
    "import_c3d",
    "read_c3d_points",
    "write_c3d",
]

logger = logging.getLogger(__name__)

#: Largest C3D file read, bytes: 512 MiB (10 minutes at 240 Hz of 200 points is
#: 144 000 frames x 200 points x 16 bytes = 461 MB).
MAX_C3D_BYTES: Final = 512 * 1024 * 1024
#: Metres per unit of the C3D ``POINT:UNITS`` values accepted (case-insensitive).
C3D_UNITS: Final = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: Longest run of frames without a tool pose that is bridged by interpolation, s
#: (0.1 s: 24 frames at 240 Hz; a longer occlusion of the tool is an error).
MAX_POSE_GAP_S: Final = 0.1
#: Distance of the axis markers from the tool origin in files :func:`write_c3d`
#: writes, m.
AXIS_MARKER_DISTANCE_M: Final = 0.1


# ----------------------------------------------------------------- tool pose


class ToolPose(NamedTuple):
    """A tool pose series: ``pos`` (N, 3) m, ``quat_xyzw`` (N, 4), ``valid`` (N,) bool.

    Frames where the pose could not be found (occluded markers) hold NaN and
    ``valid`` False; ``rms_m`` (N,) is the fit residual, m (NaN where not valid).
    """

    pos: np.ndarray
    quat_xyzw: np.ndarray
    valid: np.ndarray
    rms_m: np.ndarray


def _track(points: Mapping[str, np.ndarray], label: str, role: str) -> np.ndarray:
    if label not in points:
        raise ValidationError(f"{role} marker {label!r} is not among the labels "
                              f"{', '.join(sorted(points)) or '(none)'}", field=role)
    return points[label]


@dataclass(frozen=True)
class AxisMarkers:
    """Tool pose from three markers: the tool origin and points on its +x and +y axes.

    Per frame: origin = the ``origin`` marker, x = unit vector towards the ``x_axis``
    marker, y = the direction towards the ``y_axis`` marker made orthogonal to x
    (Gram-Schmidt), z = x × y. The markers need not sit at any particular distance.

    Parameters
    ----------
    origin, x_axis, y_axis : str
        Point labels (e.g. ``TOOL_O``, ``TOOL_X``, ``TOOL_Y``).
    """

    origin: str
    x_axis: str
    y_axis: str

    @property
    def labels(self) -> tuple[str, ...]:
        """The labels used."""
        return (self.origin, self.x_axis, self.y_axis)

    def pose(self, points: Mapping[str, np.ndarray]) -> ToolPose:
        """Fit the pose of every frame.

        Parameters
        ----------
        points : Mapping of str to ndarray, shape (N, 3)
            Point tracks by label, m; occluded frames NaN.

        Returns
        -------
        ToolPose
        """
        from scipy.spatial.transform import Rotation

        o = _track(points, self.origin, "tool origin")
        x = _track(points, self.x_axis, "tool x-axis") - o
        y = _track(points, self.y_axis, "tool y-axis") - o
        with np.errstate(invalid="ignore", divide="ignore"):
            ex = x / np.linalg.norm(x, axis=1, keepdims=True)
            yo = y - np.sum(y * ex, axis=1, keepdims=True) * ex
            ey = yo / np.linalg.norm(yo, axis=1, keepdims=True)
        ez = np.cross(ex, ey)
        valid = np.all(np.isfinite(np.c_[o, ex, ey]), axis=1)
        quat = np.full((o.shape[0], 4), np.nan)
        if valid.any():
            mats = np.stack([ex[valid], ey[valid], ez[valid]], axis=2)
            quat[valid] = Rotation.from_matrix(mats).as_quat()
        pos = np.where(valid[:, None], o, np.nan)
        return ToolPose(pos, quat, valid, np.where(valid, 0.0, np.nan))


def kabsch(layout: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rigid transform that best maps ``layout`` onto ``observed`` (least squares).

    The Kabsch/SVD solution: with centred point sets ``A`` (layout) and ``B``
    (observed), ``H = A^T B = U S V^T``, ``R = V diag(1, 1, det(V U^T)) U^T``, ``p =
    mean(B) - R mean(A)``.

    Parameters
    ----------
    layout : ndarray, shape (K, 3)
        Points in the body frame, m, ``K >= 3`` not collinear.
    observed : ndarray, shape (K, 3)
        The same points in the world frame, m.

    Returns
    -------
    rotation : ndarray, shape (3, 3)
        Body to world.
    position : ndarray, shape (3,)
        Body origin in the world, m.
    rms : float
        RMS distance of the fitted layout from the observations, m.
    """
    ca, cb = layout.mean(axis=0), observed.mean(axis=0)
    h = (layout - ca).T @ (observed - cb)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    pos = cb - rot @ ca
    resid = observed - (layout @ rot.T + pos)
    return rot, pos, float(np.sqrt(np.mean(np.sum(resid**2, axis=1))))


@dataclass(frozen=True)
class RigidBodyMarkers:
    """Tool pose from three or more markers of a rigid body, fitted per frame (Kabsch).

    Parameters
    ----------
    labels : tuple of str
        Point labels of the tool's markers, at least 3.
    layout_m : ndarray, shape (K, 3), optional
        The markers' coordinates in the tool frame, m, in the order of ``labels`` (a
        MoCap system's rigid-body definition). When omitted, the layout is taken from
        the first frame where all markers are visible: the tool frame is then parallel
        to the world frame at that frame, with its origin at the ``origin`` marker, or
        at the markers' centroid.
    origin : str, optional
        With no ``layout_m``: the marker placed at the tool origin.

    Notes
    -----
    A frame needs 3 visible, non-collinear markers of the set; the fit uses all
    visible ones.
    """

    labels: tuple[str, ...]
    layout_m: np.ndarray | None = None
    origin: str | None = None

    def __post_init__(self) -> None:
        labels = tuple(str(s) for s in self.labels)
        object.__setattr__(self, "labels", labels)
        if len(labels) < 3 or len(set(labels)) != len(labels):
            raise ValidationError(f"rigid-body tool markers {list(labels)}: need 3 or more "
                                  "distinct labels", field="tool_markers")
        if self.layout_m is not None:
            lay = as_array("layout_m", self.layout_m, (len(labels), 3), unit="m")
            object.__setattr__(self, "layout_m", lay)
        if self.origin is not None and self.origin not in labels:
            raise ValidationError(f"tool origin marker {self.origin!r} is not one of the "
                                  f"tool markers {', '.join(labels)}", field="tool_origin")

    def pose(self, points: Mapping[str, np.ndarray]) -> ToolPose:
        """Fit the pose of every frame (see :class:`AxisMarkers.pose`)."""
        from scipy.spatial.transform import Rotation

        tracks = np.stack([_track(points, s, "tool") for s in self.labels], axis=1)  # (N,K,3)
        n = tracks.shape[0]
        seen = np.all(np.isfinite(tracks), axis=2)
        layout = self.layout_m
        if layout is None:
            full = np.flatnonzero(seen.all(axis=1))
            if not full.size:
                raise ValidationError(f"no frame shows all tool markers {', '.join(self.labels)}"
                                      " at once; give their layout in the tool frame",
                                      field="tool_markers")
            first = tracks[full[0]]
            ref = first[self.labels.index(self.origin)] if self.origin else first.mean(axis=0)
            layout = first - ref
        pos = np.full((n, 3), np.nan)
        quat = np.full((n, 4), np.nan)
        rms = np.full(n, np.nan)
        valid = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(seen.sum(axis=1) >= 3):
            k = seen[i]
            lay = layout[k]
            if np.linalg.matrix_rank(lay - lay.mean(axis=0), tol=1e-6) < 2:
                continue  # collinear: the roll about their line is unknown
            rot, p, r = kabsch(lay, tracks[i, k])
            pos[i], quat[i], rms[i], valid[i] = p, Rotation.from_matrix(rot).as_quat(), r, True
        return ToolPose(pos, quat, valid, rms)


def fill_pose_gaps(t: np.ndarray, pose: ToolPose, *, max_gap_s: float = MAX_POSE_GAP_S,
                   what: str = "tool pose") -> tuple[np.ndarray, np.ndarray, int]:
    """Bridge frames without a pose: positions linearly, orientations by slerp.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Frame times, s.
    pose : ToolPose
        With ``valid`` False where the pose is missing.
    max_gap_s : float
        Longest gap bridged, s (measured between the valid frames around it).
    what : str
        For messages.

    Returns
    -------
    pos : ndarray, shape (N, 3)
    quat_xyzw : ndarray, shape (N, 4)
    filled : int
        Frames filled in.

    Raises
    ------
    ValidationError
        If the first or last frame has no pose, or a gap is longer than ``max_gap_s``
        (naming the frames and their times).
    """
    from scipy.spatial.transform import Rotation, Slerp

    ok = np.asarray(pose.valid, dtype=bool)
    n = ok.shape[0]
    if ok.all():
        return np.asarray(pose.pos), np.asarray(pose.quat_xyzw), 0
    good = np.flatnonzero(ok)
    if not good.size:
        raise ValidationError(f"no frame has a {what} (are the tool markers ever visible?)")
    if not ok[0] or not ok[-1]:
        i = 0 if not ok[0] else n - 1
        raise ValidationError(f"frame {i} (t = {t[i]:.4f} s) has no {what}: the markers are "
                              "occluded at the start or end of the recording; trim it")
    gaps = np.flatnonzero(np.diff(good) > 1)
    for g in gaps:
        a, b = good[g], good[g + 1]
        if t[b] - t[a] > max_gap_s:
            raise ValidationError(
                f"{what} missing in frames {a + 1}..{b - 1} (t = {t[a + 1]:.4f}.."
                f"{t[b - 1]:.4f} s): a gap of {t[b] - t[a]:.4g} s exceeds the bridged "
                f"maximum of {max_gap_s:g} s", field="max_gap_s")
    pos = np.asarray(pose.pos).copy()
    for j in range(3):
        pos[~ok, j] = np.interp(t[~ok], t[good], pos[good, j])
    slerp = Slerp(t[good], Rotation.from_quat(np.asarray(pose.quat_xyzw)[good]))
    quat = np.asarray(pose.quat_xyzw).copy()
    quat[~ok] = slerp(t[~ok]).as_quat()
    return pos, quat, int((~ok).sum())


# ----------------------------------------------------------------- C3D files


class C3DPoints(NamedTuple):
    """The points of a C3D file, in metres.

    Attributes
    ----------
    labels : tuple of str
        ``POINT:LABELS`` (stripped; may be empty or repeated for unlabelled points).
    xyz : ndarray, shape (N, P, 3)
        Positions, m; NaN where the residual is negative (occluded).
    residual : ndarray, shape (N, P)
        Residuals in the file's unit (negative: occluded).
    rate_hz : float
        ``POINT:RATE``, Hz.
    units : str
        ``POINT:UNITS`` as read.
    """

    labels: tuple[str, ...]
    xyz: np.ndarray
    residual: np.ndarray
    rate_hz: float
    units: str


def _units_scale(units: str, path: Path) -> float:
    key = units.strip().lower()
    if key not in C3D_UNITS:
        raise FileFormatError(path, f"POINT:UNITS = {units.strip()!r}; accepted: "
                              f"{', '.join(C3D_UNITS)}")
    return C3D_UNITS[key]


def read_c3d_points(path: str | os.PathLike[str]) -> C3DPoints:
    """Read every point of every frame of a C3D file, converted to metres.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.c3d`` file (Intel, DEC or MIPS; integer or float storage), at most
        :data:`MAX_C3D_BYTES`.

    Returns
    -------
    C3DPoints

    Raises
    ------
    FileFormatError
        If the file is missing, too large, not a C3D file, truncated, holds no point or
        frame, or its ``POINT:UNITS`` is not one of :data:`C3D_UNITS`.
    """
    import c3d

    p = Path(path)
    data = read_bounded_bytes(p, MAX_C3D_BYTES, "C3D")
    frames: list[np.ndarray] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            reader = c3d.Reader(io.BytesIO(data))
            labels = tuple(str(s).strip() for s in reader.point_labels)
            rate = float(reader.point_rate)
            units_param = reader.get("POINT:UNITS")
            units = units_param.string_value if units_param is not None else "mm"
            for _, pts, _analog in reader.read_frames(copy=True, check_nan=True):
                frames.append(pts)
        for w in caught:
            text = str(w.message)
            if "end of file" in text:
                raise FileFormatError(p, f"truncated C3D data: {' '.join(text.split())}")
            logger.debug("c3d: %s", text)
    except FileFormatError:
        raise
    # the c3d package checks the header's magic number with `assert`
    except (ValueError, KeyError, IndexError, struct.error, AttributeError, TypeError,
            AssertionError) as exc:
        raise FileFormatError(p, f"not a readable C3D file ({type(exc).__name__}: "
                              f"{' '.join(str(exc).split())[:200]})") from None
    if not frames:
        raise FileFormatError(p, "holds no frame")
    pts = np.stack(frames).astype(np.float64)
    if pts.shape[1] == 0:
        raise FileFormatError(p, "holds no point (POINT:USED = 0)")
    if len(labels) < pts.shape[1]:
        labels = labels + ("",) * (pts.shape[1] - len(labels))
    labels = labels[: pts.shape[1]]
    if not rate > 0:
        raise FileFormatError(p, f"POINT:RATE = {rate:g} Hz is not positive")
    scale = _units_scale(units, p)
    occluded = pts[:, :, 3] < 0
    xyz = pts[:, :, :3] * scale
    xyz[occluded] = np.nan
    logger.debug("read %s: %d frames, %d points at %g Hz (%s)", p, pts.shape[0], pts.shape[1],
                 rate, units.strip())
    return C3DPoints(labels, xyz, pts[:, :, 3], rate, units.strip())


@dataclass(frozen=True)
class C3DImport:
    """How the points of a C3D file map to a run.

    Parameters
    ----------
    tool : AxisMarkers or RigidBodyMarkers
        The tool markers and how its pose is found.
    envelope : str or tuple of str, default "*"
        Label pattern(s) (shell-style, case-insensitive, ``fnmatch``) of the envelope
        markers; points used for the tool, object or cup are excluded. ``"*"`` takes
        every other point, unlabelled ones included.
    object_label : str, optional
        Label of a marker on the inner object.
    cup_label : str, optional
        Label of a marker on the suction cup; its first visible position, carried
        with the tool, gives the cup at the first frame.
    cup_offset_m : tuple of 3 float, default (0, 0, 0)
        Without ``cup_label``: the cup's position in the tool frame, m.
    cutoff_hz : float or None, default LOWPASS_CUTOFF_HZ
        Low-pass of the derived velocities, Hz; None: unfiltered.
    max_gap_s : float, default MAX_POSE_GAP_S
        Longest tool occlusion bridged by interpolation, s.
    """

    tool: AxisMarkers | RigidBodyMarkers
    envelope: str | tuple[str, ...] = "*"
    object_label: str | None = None
    cup_label: str | None = None
    cup_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cutoff_hz: float | None = LOWPASS_CUTOFF_HZ
    max_gap_s: float = MAX_POSE_GAP_S

    @property
    def named(self) -> tuple[str, ...]:
        """Labels of the tool, object and cup markers."""
        return (*self.tool.labels, *(s for s in (self.object_label, self.cup_label) if s))

    def patterns(self) -> tuple[str, ...]:
        """The envelope patterns as a tuple."""
        return (self.envelope,) if isinstance(self.envelope, str) else tuple(self.envelope)


def _named_tracks(pts: C3DPoints, labels: Sequence[str], path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for s in labels:
        idx = [i for i, lab in enumerate(pts.labels) if lab == s]
        if not idx:
            have = ", ".join(repr(x) for x in sorted({lab for lab in pts.labels if lab}))
            raise FileFormatError(path, f"no point labelled {s!r}; the labels are {have}")
        if len(idx) > 1:
            raise FileFormatError(path, f"{len(idx)} points are labelled {s!r}; a named "
                                  "marker must be unique")
        out[s] = pts.xyz[:, idx[0]]
    return out


def import_c3d(path: str | os.PathLike[str], info: RunInfo, options: C3DImport) -> MocapRun:
    """Read a C3D file as a MoCap run.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.c3d`` file.
    info : RunInfo
        Name, masses, dimensions and levels of the run.
    options : C3DImport
        Marker labels and derivation settings.

    Returns
    -------
    MocapRun
        Frame times ``i / POINT:RATE`` from 0; the metadata key ``"import"`` records
        the file, labels, units, filled tool frames and the filter.

    Raises
    ------
    FileFormatError
        If the file cannot be read or a named marker is missing or repeated (the
        message lists the labels present).
    ValidationError
        If the tool pose is missing at the start, end or for longer than
        ``max_gap_s``, or the result is not a valid run.
    """
    p = Path(path)
    pts = read_c3d_points(p)
    tracks = _named_tracks(pts, options.named, p)
    n = pts.xyz.shape[0]
    t = np.arange(n) / pts.rate_hz
    try:
        pose = options.tool.pose(tracks)
    except ValidationError as exc:
        raise FileFormatError(p, str(exc)) from None
    pos, quat, filled = fill_pose_gaps(t, pose, max_gap_s=options.max_gap_s)
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_quat(quat)
    if options.cup_label:
        cup = tracks[options.cup_label]
        seen = np.flatnonzero(np.all(np.isfinite(cup), axis=1))
        if not seen.size:
            raise FileFormatError(p, f"the cup marker {options.cup_label!r} is never visible")
        k = int(seen[0])
        offset = rot[k].inv().apply(cup[k] - pos[k])
    else:
        offset = np.asarray(options.cup_offset_m, dtype=np.float64)
    cup0 = pos[0] + rot[0].apply(offset)
    obj = None
    obj_filled = 0
    if options.object_label:
        track = tracks[options.object_label]
        ok = np.all(np.isfinite(track), axis=1)
        ident = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        obj, _, obj_filled = fill_pose_gaps(t, ToolPose(track, ident, ok, np.zeros(n)),
                                            max_gap_s=options.max_gap_s, what="object marker")
    pats = tuple(s.upper() for s in options.patterns())
    named = set(options.named)
    cols = [i for i, lab in enumerate(pts.labels) if lab not in named
            and any(fnmatch.fnmatchcase(lab.upper(), pat) for pat in pats)]
    env = pts.xyz[:, cols]
    markers = [row[np.all(np.isfinite(row), axis=1)] for row in env]
    prov = {
        "format": "c3d", "file": p.name, "units": pts.units, "rate_hz": pts.rate_hz,
        "tool": type(options.tool).__name__, "tool_labels": list(options.tool.labels),
        "tool_frames_filled": filled, "object_label": options.object_label,
        "object_frames_filled": obj_filled, "cup_label": options.cup_label,
        "cup_offset_tool_m": [float(x) for x in offset],
        "envelope_patterns": list(options.patterns()), "envelope_points": len(cols),
    }
    run = assemble_run(info, t, pos, quat, markers, cup_pos0=cup0, object_pos=obj,
                       cutoff_hz=options.cutoff_hz, source=f"C3D file {p.name}",
                       provenance=prov)
    logger.info("imported %s: %d frames, %d envelope points, %d tool frames filled", p,
                run.n_frames, len(cols), filled)
    return run


#: Labels :func:`write_c3d` gives the tool, cup and object markers; envelope markers
#: are ``ENV001``, ``ENV002``...
WRITER_LABELS: Final = {"origin": "TOOL_O", "x_axis": "TOOL_X", "y_axis": "TOOL_Y",
                        "cup": "CUP", "object": "OBJECT", "envelope": "ENV"}


def write_c3d(run: MocapRun, path: str | os.PathLike[str], *, units: str = "mm",
              overwrite: bool = False) -> Path:
    """Write a run as a C3D file (float storage) with the ``c3d`` package, atomically.

    Points (:data:`WRITER_LABELS`): ``TOOL_O`` at the tool origin, ``TOOL_X`` and
    ``TOOL_Y`` :data:`AXIS_MARKER_DISTANCE_M` along the tool's +x and +y axes, ``CUP``
    carried with the tool at the cup's first-frame offset, ``OBJECT`` on the inner
    object, then as many ``ENV###`` slots as the most markers of a frame: frame ``i``
    fills the first ``K_i`` and marks the rest occluded (residual -1). Read it back
    with :func:`import_c3d` and ``AxisMarkers("TOOL_O", "TOOL_X", "TOOL_Y")``,
    ``envelope="ENV*"``, ``object_label="OBJECT"``, ``cup_label="CUP"``.

    Parameters
    ----------
    run : MocapRun
        The run; its frame rate becomes ``POINT:RATE`` (frame times are not stored:
        C3D frames are evenly spaced).
    path : str or os.PathLike
        Target ``.c3d`` file; its folder must exist.
    units : {"mm", "cm", "m"}, default "mm"
        ``POINT:UNITS``.
    overwrite : bool, default False
        Replace an existing file.

    Returns
    -------
    Path
    """
    import c3d

    p = Path(path)
    if units not in C3D_UNITS:
        raise ValidationError(f"units {units!r}; valid: {', '.join(C3D_UNITS)}", field="units")
    if p.exists() and not overwrite:
        raise FileFormatError(p, "exists; pass overwrite=True to replace it")
    if not p.parent.is_dir():
        raise FileFormatError(p, f"directory {p.parent} does not exist")
    scale = 1.0 / C3D_UNITS[units]
    rot = run.tool_rotation()
    n = run.n_frames
    cup_off = run.suction_cup_in_tool_frame()
    named = np.stack([
        run.tool_pos,
        run.tool_pos + rot.apply([AXIS_MARKER_DISTANCE_M, 0.0, 0.0]),
        run.tool_pos + rot.apply([0.0, AXIS_MARKER_DISTANCE_M, 0.0]),
        run.tool_pos + rot.apply(cup_off),
        run.object_pos,
    ], axis=1)
    counts = run.marker_counts
    slots = int(counts.max(initial=0))
    pts = np.zeros((n, 5 + slots, 5), dtype=np.float32)
    pts[:, :5, :3] = named * scale
    pts[:, 5:, 3] = -1.0
    for i in range(n):
        k = int(counts[i])
        pts[i, 5:5 + k, :3] = run.markers(i) * scale
        pts[i, 5:5 + k, 3] = 0.0
    w = WRITER_LABELS
    labels = [w["origin"], w["x_axis"], w["y_axis"], w["cup"], w["object"],
              *(f"{w['envelope']}{j + 1:03d}" for j in range(slots))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        writer = c3d.Writer(point_rate=float(run.frame_rate_hz), point_units=f"{units:<4}")
        writer.set_point_labels(labels)
        empty = np.zeros((0, 0), dtype=np.float32)
        writer.add_frames([(pts[i], empty) for i in range(n)])
        buf = io.BytesIO()
        writer.write(buf)
    with atomic_write(p, "wb") as fh:
        fh.write(buf.getvalue())
    logger.info("wrote %s: %d frames, %d points (%s)", p, n, len(labels), units)
    return p
