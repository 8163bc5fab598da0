"""Building a MoCap run from recorded tracks: what every recording importer shares.

An importer (:mod:`fosplan.data.c3d`, :mod:`fosplan.data.rosbag_import`) finds the tool
pose, the envelope markers and the optional object and cup tracks in its format; this
module turns them into a validated :class:`~fosplan.data.mocap.MocapRun`:

- :class:`RunInfo` (:func:`read_run_info`): what a recording does not hold (masses,
  dimensions, factor levels), usually a small JSON file;
- :func:`derive_tool_motion` and :func:`derive_point_motion`: velocities and
  accelerations by central differences with a zero-phase Butterworth low-pass
  (:data:`LOWPASS_CUTOFF_HZ`, :data:`LOWPASS_ORDER`);
- :func:`assemble_run`: the arrays and metadata, checked by
  :mod:`fosplan.data.mocap.schema`;
- :func:`write_mocap_run`: ``NAME.npz`` + ``NAME.json`` (and side files), atomically.
"""

from __future__ import annotations

import io
import json
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from fosplan.core.checks import as_array
from fosplan.core.io import MAX_JSON_BYTES, atomic_write, read_json_file
from fosplan.data.mocap.run import MocapRun
from fosplan.data.mocap.schema import METADATA_KEYS, check_run_arrays, check_run_metadata
from fosplan.data.pointcloud import write_point_cloud
from fosplan.errors import FileFormatError, ShapeError, ValidationError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = [
    "LOWPASS_CUTOFF_HZ",
    "LOWPASS_ORDER",
    "RunInfo",
    "assemble_run",
    "continuous_quaternions",
    "derive_point_motion",
    "derive_tool_motion",
    "read_run_info",
    "write_mocap_run",
]

logger = logging.getLogger(__name__)

#: Cut-off of the zero-phase Butterworth low-pass applied to the differentiated
#: velocities, Hz. With :data:`LOWPASS_ORDER` 3 it reproduces the published runs'
#: tool acceleration (``mocap-rros``, 240 Hz) to 0.007 m/s^2 RMS on HHHHH, whose
#: acceleration has 0.73 m/s^2 RMS (measured by benchmarks/import_roundtrip.py).
LOWPASS_CUTOFF_HZ: Final = 25.0
#: Order of that Butterworth filter (applied forwards and backwards: effective order 6,
#: no phase lag).
LOWPASS_ORDER: Final = 3


# ----------------------------------------------------------------- run metadata

_INFO_FIELDS: Final = ("name", "envelope_mass_kg", "inner_object_mass_kg", "envelope_dims_m",
                       "inner_object_diameter_m", "levels", "inner_object", "source", "outcome")


@dataclass(frozen=True)
class RunInfo:
    """What a recording does not hold: the run's name, masses, dimensions and levels.

    Parameters
    ----------
    name : str
        Run name, the stem of ``NAME.npz`` / ``NAME.json``; letters, digits, ``_.-``.
    envelope_mass_kg, inner_object_mass_kg : float
        Mass of the empty envelope and of the inner object with its weight, kg (the
        total is their sum).
    envelope_dims_m : tuple of 2 float
        The envelope's side lengths, m.
    inner_object_diameter_m : float
        Diameter of the inner object, m.
    levels : Mapping
        Factor levels (``low``/``medium``/``high``) of ``package_size``,
        ``object_size``, ``object_mass``, ``velocity``, ``final_orientation``.
    inner_object : str
        Description of the inner object.
    source : str
        Origin of the recording (filled with the imported file when empty).
    outcome : str
        Outcome of the transport (``"success"``, ``"drop"``).
    extra : Mapping
        Further metadata keys kept in ``NAME.json``.
    """

    name: str
    envelope_mass_kg: float
    inner_object_mass_kg: float
    envelope_dims_m: tuple[float, float]
    inner_object_diameter_m: float
    levels: Mapping[str, str]
    inner_object: str = "rigid inner object"
    source: str = ""
    outcome: str = "success"
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        name = self.name
        ok = isinstance(name, str) and name and not name.startswith(".") and all(
            c.isalnum() or c in "_.-" for c in name)
        if not ok:
            raise ValidationError(f"run name {name!r}: use letters, digits, '_', '.', '-' "
                                  "(not starting with '.')", field="name")
        clash = sorted(set(self.extra) & set(METADATA_KEYS))
        if clash:
            raise ValidationError(f"extra metadata repeats the key(s) {', '.join(clash)}",
                                  field="extra")

    @classmethod
    def from_mapping(cls, doc: Mapping[str, Any], *, name: str | None = None) -> RunInfo:
        """Build from a parsed JSON object; ``name`` (or ``doc["run"]``) names the run.

        Keys of :data:`~fosplan.data.mocap.METADATA_KEYS` derived from the recording
        (``frame_rate_hz``, ``n_frames``, ``duration_s``, ``total_mass_kg``) are
        ignored; other unknown keys are kept as :attr:`extra`.

        Raises
        ------
        ValidationError
            If a required key is missing (the message lists them).
        """
        if not isinstance(doc, Mapping):
            raise ValidationError(f"run information is a {type(doc).__name__}, expected an "
                                  "object")
        d = dict(doc)
        if "run" in d:
            d.setdefault("name", d.pop("run"))
        if name is not None:
            d["name"] = name
        required = ("name", "envelope_mass_kg", "inner_object_mass_kg", "envelope_dims_m",
                    "inner_object_diameter_m", "levels")
        missing = [k for k in required if k not in d]
        if missing:
            raise ValidationError(f"run information lacks {', '.join(missing)} (masses in kg, "
                                  "dimensions in m; see docs/import.md)", field=missing[0])
        derived = {"frame_rate_hz", "n_frames", "duration_s", "total_mass_kg"}
        kwargs = {k: d[k] for k in _INFO_FIELDS if k in d}
        extra = {k: v for k, v in d.items() if k not in _INFO_FIELDS and k not in derived}
        dims = kwargs["envelope_dims_m"]
        if isinstance(dims, list | tuple):
            kwargs["envelope_dims_m"] = tuple(dims)
        return cls(**kwargs, extra=extra)

    def metadata(self, t: np.ndarray, rate_hz: float, source: str) -> dict[str, Any]:
        """The ``NAME.json`` object of a run with frame times ``t`` (s) at ``rate_hz``."""
        env, inner = self.envelope_mass_kg, self.inner_object_mass_kg
        total = round(float(env) + float(inner), 9) if _is_number(env) and _is_number(
            inner) else env
        return {
            "run": self.name,
            "source": self.source or source,
            "frame_rate_hz": float(rate_hz),
            "n_frames": int(t.shape[0]),
            "duration_s": float(t[-1] - t[0]),
            "total_mass_kg": total,
            "envelope_mass_kg": env,
            "inner_object_mass_kg": inner,
            "envelope_dims_m": list(self.envelope_dims_m),
            "inner_object": self.inner_object,
            "inner_object_diameter_m": self.inner_object_diameter_m,
            "levels": dict(self.levels),
            "outcome": self.outcome,
            **dict(self.extra),
        }


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def read_run_info(path: str | os.PathLike[str], *, name: str | None = None) -> RunInfo:
    """Read a :class:`RunInfo` from a JSON file (strict JSON, at most 1 MiB).

    Parameters
    ----------
    path : str or os.PathLike
        A JSON object with the keys of :meth:`RunInfo.from_mapping`; an existing run's
        ``NAME.json`` works too.
    name : str, optional
        Run name, overriding the file's ``run`` / ``name``.

    Raises
    ------
    FileFormatError
        If the file is missing, not strict JSON or lacks a key (naming the file).
    """
    doc = read_json_file(path, max_bytes=MAX_JSON_BYTES, what="run information")
    try:
        return RunInfo.from_mapping(doc, name=name)
    except (ValidationError, TypeError) as exc:
        raise FileFormatError(path, str(exc)) from None


# ----------------------------------------------------------------- derivatives


def _lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float | None) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``x`` (N, k) along axis 0; None: unfiltered."""
    if cutoff_hz is None:
        return x
    nyquist = 0.5 * rate_hz
    if not 0.0 < cutoff_hz < nyquist:
        raise ValidationError.out_of_range("cutoff_hz", cutoff_hz, lower=0.0, upper=nyquist,
                                           unit="Hz")
    from scipy.signal import butter, filtfilt

    b, a = butter(LOWPASS_ORDER, cutoff_hz / nyquist)
    n = x.shape[0]
    pad = min(3 * max(len(a), len(b)), n - 1)
    return filtfilt(b, a, x, axis=0, padlen=pad)


def _rate(t: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t)))


def derive_point_motion(t: np.ndarray, pos: np.ndarray, *,
                        cutoff_hz: float | None = LOWPASS_CUTOFF_HZ
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of a point from its positions.

    ``v = lowpass(dp/dt)``, ``a = dv/dt``: central differences (second order,
    :func:`numpy.gradient` with the actual times; one-sided at the ends), the
    low-pass a zero-phase Butterworth of order :data:`LOWPASS_ORDER` designed for the
    median frame rate.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Frame times, s, strictly increasing, ``N >= 2``.
    pos : ndarray, shape (N, 3)
        Positions, m.
    cutoff_hz : float or None, default LOWPASS_CUTOFF_HZ
        Cut-off of the low-pass, Hz, below the Nyquist frequency; None: no filter.

    Returns
    -------
    vel : ndarray, shape (N, 3)
        m/s.
    acc : ndarray, shape (N, 3)
        m/s^2.
    """
    tt = as_array("t", t, (None,), unit="s")
    p = as_array("pos", pos, (tt.shape[0], 3), unit="m")
    vel = _lowpass(np.gradient(p, tt, axis=0), _rate(tt), cutoff_hz)
    return vel, np.gradient(vel, tt, axis=0)


def _world_angular_velocity(t: np.ndarray, rot: Rotation) -> np.ndarray:
    """ω (world frame, rad/s) by central differences of the rotations: rotvec(R+ R-^-1)/Δt."""
    n = t.shape[0]
    lo = np.r_[0, np.arange(n - 2), n - 2]
    hi = np.r_[1, np.arange(2, n), n - 1]
    return (rot[hi] * rot[lo].inv()).as_rotvec() / (t[hi] - t[lo])[:, None]


def derive_tool_motion(t: np.ndarray, pos: np.ndarray, quat_xyzw: np.ndarray, *,
                       cutoff_hz: float | None = LOWPASS_CUTOFF_HZ
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Tool twist and its derivative from a pose series (world frame).

    Linear part as :func:`derive_point_motion`; angular velocity from central
    differences of the orientations (``ω_i = rotvec(R_{i+1} R_{i-1}^T) / (t_{i+1} -
    t_{i-1})``, exact for a constant rate), low-passed the same way, then
    differentiated for the angular acceleration.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Frame times, s.
    pos : ndarray, shape (N, 3)
        Tool origin, m.
    quat_xyzw : ndarray, shape (N, 4)
        Tool orientation (tool to world), scalar-last.
    cutoff_hz : float or None
        As for :func:`derive_point_motion`.

    Returns
    -------
    vel : ndarray, shape (N, 6)
        m/s then rad/s.
    acc : ndarray, shape (N, 6)
        m/s^2 then rad/s^2.
    """
    from scipy.spatial.transform import Rotation

    tt = as_array("t", t, (None,), unit="s")
    v, a = derive_point_motion(tt, pos, cutoff_hz=cutoff_hz)
    q = as_array("quat_xyzw", quat_xyzw, (tt.shape[0], 4))
    omega = _lowpass(_world_angular_velocity(tt, Rotation.from_quat(q)), _rate(tt), cutoff_hz)
    return np.c_[v, omega], np.c_[a, np.gradient(omega, tt, axis=0)]


def continuous_quaternions(quat_xyzw: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere (q ~ -q)."""
    q = np.array(quat_xyzw, dtype=np.float64)
    flip = np.sum(q[1:] * q[:-1], axis=1) < 0
    sign = np.r_[1.0, np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)]
    return q * sign[:, None]


# ----------------------------------------------------------------- assembling a run


def assemble_run(info: RunInfo, t: np.ndarray, tool_pos: np.ndarray, tool_quat: np.ndarray,
                 markers: Sequence[np.ndarray], *, cup_pos0: np.ndarray,
                 object_pos: np.ndarray | None = None,
                 cutoff_hz: float | None = LOWPASS_CUTOFF_HZ, source: str,
                 provenance: Mapping[str, Any] | None = None) -> MocapRun:
    """Derive the motion and build a validated run from measured poses and markers.

    Parameters
    ----------
    info : RunInfo
        Name and metadata not in the recording.
    t : ndarray, shape (N,)
        Frame times, s (shifted to start at 0).
    tool_pos : ndarray, shape (N, 3)
        Tool origin, world frame, m.
    tool_quat : ndarray, shape (N, 4)
        Tool orientation (tool to world), ``x, y, z, w``.
    markers : sequence of ndarray, shape (K_i, 3)
        Envelope markers of each frame, world frame, m (``K_i`` may be 0).
    cup_pos0 : ndarray, shape (3,)
        Suction cup at the first frame, world frame, m.
    object_pos : ndarray, shape (N, 3), optional
        Inner object, world frame, m; None: the suction cup's path (the cup carried
        rigidly by the tool) stands in, recorded in the provenance.
    cutoff_hz : float or None
        Low-pass of the derivatives, Hz (:func:`derive_point_motion`).
    source : str
        ``source`` of the metadata when ``info.source`` is empty.
    provenance : Mapping, optional
        Stored as the metadata key ``"import"`` (what was derived and how).

    Returns
    -------
    MocapRun
        Validated by :func:`~fosplan.data.mocap.schema.check_run_arrays` and
        :func:`~fosplan.data.mocap.schema.check_run_metadata`.
    """
    from scipy.spatial.transform import Rotation

    t = as_array("t", t, (None,), unit="s")
    t = t - t[0]
    n = t.shape[0]
    if n < 2:
        raise ShapeError(f"the recording has {n} frame(s); a run needs at least 2")
    q = continuous_quaternions(as_array("tool_quat_xyzw", tool_quat, (n, 4)))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pos = as_array("tool_pos", tool_pos, (n, 3), unit="m")
    tool_vel, tool_acc = derive_tool_motion(t, pos, q, cutoff_hz=cutoff_hz)
    cup0 = as_array("suction_cup_pos0", cup_pos0, (3,), unit="m")
    prov = dict(provenance or {})
    if object_pos is None:
        offset = Rotation.from_quat(q[0]).inv().apply(cup0 - pos[0])
        obj = pos + Rotation.from_quat(q).apply(offset)
        prov["object"] = "no object track: the suction cup's path stands in"
    else:
        obj = as_array("object_pos", object_pos, (n, 3), unit="m")
    obj_vel, obj_acc = derive_point_motion(t, obj, cutoff_hz=cutoff_hz)
    if len(markers) != n:
        raise ShapeError(f"markers are given for {len(markers)} frames, the run has {n}")
    counts = np.array([np.shape(m)[0] for m in markers], dtype=np.int64)
    xyz = (np.concatenate([np.asarray(m, dtype=np.float64).reshape(-1, 3) for m in markers])
           if counts.sum() else np.zeros((0, 3)))
    arrays = {
        "t": t, "tool_pos": pos, "tool_quat_xyzw": q, "tool_vel": tool_vel,
        "tool_acc": tool_acc, "object_pos": obj, "object_vel": obj_vel, "object_acc": obj_acc,
        "marker_xyz": xyz, "marker_offsets": np.r_[0, np.cumsum(counts)].astype(np.int64),
        "suction_cup_pos0": cup0,
    }
    checked = check_run_arrays(arrays)
    prov.setdefault("lowpass", None if cutoff_hz is None else {
        "kind": "butterworth, zero phase (filtfilt)", "order": LOWPASS_ORDER,
        "cutoff_hz": float(cutoff_hz)})
    meta = info.metadata(checked["t"], _rate(checked["t"]), source)
    meta["import"] = prov
    frozen = check_run_metadata(json.loads(json.dumps(meta)), info.name, checked["t"])
    return MocapRun(name=info.name, **checked, metadata=frozen)


def _plain(value: Any) -> Any:
    """A read-only metadata copy (mapping proxies, tuples) as plain JSON values."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def write_mocap_run(run: MocapRun, directory: str | os.PathLike[str], *,
                    overwrite: bool = False, extra_arrays: Mapping[str, np.ndarray] | None = None,
                    point_clouds: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write ``run`` as ``DIR/NAME.npz`` + ``DIR/NAME.json`` (and side files), atomically.

    Every file is written to a temporary file and renamed into place; the side files
    go first, then ``NAME.json``, then ``NAME.npz``, so a directory listing
    (:func:`~fosplan.data.mocap.list_mocap_runs` looks for ``.npz``) only shows the run
    once all its files are complete.

    Parameters
    ----------
    run : MocapRun
        A validated run.
    directory : str or os.PathLike
        Folder of runs; created (with its parents) if missing.
    overwrite : bool, default False
        Replace existing files of the run.
    extra_arrays : Mapping, optional
        Further arrays stored in ``NAME.npz`` (readers ignore them).
    point_clouds : Mapping of str to ndarray, shape (K, 3), optional
        Side point clouds by file name (e.g. ``NAME.pickup.ply``), m, written beside
        the run with :func:`~fosplan.data.pointcloud.write_point_cloud`.

    Returns
    -------
    Path
        ``DIR/NAME.npz``.

    Raises
    ------
    FileFormatError
        If a file of the run exists and ``overwrite`` is false, or ``directory`` is a
        file.
    """
    from fosplan.data.mocap.schema import ARRAY_KEYS

    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise FileFormatError(d, "is not a directory (the folder of runs to write into)")
    npz, js = d / f"{run.name}.npz", d / f"{run.name}.json"
    sides = {d / k: v for k, v in (point_clouds or {}).items()}
    for f in (npz, js, *sides):
        if f.exists() and not overwrite:
            raise FileFormatError(f, "exists; pass --overwrite (overwrite=True) to replace it")
    d.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(getattr(run, k)) for k in ARRAY_KEYS}
    for k, v in (extra_arrays or {}).items():
        if k in arrays:
            raise ValidationError(f"extra array {k!r} would replace a run array")
        arrays[k] = np.asarray(v)
    buf = io.BytesIO()
    np.savez_compressed(buf, allow_pickle=False, **arrays)
    for f, cloud in sides.items():
        write_point_cloud(f, cloud)
    with atomic_write(js, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(_plain(run.metadata), indent=2) + "\n")
    with atomic_write(npz, "wb") as fh:
        fh.write(buf.getvalue())
    logger.info("wrote run %s (%d frames, %d markers) to %s", run.name, run.n_frames,
                run.n_markers, d)
    return npz
