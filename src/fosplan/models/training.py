"""Training samples for Models 1 and 2, built from recordings.

A :class:`~fosplan.data.Recording` (a real cell's or the virtual testbed's) holds the
MoCap curvature of the four edges, the TCP motion at the same frames and the package
observation. This module turns a set of them into

* quasi-static samples (θ^s(0), Δα, θ) for Model 1 (:func:`static_samples`), and
* rows (X, U, A) for Model 2 (:func:`amplitude_rows`): one row per kept frame and
  edge, X = [m, θ_j(0), l_j] and U the n waypoints of the TCP motion (Eq. 4), A the
  Hilbert envelope of θ_j − θ_j^s with θ_j^s from a fitted Model 1 (Eq. 3).

Memory stays bounded on a whole campaign because rows are built one recording at a
time and only every ``stride``-th frame is kept: the envelope is computed at the full
frame rate first, then subsampled (consecutive frames at 240 Hz are nearly identical,
so a stride of 6, i.e. 40 Hz, loses little). A 700-experiment campaign of 3-s
recordings gives about 200,000 rows of 98 values, 160 MB;
:class:`~fosplan.models.AmplitudeModel` subsamples further (``max_samples``).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import InitVar, dataclass
from typing import Final

import numpy as np

from fosplan.core import TcpMotion
from fosplan.core.checks import as_array, readonly
from fosplan.core.constants import GRAVITY_BASE
from fosplan.core.initial_state import THETA0_FRAMES, initial_curvature
from fosplan.core.motion import (
    QUASI_STATIC_HOLD_S,
    QUASI_STATIC_MAX_ANGULAR_SPEED,
    QUASI_STATIC_MAX_LINEAR_ACC,
    quasi_static_frames,
)
from fosplan.data.recording import N_EDGES, Recording
from fosplan.errors import ShapeError, ValidationError
from fosplan.models.amplitude import (
    amplitude_envelope,
    control_features,
    package_features,
)
from fosplan.models.static import StaticCurvatureModel, edge_tilt

__all__ = [
    "BLOCK_S",
    "AmplitudeRows",
    "StaticSamples",
    "amplitude_rows",
    "amplitude_rows_from_arrays",
    "quasi_static_samples",
    "quiet_frames",
    "recording_tilt",
    "static_samples",
]

logger = logging.getLogger(__name__)

#: Length of the time blocks that cluster Model 1's samples, s. Consecutive frames are
#: strongly correlated (marker sets persist, a swing decays over about a second), so
#: the bootstrap of κ resamples whole blocks rather than frames.
BLOCK_S: Final = 1.0


def quiet_frames(t: np.ndarray, tcp: TcpMotion, *,
                 max_linear_acc: float = QUASI_STATIC_MAX_LINEAR_ACC,
                 max_angular_speed: float = QUASI_STATIC_MAX_ANGULAR_SPEED,
                 hold_s: float = QUASI_STATIC_HOLD_S) -> np.ndarray:
    """Quasi-static frames of a recording (:func:`fosplan.core.motion.quasi_static_frames`,
    thresholds in m/s^2, rad/s and s).

    Returns
    -------
    ndarray of bool, shape (T,)
    """
    tt = as_array("t", t, (None,), unit="s")
    if len(tcp) != tt.shape[0]:
        raise ShapeError(f"tcp has {len(tcp)} samples but t has {tt.shape[0]}")
    return quasi_static_frames(tt, tcp.linear_acceleration, tcp.angular_velocity,
                               max_linear_acc=max_linear_acc,
                               max_angular_speed=max_angular_speed, hold_s=hold_s)


def recording_tilt(recording: Recording) -> np.ndarray:
    """Tilt change Δα_j of every edge since the first frame (Model 1's input), rad.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    alpha = edge_tilt(recording.tcp.rotation, recording.package.edge_directions)
    return alpha - alpha[0]


@dataclass(frozen=True)
class StaticSamples:
    """Quasi-static samples for :meth:`StaticCurvatureModel.fit` (flattened over edges).

    Attributes
    ----------
    theta0, tilt, theta : ndarray, shape (n,)
        θ_j^s(0), Δα_j and measured θ_j, rad.
    groups : ndarray of str, shape (n,)
        ``"<experiment>:<block>"`` of each sample, the 1-s time block of its
        experiment (the clusters of Model 1's bootstrap interval).
    """

    theta0: np.ndarray
    tilt: np.ndarray
    theta: np.ndarray
    groups: np.ndarray

    def __len__(self) -> int:
        return int(self.theta0.shape[0])

    @classmethod
    def empty(cls) -> StaticSamples:
        """No sample."""
        return cls(*(np.empty(0) for _ in range(3)), np.empty(0, dtype=str))

    @classmethod
    def concat(cls, parts: Iterable[StaticSamples]) -> StaticSamples:
        """Stack sample sets (none gives :meth:`empty`)."""
        ps = [p for p in parts if len(p)]
        if not ps:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f) for p in ps])
                     for f in ("theta0", "tilt", "theta", "groups")))

    def fit(self, **kwargs) -> StaticCurvatureModel:
        """Fit Model 1 on these samples (keyword arguments go to the constructor)."""
        if len(self) < 2:
            raise ValidationError(f"{len(self)} quasi-static sample(s); Model 1 needs >= 2 "
                                  "(record some slow tilts)")
        return StaticCurvatureModel(**kwargs).fit(self.theta0, self.tilt, self.theta,
                                                  groups=self.groups)


def _recording_arrays(t, theta, tilt, theta0) -> tuple[np.ndarray, ...]:
    """(t, θ, Δα, θ0) of one recording, checked: shapes (T,), (T, 4), (T, 4), (4,)."""
    tt = as_array("t", t, (None,), unit="s")
    T = tt.shape[0]
    th = np.asarray(theta, dtype=np.float64)
    if th.shape != (T, N_EDGES):
        raise ShapeError.expected("theta", th.shape, f"({T}, {N_EDGES})")
    al = as_array("tilt", tilt, (T, N_EDGES), unit="rad")
    th0 = np.asarray(theta0, dtype=np.float64).reshape(-1)
    if th0.shape != (N_EDGES,):
        raise ShapeError.expected("theta0", th0.shape, f"({N_EDGES},)")
    return tt, th, al, th0


def quasi_static_samples(t: np.ndarray, theta: np.ndarray, tilt: np.ndarray,
                         quasi_static: np.ndarray, theta0: np.ndarray, *, group: str,
                         block_s: float = BLOCK_S) -> StaticSamples:
    """Model 1 samples of one recording: its quasi-static frames, every edge.

    The one builder of Model 1's samples, for real MoCap runs and testbed recordings
    alike: a frame enters when it is quasi-static
    (:func:`fosplan.core.motion.quasi_static_frames`) and the edge's curvature is
    measured there, and an edge enters when its θ_j(0) is known.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s.
    theta : ndarray, shape (T, 4)
        Measured curvature, rad; NaN where not measured.
    tilt : ndarray, shape (T, 4)
        Tilt change Δα_j since the first frame, rad.
    quasi_static : ndarray of bool, shape (T,)
        Frames that are quasi-static (and, on a cell, still attached).
    theta0 : ndarray, shape (4,)
        θ_j(0) (:func:`~fosplan.core.initial_state.initial_curvature`), rad.
    group : str
        Experiment (run) id.
    block_s : float, default :data:`BLOCK_S`
        Length of the time blocks that label the samples for Model 1's cluster
        bootstrap, s: ``"<group>:<block>"``.
    """
    tt, th, al, th0 = _recording_arrays(t, theta, tilt, theta0)
    T = tt.shape[0]
    qs = np.asarray(quasi_static, dtype=bool)
    if qs.shape != (T,):
        raise ShapeError.expected("quasi_static", qs.shape, f"({T},)")
    block = np.floor((tt - tt[0]) / block_s).astype(np.int64) if T else np.empty(0, np.int64)
    parts = []
    for j in range(N_EDGES):
        m = qs & np.isfinite(th[:, j])
        if not m.any() or not np.isfinite(th0[j]):
            continue
        parts.append((np.full(m.sum(), th0[j]), al[m, j], th[m, j],
                      np.array([f"{group}:{b}" for b in block[m]])))
    if not parts:
        return StaticSamples.empty()
    return StaticSamples(*(np.concatenate([p[i] for p in parts]) for i in range(4)))


def static_samples(recordings: Iterable[Recording], *, n_initial: int = THETA0_FRAMES,
                   **quiet: float) -> StaticSamples:
    """Quasi-static samples of every recording, for Model 1 (:func:`quasi_static_samples`).

    Parameters
    ----------
    recordings : iterable of Recording
    n_initial : int
        Frames from which θ^s(0) is taken (:func:`initial_curvature`).
    **quiet
        ``max_linear_acc``, ``max_angular_speed``, ``hold_s`` of :func:`quiet_frames`.
    """
    return StaticSamples.concat(
        quasi_static_samples(rec.t, rec.curvature, recording_tilt(rec),
                             quiet_frames(rec.t, rec.tcp, **quiet) & rec.attached,
                             initial_curvature(rec.curvature, n_frames=n_initial)[0],
                             group=rec.experiment_id or rec.package.name)
        for rec in recordings)


@dataclass(frozen=True, eq=False)
class AmplitudeRows:
    """Rows (X, U, A) for Model 2, one per kept frame and edge.

    Attributes
    ----------
    X : ndarray, shape (N, 3)
        [m (kg), θ_j(0) (rad), l_j (m)].
    U : ndarray, shape (N, 19 n)
        Control features (:func:`~fosplan.models.control_features`).
    A : ndarray, shape (N,)
        Measured envelope, rad; NaN where it is not defined (ends, gaps).
    group : ndarray of str, shape (N,)
        Experiment (run) id: split train and test by this, never by row.
    edge : ndarray of int, shape (N,)
        Edge index j (0..3).
    t : ndarray, shape (N,)
        Frame time, s.
    theta_static : ndarray, shape (N,)
        Model 1's θ_j^s at the frame, rad (θ̂_j = θ_j^s + A).

    Parameters
    ----------
    copy : bool, default True
        X, U, A, t and theta_static are copied into read-only float64 arrays. False:
        float64 arrays that own their data are made read-only in place instead (for
        arrays just built and referenced nowhere else, as :meth:`select` and
        :meth:`concat` build them; U of a campaign is ~100 MB).
    """

    X: np.ndarray
    U: np.ndarray
    A: np.ndarray
    group: np.ndarray
    edge: np.ndarray
    t: np.ndarray
    theta_static: np.ndarray
    copy: InitVar[bool] = True

    def __post_init__(self, copy: bool) -> None:
        n = self.X.shape[0]
        for name in ("U", "A", "group", "edge", "t", "theta_static"):
            if getattr(self, name).shape[0] != n:
                raise ShapeError(f"AmplitudeRows.{name} has {getattr(self, name).shape[0]} "
                                 f"rows, X has {n}")
        for name in ("X", "U", "A", "t", "theta_static"):
            a = getattr(self, name)
            if copy or not isinstance(a, np.ndarray) or a.dtype != np.float64 \
                    or not a.flags.owndata:
                object.__setattr__(self, name, readonly(a))
            else:
                a.setflags(write=False)

    def __len__(self) -> int:
        return int(self.X.shape[0])

    @property
    def groups(self) -> list[str]:
        """Distinct experiment ids, in order of appearance."""
        return list(dict.fromkeys(self.group.tolist()))

    def select(self, mask: np.ndarray) -> AmplitudeRows:
        """The rows where ``mask`` (bool, shape (N,)) is True."""
        m = np.asarray(mask, dtype=bool)
        return AmplitudeRows(self.X[m], self.U[m], self.A[m], self.group[m], self.edge[m],
                             self.t[m], self.theta_static[m], copy=False)

    def of_groups(self, groups: Iterable[str]) -> AmplitudeRows:
        """The rows of the given experiments."""
        return self.select(np.isin(self.group, list(groups)))

    def finite(self) -> AmplitudeRows:
        """The rows where A is defined (these rows themselves when A is defined on all:
        the arrays are read-only, so no copy is needed)."""
        ok = np.isfinite(self.A)
        return self if ok.all() else self.select(ok)

    @classmethod
    def concat(cls, parts: Iterable[AmplitudeRows]) -> AmplitudeRows:
        """Stack row sets (at least one)."""
        ps = list(parts)
        if not ps:
            raise ValidationError("no rows to concatenate (no recording gave a row)")
        return cls(*(np.concatenate([getattr(p, f) for p in ps]) for f in
                     ("X", "U", "A", "group", "edge", "t", "theta_static")), copy=False)


def amplitude_rows_from_arrays(
    t: np.ndarray,
    theta: np.ndarray,
    tcp: TcpMotion,
    tilt: np.ndarray,
    theta0: np.ndarray,
    mass_kg: float,
    l_j: np.ndarray,
    static_model: StaticCurvatureModel,
    *,
    group: str,
    attached: np.ndarray | None = None,
    n: int = 5,
    step_s: float = 0.02,
    stride: int = 6,
    fs_hz: float = 240.0,
    features: str = "paper",
    gravity: np.ndarray | tuple[float, float, float] = GRAVITY_BASE,
    envelope: str = "hilbert",
) -> AmplitudeRows:
    """Model 2 rows of one recording given as arrays (MoCap runs, recordings alike).

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s.
    theta : ndarray, shape (T, 4)
        Measured curvature, rad (NaN where not measured).
    tcp : TcpMotion
        TCP motion at the frames.
    tilt : ndarray, shape (T, 4)
        Tilt change Δα_j since the first frame, rad.
    theta0 : ndarray, shape (4,)
        θ_j^s(0), rad; an edge with NaN gives no rows.
    mass_kg : float
        Package mass (estimate), kg.
    l_j : ndarray, shape (4,)
        Edge distances, m.
    static_model : StaticCurvatureModel
        Fitted Model 1 (θ_j^s = θ_j(0) + κ Δα_j).
    group : str
        Experiment id stored with every row.
    attached : ndarray of bool, shape (T,), optional
        Frames before a drop; the envelope is taken over these only.
    n, step_s : int, float
        Waypoints of U and their spacing (Eq. 4).
    stride : int
        Keep every ``stride``-th frame (after the envelope is computed), >= 1.
    fs_hz : float
        Frame rate, Hz.
    features : {"paper", "inertial"}
        Control feature set of U (:func:`~fosplan.models.control_features`).
    gravity : array_like, shape (3,)
        Gravity in the frame of ``tcp``, m/s^2 (the base frame by default).
    envelope : {"hilbert", "peaks"}
        Envelope estimator of the target A (:func:`~fosplan.models.amplitude_envelope`).
    """
    if isinstance(stride, bool) or int(stride) < 1:
        raise ValidationError(f"stride = {stride!r} must be an integer >= 1")
    tt, th, al, th0 = _recording_arrays(t, theta, tilt, theta0)
    T = tt.shape[0]
    if attached is not None:
        th = np.where(np.asarray(attached, dtype=bool)[:, None], th, np.nan)
    th0_safe = np.where(np.isfinite(th0), th0, 0.0)
    ths = static_model.predict(th0_safe, al)  # (T, 4), Eq. 3
    env = amplitude_envelope(th, ths, fs_hz=fs_hz, method=envelope)
    u_all = control_features(tt, tcp, n=n, step_s=step_s, features=features, gravity=gravity)
    keep = np.arange(0, T, int(stride))
    edges = [j for j in range(N_EDGES) if np.isfinite(th0[j])]
    if not edges:
        logger.info("%s: no edge has an initial curvature; no rows", group)
    x = package_features(mass_kg, th0_safe, l_j)  # (4, 3)
    k = keep.size
    return AmplitudeRows(
        X=np.concatenate([np.tile(x[j], (k, 1)) for j in edges]) if edges else np.empty((0, 3)),
        U=np.concatenate([u_all[keep]] * len(edges)) if edges else np.empty((0, u_all.shape[1])),
        A=np.concatenate([env[keep, j] for j in edges]) if edges else np.empty(0),
        group=np.full(k * len(edges), group),
        edge=np.repeat(np.asarray(edges, dtype=np.int64), k),
        t=np.tile(tt[keep], len(edges)),
        theta_static=np.concatenate([ths[keep, j] for j in edges]) if edges else np.empty(0),
        copy=False,   # every array above is new
    )


def amplitude_rows(
    recordings: Recording | Iterable[Recording],
    static_model: StaticCurvatureModel,
    *,
    n: int = 5,
    step_s: float = 0.02,
    stride: int = 6,
    n_initial: int = THETA0_FRAMES,
    features: str = "paper",
    envelope: str = "hilbert",
) -> AmplitudeRows:
    """Model 2 rows of one or many recordings (streamed one recording at a time).

    X uses the robot's mass estimate (``observation.mass_estimate_kg``), θ_j(0) from
    the first MoCap frames (:func:`initial_curvature`) and ``spec.edge_distances_m``;
    frames from a drop on are left out. See :func:`amplitude_rows_from_arrays`.
    """
    recs = [recordings] if isinstance(recordings, Recording) else recordings
    parts = []
    for rec in recs:
        parts.append(amplitude_rows_from_arrays(
            rec.t, rec.curvature, rec.tcp, recording_tilt(rec),
            initial_curvature(rec.curvature, n_frames=n_initial)[0],
            rec.observation.mass_estimate_kg,
            rec.package.edge_distances_m, static_model,
            group=rec.experiment_id or rec.package.name, attached=rec.attached, n=n,
            step_s=step_s, stride=stride, fs_hz=rec.frame_rate_hz, features=features,
            envelope=envelope))
    return AmplitudeRows.concat(parts)
