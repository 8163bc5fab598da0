"""One motion-capture recording: the value type :class:`MocapRun`."""

from __future__ import annotations

import logging
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fosplan.data.mocap.schema import ARRAY_KEYS, check_run_arrays, check_run_metadata
from fosplan.errors import ValidationError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = ["MocapRun"]

logger = logging.getLogger(__name__)


def _metadata_field(key: str, convert: Callable[[Any], Any], doc: str) -> property:
    """A read-only attribute of :class:`MocapRun`: ``convert(run.metadata[key])``.

    Parameters
    ----------
    key : str
        A key of :data:`~fosplan.data.mocap.schema.METADATA_KEYS`.
    convert : callable
        Type of the attribute (``float`` or ``str``).
    doc : str
        The attribute's docstring, with its unit.

    Returns
    -------
    property
    """

    def get(run: MocapRun) -> Any:
        return convert(run.metadata[key])

    return property(get, doc=doc)


@dataclass(frozen=True, eq=False, repr=False)
class MocapRun:
    """One motion-capture recording of a package carried by a suction tool.

    All arrays are validated on construction and stored read-only as float64
    (``marker_offsets`` as int64). World frame = the MoCap system's frame.

    Parameters
    ----------
    name : str
        Run name (the file stem, e.g. ``"HHMHL"``); must equal ``metadata["run"]``.
    t : ndarray, shape (N,)
        Frame times, s, strictly increasing, ``N >= 2``.
    tool_pos : ndarray, shape (N, 3)
        Suction tool origin in the world frame, m.
    tool_quat_xyzw : ndarray, shape (N, 4)
        Tool orientation (tool frame to world frame), quaternion in scalar-last
        order ``x, y, z, w`` as :meth:`scipy.spatial.transform.Rotation.from_quat`
        takes it. Norms must lie within :data:`QUAT_NORM_TOL` of 1; stored normalised.
    tool_vel : ndarray, shape (N, 6)
        Tool linear velocity, m/s, then angular velocity, rad/s, world frame.
    tool_acc : ndarray, shape (N, 6)
        Tool linear acceleration, m/s^2, then angular acceleration, rad/s^2, world frame.
    object_pos, object_vel, object_acc : ndarray, shape (N, 3)
        Position (m), velocity (m/s) and acceleration (m/s^2) of the rigid inner object,
        world frame.
    marker_xyz : ndarray, shape (M, 3)
        Envelope marker positions of all frames stacked, world frame, m. Markers are
        unlabelled and their number varies from frame to frame (occlusions).
    marker_offsets : ndarray, shape (N + 1,), integer
        Frame ``i`` owns ``marker_xyz[marker_offsets[i]:marker_offsets[i + 1]]``;
        non-decreasing from 0 to ``M``.
    suction_cup_pos0 : ndarray, shape (3,)
        Suction cup position at the first frame, world frame, m.
    metadata : Mapping
        Parsed ``NAME.json`` with the keys of :data:`METADATA_KEYS` (others are kept);
        stored as a read-only deep copy (objects as mappings, arrays as tuples).
    path : Path or None, default None
        The ``.npz`` file the run was read from, if any.

    Raises
    ------
    ShapeError
        If an array has the wrong shape (the message names the key and both shapes).
    ValidationError
        If a value is not finite, ``t`` is not strictly increasing, the offsets are
        not monotone from 0 to M, a quaternion is not of unit norm, or the metadata
        lack a key or disagree with the arrays.

    Notes
    -----
    The velocities and accelerations were differentiated and low-pass filtered by
    the publisher of the recordings; the positions are the measured quantities.
    """

    name: str
    t: np.ndarray
    tool_pos: np.ndarray
    tool_quat_xyzw: np.ndarray
    tool_vel: np.ndarray
    tool_acc: np.ndarray
    object_pos: np.ndarray
    object_vel: np.ndarray
    object_acc: np.ndarray
    marker_xyz: np.ndarray
    marker_offsets: np.ndarray
    suction_cup_pos0: np.ndarray
    metadata: Mapping[str, Any]
    path: Path | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValidationError(f"name = {self.name!r} is not a non-empty string")
        checked = check_run_arrays({k: getattr(self, k) for k in ARRAY_KEYS})
        for key, value in checked.items():
            object.__setattr__(self, key, value)
        object.__setattr__(self, "metadata", check_run_metadata(self.metadata, self.name, self.t))
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))

    def __repr__(self) -> str:
        return (
            f"MocapRun(name={self.name!r}, n_frames={self.n_frames}, "
            f"n_markers={self.n_markers}, duration_s={self.duration_s:.3f}, "
            f"frame_rate_hz={self.frame_rate_hz:g})"
        )

    # ---- sizes and time

    @property
    def n_frames(self) -> int:
        """Number of frames ``N``."""
        return int(self.t.shape[0])

    @property
    def n_markers(self) -> int:
        """Total number of marker observations ``M`` over all frames."""
        return int(self.marker_xyz.shape[0])

    @property
    def marker_counts(self) -> np.ndarray:
        """Markers seen in each frame, ndarray of int64, shape (N,) (read-only)."""
        counts = np.diff(self.marker_offsets)
        counts.setflags(write=False)
        return counts

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame, s."""
        return float(self.t[-1] - self.t[0])

    # ---- metadata

    frame_rate_hz = _metadata_field(
        "frame_rate_hz", float, "Nominal MoCap frame rate, Hz (checked against ``t`` to 1 %).")
    mass_kg = _metadata_field(
        "total_mass_kg", float, "Total package mass (envelope + inner object + weight), kg.")
    envelope_mass_kg = _metadata_field(
        "envelope_mass_kg", float, "Mass of the empty envelope, kg.")
    inner_object_mass_kg = _metadata_field(
        "inner_object_mass_kg", float, "Mass of the rigid inner object with its added weight, kg.")
    inner_object_diameter_m = _metadata_field(
        "inner_object_diameter_m", float, "Diameter of the inner disc, m.")
    source = _metadata_field(
        "source", str, "Where the recording comes from (repository, file, licence).")
    outcome = _metadata_field(
        "outcome", str, "Recorded outcome of the transport, e.g. ``\"success\"``.")

    @property
    def envelope_m(self) -> tuple[float, float]:
        """The envelope's two side lengths as published, m (``envelope_dims_m``).

        The metadata do not say which side lies along which tool axis.
        """
        a, b = self.metadata["envelope_dims_m"]
        return float(a), float(b)

    @property
    def levels(self) -> Mapping[str, str]:
        """Factor levels (``"low"``, ``"medium"``, ``"high"``) of the run.

        Keys: ``package_size``, ``object_size``, ``object_mass``, ``velocity``,
        ``final_orientation`` (read-only mapping).
        """
        return self.metadata["levels"]

    # ---- geometry

    def _frame(self, i: int) -> int:
        try:
            k = operator.index(i)
        except TypeError:
            raise ValidationError(f"frame index {i!r} is not an integer") from None
        n = self.n_frames
        if not -n <= k < n:
            raise ValidationError(
                f"frame index {k} is outside the valid range [{-n}, {n - 1}] of run {self.name!r}"
            )
        return k % n

    def tool_rotation(self) -> Rotation:
        """Tool orientation of every frame (tool frame to world frame).

        Returns
        -------
        scipy.spatial.transform.Rotation
            A stack of ``N`` rotations; ``R[i].apply(v_tool)`` expresses a tool-frame
            vector in the world frame.
        """
        from scipy.spatial.transform import Rotation

        return Rotation.from_quat(self.tool_quat_xyzw)

    def markers(self, i: int) -> np.ndarray:
        """Markers of frame ``i`` in the world frame.

        Parameters
        ----------
        i : int
            Frame index, ``-N <= i < N``.

        Returns
        -------
        ndarray, shape (K_i, 3)
            Marker positions, m (a read-only view; ``K_i`` may be 0).

        Raises
        ------
        ValidationError
            If ``i`` is not an integer in range.
        """
        k = self._frame(i)
        return self.marker_xyz[self.marker_offsets[k] : self.marker_offsets[k + 1]]

    def markers_in_tool_frame(self, i: int) -> np.ndarray:
        """Markers of frame ``i`` expressed in the tool frame of that frame.

        ``p_tool = R_i^-1 (p_world - tool_pos[i])``.

        Parameters
        ----------
        i : int
            Frame index, ``-N <= i < N``.

        Returns
        -------
        ndarray, shape (K_i, 3)
            Marker positions relative to the tool origin along the tool axes, m. In the
            published runs the envelope lies roughly in the tool x-z plane about 0.14 m
            below the tool origin along -y.
        """
        from scipy.spatial.transform import Rotation

        k = self._frame(i)
        rot = Rotation.from_quat(self.tool_quat_xyzw[k])
        return rot.inv().apply(self.markers(k) - self.tool_pos[k])

    def marker_frame_indices(self) -> np.ndarray:
        """Frame index of every row of ``marker_xyz``, ndarray of int64, shape (M,)."""
        return np.repeat(np.arange(self.n_frames, dtype=np.int64), self.marker_counts)

    def all_markers_in_tool_frame(self) -> np.ndarray:
        """Every marker of every frame in the tool frame of its own frame.

        Returns
        -------
        ndarray, shape (M, 3)
            Row ``r`` is ``marker_xyz[r]`` expressed as in :meth:`markers_in_tool_frame`
            for frame ``marker_frame_indices()[r]``, m.
        """
        idx = self.marker_frame_indices()
        rot = self.tool_rotation()[idx]
        return rot.inv().apply(self.marker_xyz - self.tool_pos[idx])

    def suction_cup_in_tool_frame(self) -> np.ndarray:
        """Suction cup position at the first frame expressed in the tool frame, m.

        Returns
        -------
        ndarray, shape (3,)
            ``R_0^-1 (suction_cup_pos0 - tool_pos[0])``; the cup is rigidly mounted,
            so this is the cup's fixed offset from the tool origin.
        """
        from scipy.spatial.transform import Rotation

        rot = Rotation.from_quat(self.tool_quat_xyzw[0])
        return rot.inv().apply(self.suction_cup_pos0 - self.tool_pos[0])

