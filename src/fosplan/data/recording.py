"""One recorded transport experiment, as a real cell (or the virtual testbed) records it.

A :class:`Recording` holds only what the cell observes: the MoCap edge curvatures at
240 Hz, the TCP motion at the same frames, the executed joint trajectory, the external
wrench estimated at the TCP, whether and when the package dropped, and the observation
of the package at pickup (:class:`PackageObservation`: its spec, the mass estimate and
the depth point cloud or a reference to it), and optionally the measured margin of the
transport (:class:`~fosplan.data.derating.VacuumDerating`: the critical vacuum fraction
found by repeating it at reduced supply vacuum). Training code reads recordings; nothing
here knows where they came from.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Final

import numpy as np

from fosplan.core import PackageSpec, TcpMotion, Trajectory
from fosplan.core.checks import as_array, check_increasing, check_positive, readonly
from fosplan.core.constants import N_EDGES
from fosplan.core.initial_state import initial_curvature
from fosplan.core.package import MAX_PACKAGE_MASS_KG, check_bounds, check_real
from fosplan.data.derating import VacuumDerating
from fosplan.errors import ShapeError, ValidationError

__all__ = [
    "FRAME_RATE_TOL",
    "MASS_MISMATCH_REFUSE_FACTOR",
    "MASS_MISMATCH_SLACK_KG",
    "MASS_MISMATCH_WARN_FACTOR",
    "MIN_MASS_ESTIMATE_KG",
    "N_EDGES",
    "POINT_CLOUD_FRAMES",
    "MassMismatchWarning",
    "PackageObservation",
    "Recording",
    "mass_mismatch_factor",
]

logger = logging.getLogger(__name__)

#: Relative tolerance between ``frame_rate_hz`` and the median step of ``t``.
FRAME_RATE_TOL: Final = 0.01
#: Names of the frames a point cloud may be given in.
POINT_CLOUD_FRAMES: Final = ("tcp", "base", "camera")
#: Smallest mass estimate, kg: 1 g. A joint-torque payload estimate below it is noise
#: (its offsets are of order 10 g), not a package.
MIN_MASS_ESTIMATE_KG: Final = 0.001
#: Slack added to both masses before they are compared, kg: 50 g, five times the
#: offset (about 10 g) of a joint-torque payload estimate, so that light packages are
#: not flagged for an error the sensor always makes.
MASS_MISMATCH_SLACK_KG: Final = 0.05
#: Mismatch factor above which the estimate and the label are flagged with a
#: :class:`MassMismatchWarning`: 1.25 (the estimate's relative error is 2-3 %, so 25 %
#: means a mislabelled package or a bad weighing).
MASS_MISMATCH_WARN_FACTOR: Final = 1.25
#: Mismatch factor above which the observation is refused: 2 (the planner would size
#: the loads on a mass off by a factor of two or more).
MASS_MISMATCH_REFUSE_FACTOR: Final = 2.0


class MassMismatchWarning(UserWarning):
    """The robot's mass estimate and the package's mass label disagree noticeably."""


def mass_mismatch_factor(label_kg: float, estimate_kg: float) -> float:
    """How far a mass estimate is from the label, as a factor >= 1.

    ``max(a, b) / min(a, b)`` with ``a = label + s``, ``b = estimate + s`` and
    ``s =`` :data:`MASS_MISMATCH_SLACK_KG`.

    Parameters
    ----------
    label_kg, estimate_kg : float
        The package's mass label and the estimate after pickup, kg (> 0).

    Returns
    -------
    float
        1 when they agree.
    """
    a, b = label_kg + MASS_MISMATCH_SLACK_KG, estimate_kg + MASS_MISMATCH_SLACK_KG
    return max(a, b) / min(a, b)


@dataclass(frozen=True, eq=False)
class PackageObservation:
    """What the cell knows of a package after pickup.

    Parameters
    ----------
    spec : PackageSpec
        Observable description (mass label, size, grasp, edges).
    mass_estimate_kg : float
        Mass estimated by the robot after pickup, kg, in [:data:`MIN_MASS_ESTIMATE_KG`,
        7 kg]. It may differ from ``spec.mass_kg`` by a factor (see
        :func:`mass_mismatch_factor`) of up to :data:`MASS_MISMATCH_REFUSE_FACTOR`; beyond
        :data:`MASS_MISMATCH_WARN_FACTOR` a :class:`MassMismatchWarning` is issued.
    point_cloud : ndarray, shape (N, 3), optional
        Depth points of the envelope top at pickup, m, in ``point_cloud_frame``; NaN
        rows (pixels without a return) are allowed. Read-only.
    point_cloud_frame : {"tcp", "base", "camera"}, default "tcp"
        Frame of ``point_cloud``. ``"tcp"``: the TCP frame at pickup (z out of the
        suction face, i.e. down into a level package).
    point_cloud_ref : str, optional
        Where the cloud is stored (a file name in a dataset) when it is not carried.
    """

    spec: PackageSpec
    mass_estimate_kg: float
    point_cloud: np.ndarray | None = None
    point_cloud_frame: str = "tcp"
    point_cloud_ref: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.spec, PackageSpec):
            raise ValidationError(f"spec must be a PackageSpec, got {type(self.spec).__name__}")
        m = check_real("mass_estimate_kg", self.mass_estimate_kg, unit="kg")
        if m <= 0:
            raise ValidationError(f"mass_estimate_kg = {m:g} kg must be > 0 kg")
        check_bounds("mass_estimate_kg", m, MIN_MASS_ESTIMATE_KG, MAX_PACKAGE_MASS_KG,
                     unit="kg", reason="a mass the KUKA LBR iiwa 7 R800 can lift and weigh")
        factor = mass_mismatch_factor(self.spec.mass_kg, m)
        where = (f"mass_estimate_kg = {m:g} kg and the mass_kg = {self.spec.mass_kg:g} kg of "
                 f"package {self.spec.name!r} differ by a factor {factor:.3g} (both plus "
                 f"{MASS_MISMATCH_SLACK_KG:g} kg)")
        if factor > MASS_MISMATCH_REFUSE_FACTOR:
            err = ValidationError(f"{where}, more than {MASS_MISMATCH_REFUSE_FACTOR:g}: "
                                  "re-weigh the package or correct its mass label")
            err.field = "mass_estimate_kg"
            raise err
        if factor > MASS_MISMATCH_WARN_FACTOR:
            warnings.warn(f"{where}, more than {MASS_MISMATCH_WARN_FACTOR:g}; the models use "
                          "the estimate", MassMismatchWarning, stacklevel=3)
        object.__setattr__(self, "mass_estimate_kg", m)
        if self.point_cloud is not None:
            pc = np.asarray(self.point_cloud, dtype=np.float64)
            if pc.ndim != 2 or pc.shape[1] != 3:
                raise ShapeError.expected("point_cloud", pc.shape, "(N, 3)")
            if np.isinf(pc).any():
                raise ValidationError("point_cloud holds an infinite coordinate")
            object.__setattr__(self, "point_cloud", readonly(pc))
        if self.point_cloud_frame not in POINT_CLOUD_FRAMES:
            raise ValidationError(f"point_cloud_frame = {self.point_cloud_frame!r}; valid: "
                                  f"{', '.join(POINT_CLOUD_FRAMES)}")
        if self.point_cloud_ref is not None and not isinstance(self.point_cloud_ref, str):
            raise ValidationError(f"point_cloud_ref = {self.point_cloud_ref!r} must be a string")


@dataclass(frozen=True, eq=False, repr=False)
class Recording:
    """One transport experiment: what the cell recorded, frame by frame.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s, strictly increasing at ``frame_rate_hz`` (within 1 %), on the
        time base of ``trajectory``. Recording may continue after the trajectory ends
        (the robot holds its last pose while the package settles).
    curvature : ndarray, shape (T, 4)
        MoCap curvature θ_j of edges 1..4 (``spec.edge_directions``), rad, > 0 when the
        envelope drops going outward. NaN where no curvature was measured (occluded
        markers; every frame from the drop on).
    tcp : TcpMotion
        TCP pose, velocity and acceleration at the frames (T samples, base frame).
    trajectory : Trajectory
        The joint trajectory that was executed.
    dropped : bool
        Whether the package left the gripper.
    drop_time_s : float or None
        When it left, s (on the time base of ``t``); None when it held.
    observation : PackageObservation
        Package spec, mass estimate and point cloud at pickup.
    wrench : ndarray, shape (T, 6), optional
        External force (N) and moment about the TCP (N·m) that the package exerts on
        the gripper, TCP axes, estimated from the joint torques.
    frame_rate_hz : float, default 240
        Nominal MoCap frame rate, Hz.
    experiment_id : str, default ""
        Identifier of the experiment in its campaign.
    metadata : Mapping, optional
        Free-form JSON-ready facts (seed, cell settings); stored read-only.
    derating : VacuumDerating, optional
        The measured margin: the critical fraction of the supply vacuum at which this
        transport, repeated with the same pickup, still holds (``docs/campaigns.md``,
        "Measured margins: vacuum derating"). None when not measured.
    """

    t: np.ndarray
    curvature: np.ndarray
    tcp: TcpMotion
    trajectory: Trajectory
    dropped: bool
    drop_time_s: float | None
    observation: PackageObservation
    wrench: np.ndarray | None = None
    frame_rate_hz: float = 240.0
    experiment_id: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    derating: VacuumDerating | None = None

    def __post_init__(self) -> None:
        t = as_array("t", self.t, (None,), unit="s")
        n = t.shape[0]
        if n < 1:
            raise ShapeError("t holds no frame; a recording needs at least one")
        check_increasing("t", t, unit="s")
        steps = np.diff(t)
        rate = check_positive("frame_rate_hz", self.frame_rate_hz, unit="Hz")
        # the steps that pass form an interval, so when the shortest and the longest
        # pass, so does the median (the test; its value names a failure)
        if n > 1 and not (math.isclose(rate * float(steps.min()), 1.0, rel_tol=FRAME_RATE_TOL)
                          and math.isclose(rate * float(steps.max()), 1.0,
                                           rel_tol=FRAME_RATE_TOL)):
            step = float(np.median(steps))
            if not math.isclose(rate * step, 1.0, rel_tol=FRAME_RATE_TOL):
                raise ValidationError(
                    f"frame_rate_hz = {rate:g} Hz disagrees with t (median step {step:.6g} s, "
                    f"{1 / step:.6g} Hz; tolerance {FRAME_RATE_TOL:.0%})")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "frame_rate_hz", rate)
        th = np.asarray(self.curvature, dtype=np.float64)
        if th.shape != (n, N_EDGES):
            raise ShapeError.expected("curvature", th.shape, f"({n}, {N_EDGES})")
        if np.isinf(th).any():
            idx = tuple(int(i) for i in np.argwhere(np.isinf(th))[0])
            raise ValidationError(f"curvature{list(idx)} = {th[idx]} rad is infinite")
        object.__setattr__(self, "curvature", readonly(th))
        if not isinstance(self.tcp, TcpMotion):
            raise ValidationError(f"tcp must be a TcpMotion, got {type(self.tcp).__name__}")
        if len(self.tcp) != n:
            raise ShapeError(f"tcp has {len(self.tcp)} samples but t has {n} frames")
        if not isinstance(self.trajectory, Trajectory):
            raise ValidationError(
                f"trajectory must be a Trajectory, got {type(self.trajectory).__name__}")
        if not isinstance(self.observation, PackageObservation):
            raise ValidationError(
                f"observation must be a PackageObservation, got {type(self.observation).__name__}")
        if self.wrench is not None:
            object.__setattr__(self, "wrench", as_array("wrench", self.wrench, (n, 6),
                                                        unit="N | N·m"))
        if not isinstance(self.dropped, bool | np.bool_):
            raise ValidationError(f"dropped = {self.dropped!r} must be a bool")
        dropped = bool(self.dropped)
        object.__setattr__(self, "dropped", dropped)
        if dropped != (self.drop_time_s is not None):
            raise ValidationError(
                f"dropped = {dropped} but drop_time_s = {self.drop_time_s!r}: a drop needs a "
                "time and a time needs a drop")
        if self.drop_time_s is not None:
            td = float(self.drop_time_s)
            half = 0.5 / rate
            if not (math.isfinite(td) and t[0] - half <= td <= t[-1] + half):
                raise ValidationError.out_of_range("drop_time_s", td, lower=float(t[0]),
                                                   upper=float(t[-1]), unit="s")
            object.__setattr__(self, "drop_time_s", td)
        if not isinstance(self.experiment_id, str):
            raise ValidationError(f"experiment_id = {self.experiment_id!r} must be a string")
        if not isinstance(self.metadata, Mapping):
            raise ValidationError(f"metadata must be a mapping, got {type(self.metadata).__name__}")
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        if self.derating is not None and not isinstance(self.derating, VacuumDerating):
            raise ValidationError(f"derating must be a VacuumDerating or None, got "
                                  f"{type(self.derating).__name__}")

    def __getstate__(self) -> dict[str, Any]:
        # A mappingproxy does not pickle; recordings cross process boundaries in campaigns.
        state = self.__dict__.copy()
        state["metadata"] = dict(self.metadata)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        state["metadata"] = MappingProxyType(dict(state["metadata"]))
        self.__dict__.update(state)

    def __repr__(self) -> str:
        drop = f"dropped at {self.drop_time_s:.3f} s" if self.dropped else "held"
        return (f"Recording({self.experiment_id or self.observation.spec.name!r}, "
                f"{self.n_frames} frames, {self.duration_s:.3f} s, {drop})")

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        """t[-1] - t[0], s."""
        return float(self.t[-1] - self.t[0])

    @property
    def package(self) -> PackageSpec:
        """The observed package's spec."""
        return self.observation.spec

    @property
    def initial_curvature(self) -> np.ndarray:
        """θ_j(0) of the package at rest after pickup, shape (4,), rad.

        The median of the first valid frames of each edge
        (:func:`fosplan.core.initial_state.initial_curvature`), NaN for an edge never
        measured.
        """
        return initial_curvature(self.curvature)[0]

    @property
    def attached(self) -> np.ndarray:
        """Frames before the drop (all frames when it held), bool, shape (T,)."""
        if self.drop_time_s is None:
            return np.ones(self.n_frames, dtype=bool)
        return self.t < self.drop_time_s
