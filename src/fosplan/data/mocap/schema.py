"""The MoCap run format: required arrays and metadata keys, and their validation.

A run is arrays over ``N`` frames (:data:`ARRAY_KEYS`) and a metadata object
(:data:`METADATA_KEYS`); ``docs/data-format.md`` describes both field by field.
:func:`check_run_arrays` and :func:`check_run_metadata` validate them and return
read-only copies; :class:`~fosplan.data.mocap.run.MocapRun` and
:func:`~fosplan.data.mocap.files.read_mocap_run` both go through them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

import numpy as np

from fosplan.core.checks import as_array, check_positive
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "ARRAY_KEYS",
    "FRAME_RATE_RTOL",
    "MASS_ATOL_KG",
    "METADATA_KEYS",
    "QUAT_NORM_TOL",
    "check_run_arrays",
    "check_run_metadata",
]

logger = logging.getLogger(__name__)

#: Largest accepted deviation of a stored quaternion's norm from 1 before it is
#: normalised. Stored quaternions of real runs deviate by < 1e-6 (rounding); a
#: deviation of 1e-3 already means a corrupted or non-rotation quaternion.
QUAT_NORM_TOL: Final = 1e-3

#: Relative tolerance between ``frame_rate_hz`` and the median time step of ``t``.
FRAME_RATE_RTOL: Final = 0.01

#: Tolerance of the mass balance total = envelope + inner object, kg (masses are
#: stored to the milligram).
MASS_ATOL_KG: Final = 1e-6

# key -> (trailing shape, unit); the leading axis of every per-frame array is N.
_PER_FRAME: Final[dict[str, tuple[tuple[int, ...], str]]] = {
    "t": ((), "s"),
    "tool_pos": ((3,), "m"),
    "tool_quat_xyzw": ((4,), ""),
    "tool_vel": ((6,), "m/s | rad/s"),
    "tool_acc": ((6,), "m/s^2 | rad/s^2"),
    "object_pos": ((3,), "m"),
    "object_vel": ((3,), "m/s"),
    "object_acc": ((3,), "m/s^2"),
}
_OTHER: Final = ("marker_xyz", "marker_offsets", "suction_cup_pos0")
#: Arrays every ``NAME.npz`` must hold (extra arrays are ignored).
ARRAY_KEYS: Final[tuple[str, ...]] = (*_PER_FRAME, *_OTHER)

_LEVEL_FACTORS: Final = (
    "package_size",
    "object_size",
    "object_mass",
    "velocity",
    "final_orientation",
)
_LEVEL_VALUES: Final = ("low", "medium", "high")
#: Keys every ``NAME.json`` must hold (extra keys are kept in ``MocapRun.metadata``).
METADATA_KEYS: Final[tuple[str, ...]] = (
    "run",
    "source",
    "frame_rate_hz",
    "n_frames",
    "duration_s",
    "total_mass_kg",
    "envelope_mass_kg",
    "inner_object_mass_kg",
    "envelope_dims_m",
    "inner_object",
    "inner_object_diameter_m",
    "levels",
    "outcome",
)


def check_run_arrays(arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Validate the arrays of a run; return read-only copies (quaternions normalised).

    Parameters
    ----------
    arrays : Mapping
        At least the keys of :data:`ARRAY_KEYS` (others are ignored); shapes and units
        as documented on :class:`~fosplan.data.mocap.run.MocapRun`.

    Returns
    -------
    dict of str to ndarray
        One read-only float64 array per key of :data:`ARRAY_KEYS` (``marker_offsets``
        int64), ``tool_quat_xyzw`` normalised to unit norm.

    Raises
    ------
    ShapeError
        If an array has the wrong shape; the message starts with the key.
    ValidationError
        If a value is not finite, ``t`` is not strictly increasing, a quaternion is
        not of unit norm or the marker offsets are not monotone from 0 to M.
    """
    t = as_array("t", arrays["t"], (None,), unit="s")
    n = t.shape[0]
    if n < 2:
        raise ShapeError(f"t has {n} frame(s); a recording needs at least 2")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        raise ValidationError(
            f"t is not strictly increasing: t[{i + 1}] = {t[i + 1]:.9g} s follows "
            f"t[{i}] = {t[i]:.9g} s"
        )
    out: dict[str, np.ndarray] = {"t": t}
    for key, (tail, unit) in _PER_FRAME.items():
        if key != "t":
            out[key] = as_array(key, arrays[key], (n, *tail), unit=unit)

    q = out["tool_quat_xyzw"]
    norms = np.linalg.norm(q, axis=1)
    off = np.flatnonzero(np.abs(norms - 1.0) > QUAT_NORM_TOL)
    if off.size:
        i = int(off[0])
        raise ValidationError(
            f"tool_quat_xyzw[{i}] has norm {norms[i]:.6g}; a unit quaternion is expected "
            f"(tolerance {QUAT_NORM_TOL:g})"
        )
    q = q / norms[:, None]
    q.setflags(write=False)
    out["tool_quat_xyzw"] = q

    xyz = as_array("marker_xyz", arrays["marker_xyz"], (None, 3), unit="m")
    out["marker_xyz"] = xyz
    out["marker_offsets"] = _check_offsets(arrays["marker_offsets"], n, xyz.shape[0])
    out["suction_cup_pos0"] = as_array(
        "suction_cup_pos0", arrays["suction_cup_pos0"], (3,), unit="m"
    )
    return out


def _check_offsets(value: Any, n: int, m: int) -> np.ndarray:
    """Validate marker_offsets: N + 1 integers from 0 to M, non-decreasing."""
    a = np.asarray(value)
    if a.dtype.kind not in "iu":
        raise ValidationError(f"marker_offsets has dtype {a.dtype}, expected an integer type")
    if a.shape != (n + 1,):
        raise ShapeError.expected("marker_offsets", a.shape, f"({n + 1},) = (N + 1,)")
    if a[0] != 0:
        raise ValidationError(f"marker_offsets[0] = {a[0]}, expected 0")
    if a[-1] != m:
        raise ValidationError(
            f"marker_offsets[{n}] = {a[-1]}, expected {m} (the number of rows of marker_xyz)"
        )
    dec = np.flatnonzero(np.diff(a) < 0)
    if dec.size:
        i = int(dec[0])
        raise ValidationError(
            f"marker_offsets is not monotone: marker_offsets[{i + 1}] = {a[i + 1]} < "
            f"marker_offsets[{i}] = {a[i]}"
        )
    out = a.astype(np.int64, copy=True)
    out.setflags(write=False)
    return out


def _freeze(value: Any) -> Any:
    """Deep read-only copy of parsed JSON: dicts become mapping proxies, lists tuples."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): _freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _number(meta: Mapping[str, Any], key: str, unit: str) -> float:
    """``meta[key]`` checked to be a positive finite number in ``unit``."""
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValidationError(f"{key} = {v!r} is not a number ({unit})")
    return check_positive(key, v, unit=unit)


def _string(meta: Mapping[str, Any], key: str) -> str:
    """``meta[key]`` checked to be a non-empty string."""
    v = meta[key]
    if not isinstance(v, str) or not v.strip():
        raise ValidationError(f"{key} = {v!r} is not a non-empty string")
    return v


def check_run_metadata(meta: Any, name: str, t: np.ndarray) -> Mapping[str, Any]:
    """Validate run metadata against the arrays; return a read-only deep copy.

    Parameters
    ----------
    meta : Any
        Parsed ``NAME.json``: an object with the keys of :data:`METADATA_KEYS`.
    name : str
        The run name; must equal ``meta["run"]``.
    t : ndarray, shape (N,)
        Validated frame times, s: the frame count, rate and duration are checked
        against them.

    Returns
    -------
    Mapping
        A read-only deep copy (objects as mappings, arrays as tuples).

    Raises
    ------
    ValidationError
        If a key is missing or a value disagrees with its type, range or the arrays;
        the message starts with the key.
    """
    if not isinstance(meta, Mapping):
        raise ValidationError(f"metadata is a {type(meta).__name__}, expected a JSON object")
    missing = [k for k in METADATA_KEYS if k not in meta]
    if missing:
        raise ValidationError(
            f"metadata lacks key{'s' if len(missing) > 1 else ''} "
            f"{', '.join(repr(k) for k in missing)}"
        )
    run = _string(meta, "run")
    if run != name:
        raise ValidationError(f"run = {run!r} does not match the run name {name!r}")
    for key in ("source", "inner_object", "outcome"):
        _string(meta, key)

    n = t.shape[0]
    n_frames = meta["n_frames"]
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames != n:
        raise ValidationError(f"n_frames = {n_frames!r}, but the arrays hold {n} frames")

    rate = _number(meta, "frame_rate_hz", "Hz")
    step = float(np.median(np.diff(t)))
    if not math.isclose(rate * step, 1.0, rel_tol=FRAME_RATE_RTOL):
        raise ValidationError(
            f"frame_rate_hz = {rate:g} Hz disagrees with t (median step {step:.6g} s, i.e. "
            f"{1.0 / step:.6g} Hz; tolerance {FRAME_RATE_RTOL:.0%})"
        )
    duration = _number(meta, "duration_s", "s")
    span = float(t[-1] - t[0])
    if abs(duration - span) > 0.5 / rate:
        raise ValidationError(
            f"duration_s = {duration:.9g} s, but t spans {span:.9g} s (tolerance half a frame)"
        )

    total = _number(meta, "total_mass_kg", "kg")
    env = _number(meta, "envelope_mass_kg", "kg")
    inner = _number(meta, "inner_object_mass_kg", "kg")
    if abs(total - (env + inner)) > MASS_ATOL_KG:
        raise ValidationError(
            f"total_mass_kg = {total:g} kg differs from envelope_mass_kg + "
            f"inner_object_mass_kg = {env + inner:g} kg"
        )
    _number(meta, "inner_object_diameter_m", "m")

    dims = meta["envelope_dims_m"]
    if not isinstance(dims, list | tuple) or len(dims) != 2:
        raise ValidationError(f"envelope_dims_m = {dims!r}, expected two side lengths in m")
    for j, d in enumerate(dims):
        _number({f"envelope_dims_m[{j}]": d}, f"envelope_dims_m[{j}]", "m")

    levels = meta["levels"]
    if not isinstance(levels, Mapping):
        raise ValidationError(f"levels = {levels!r}, expected an object")
    for factor in _LEVEL_FACTORS:
        if factor not in levels:
            raise ValidationError(
                f"levels lacks factor {factor!r} (expected {', '.join(_LEVEL_FACTORS)})"
            )
        if levels[factor] not in _LEVEL_VALUES:
            raise ValidationError(
                f"levels.{factor} = {levels[factor]!r}, expected one of {', '.join(_LEVEL_VALUES)}"
            )
    return _freeze(meta)
