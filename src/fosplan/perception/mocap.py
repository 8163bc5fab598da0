"""Edge curvature time series from motion-capture recordings of a held package.

Markers on the envelope are unlabelled and come and go, so every frame is treated
as its own sparse point cloud: the markers are expressed in the tool frame, the
grasp frame is placed at the suction cup with its z axis pointing away from the
package, and Eq. 1 is applied with sector regions (the paper's radial
``w = sqrt(p_x^2 + p_y^2)``), which let every marker serve the edge it faces.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from fosplan.core.checks import as_array, readonly
from fosplan.core.geometry import edge_tilt
from fosplan.core.initial_state import THETA0_FRAMES, initial_curvature
from fosplan.core.motion import (
    QUASI_STATIC_HOLD_S,
    QUASI_STATIC_MAX_ANGULAR_SPEED,
    QUASI_STATIC_MAX_LINEAR_ACC,
    quasi_static_frames,
)
from fosplan.data.mocap import MocapRun
from fosplan.errors import ValidationError
from fosplan.perception.grasp import N_EDGES, GraspFrame, StripGeometry
from fosplan.perception.strip import RobustStripEstimator
from fosplan.perception.surface import SurfaceFitEstimator

__all__ = [
    "CurvatureSeries",
    "MocapLayout",
    "edge_reach",
    "mocap_curvature_series",
    "quasi_static_mask",
]

logger = logging.getLogger(__name__)

#: Quantile of the markers' radial distance per sector taken as the edge's reach d_f.
_REACH_QUANTILE = 0.98


def _vec(values: tuple[float, float, float]) -> np.ndarray:
    return np.array(values, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class MocapLayout:
    """How the package sits on the tool in a family of recordings.

    The defaults describe the real recordings in ``mocap-rros``: world y up
    (OptiTrack's convention; the tool starts level with world -y = tool -y), the
    envelope hanging below the tool along tool -y, edge 1 along tool +x.

    Parameters
    ----------
    up_axis : ndarray, shape (3,)
        Tool-frame direction pointing away from the package (grasp z).
    edge1_axis : ndarray, shape (3,)
        Tool-frame direction of edge 1 (grasp x); edges 2-4 follow counter-clockwise
        about ``up_axis`` (so with the defaults: tool -z, -x, +z).
    world_up : ndarray, shape (3,)
        World direction opposite to gravity.
    d_c : float
        Grasp centre to the outer lip of the cup, m.
    d_f : float, optional
        Grasp centre to the package edge, m. When omitted it is measured per edge
        from the recording: the 98th percentile of the markers' distance from the
        grasp centre in that edge's sector, over all frames (markers sit on the
        envelope up to its rim).
    sector_half_angle_rad : float
        Half-angle of each edge's sector, rad (π/4: the sectors tile the plane).
    min_points : int
        Fewest markers in a sector for a curvature estimate.
    """

    up_axis: np.ndarray = field(default_factory=lambda: _vec((0.0, 1.0, 0.0)))
    edge1_axis: np.ndarray = field(default_factory=lambda: _vec((1.0, 0.0, 0.0)))
    world_up: np.ndarray = field(default_factory=lambda: _vec((0.0, 1.0, 0.0)))
    d_c: float = 0.02
    d_f: float | None = None
    sector_half_angle_rad: float = np.pi / 4
    min_points: int = 3

    def __post_init__(self) -> None:
        for name in ("up_axis", "edge1_axis", "world_up"):
            v = as_array(name, getattr(self, name), (3,))
            n = float(np.linalg.norm(v))
            if n == 0:
                raise ValidationError(f"{name} = {v.tolist()} is the zero vector")
            object.__setattr__(self, name, readonly(v / n))
        if abs(float(self.up_axis @ self.edge1_axis)) > 1e-6:
            raise ValidationError(
                f"edge1_axis {self.edge1_axis.tolist()} must be perpendicular to up_axis "
                f"{self.up_axis.tolist()} (dot = {float(self.up_axis @ self.edge1_axis):.3g})"
            )

    @property
    def grasp_rotation(self) -> np.ndarray:
        """Grasp axes as columns in tool coordinates, shape (3, 3)."""
        z, x = self.up_axis, self.edge1_axis
        return np.column_stack([x, np.cross(z, x), z])

    @property
    def edge_directions_tool(self) -> np.ndarray:
        """Edge directions v_1..v_4 in tool coordinates, shape (4, 3)."""
        r = self.grasp_rotation
        return np.stack([r[:, 0], r[:, 1], -r[:, 0], -r[:, 1]])


@dataclass(frozen=True, eq=False)
class CurvatureSeries:
    """Per-frame edge curvatures of one recording.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time, s.
    theta : ndarray, shape (N, 4)
        θ_1..θ_4, rad, NaN where ``ok`` is False.
    stderr : ndarray, shape (N, 4)
        Standard error of θ, rad.
    n_points : ndarray, shape (N, 4)
        Markers used per edge.
    ok : ndarray of bool, shape (N, 4)
        Whether the frame gave a valid estimate for the edge.
    tilt : ndarray, shape (N, 4)
        Tilt change Δα_j of each edge since the first frame, rad (Model 1's input).
    tool_speed : ndarray, shape (N,)
        Tool linear speed, m/s.
    """

    name: str
    t: np.ndarray
    theta: np.ndarray
    stderr: np.ndarray
    n_points: np.ndarray
    ok: np.ndarray
    tilt: np.ndarray
    tool_speed: np.ndarray

    def initial(self, n_frames: int = THETA0_FRAMES) -> tuple[np.ndarray, np.ndarray]:
        """Initial static curvature per edge and its frame-to-frame spread.

        The one definition of θ_j(0) (:func:`fosplan.core.initial_state.initial_curvature`)
        over the valid estimates of this series.

        Parameters
        ----------
        n_frames : int
            Valid frames taken from the start of the recording, per edge.

        Returns
        -------
        theta0 : ndarray, shape (4,)
            Median of the first ``n_frames`` valid estimates, rad (NaN if none).
        spread : ndarray, shape (4,)
            Their standard deviation, rad.
        """
        return initial_curvature(self.theta, self.ok, n_frames=n_frames)


def edge_reach(run: MocapRun, layout: MocapLayout,
               quantile: float = _REACH_QUANTILE) -> np.ndarray:
    """Distance from the grasp centre to the envelope rim per edge, from the markers, m.

    Returns
    -------
    ndarray, shape (4,)
        The ``quantile`` of the radial distance of all markers of the run in each
        edge's quarter sector (at least ``d_c`` + 0.02 m).
    """
    grasp = GraspFrame(center=run.suction_cup_in_tool_frame(), rotation=layout.grasp_rotation)
    return _edge_reach(grasp.to_local(run.all_markers_in_tool_frame())[:, :2], layout, quantile)


def _edge_reach(xy: np.ndarray, layout: MocapLayout, quantile: float) -> np.ndarray:
    """:func:`edge_reach` from the markers already in grasp coordinates.

    Parameters
    ----------
    xy : ndarray, shape (M, 2)
        Grasp-plane coordinates of every marker of the run, m.
    layout : MocapLayout
        Gives ``d_c``, m.
    quantile : float
        Quantile of the radial distance per edge.

    Returns
    -------
    ndarray, shape (4,)
        As :func:`edge_reach`, m.
    """
    geo = StripGeometry(d_c=0.0, d_f=10.0, sector_half_angle_rad=np.pi / 4)
    w, member = geo.select(xy)
    out = np.empty(N_EDGES)
    for j in range(N_EDGES):
        vals = w[member[:, j], j]
        out[j] = np.quantile(vals, quantile) if vals.size else 0.0
    return np.maximum(out, layout.d_c + 0.02)


def mocap_curvature_series(
    run: MocapRun,
    layout: MocapLayout | None = None,
    *,
    method: str = "surface",
    frames: slice | np.ndarray | None = None,
) -> CurvatureSeries:
    """θ_1..θ_4 for every frame of a recording (Eq. 1 on the marker cloud).

    Parameters
    ----------
    run : MocapRun
        The recording.
    layout : MocapLayout, optional
        Package placement on the tool; the ``mocap-rros`` layout by default.
    method : {"surface", "huber", "ransac"}
        ``"surface"`` (default): Eq. 1 on a robust quadratic surface through all
        markers of the frame (:class:`~fosplan.perception.surface.SurfaceFitEstimator`),
        which keeps θ continuous as markers come and go; ``"huber"`` or
        ``"ransac"``: a robust line fit to the raw markers of each edge's sector.
    frames : slice or ndarray of int, optional
        Subset of frames; all by default.

    Returns
    -------
    CurvatureSeries
    """
    layout = MocapLayout() if layout is None else layout
    idx = np.arange(run.n_frames)
    if frames is not None:
        idx = idx[frames]
    grasp = GraspFrame(center=run.suction_cup_in_tool_frame(), rotation=layout.grasp_rotation)
    # every marker in the tool frame of its own frame in one rotation of the stack (the
    # same as markers_in_tool_frame frame by frame, to round-off), then split by frame
    tool_markers = run.all_markers_in_tool_frame()
    d_f = (_edge_reach(grasp.to_local(tool_markers)[:, :2], layout, _REACH_QUANTILE)
           if layout.d_f is None else layout.d_f)
    strips = StripGeometry(d_c=layout.d_c, d_f=d_f,
                           sector_half_angle_rad=layout.sector_half_angle_rad)
    if method == "surface":
        est = SurfaceFitEstimator()
    else:
        est = RobustStripEstimator(method=method, min_points=layout.min_points)
    offsets = run.marker_offsets
    clouds = [tool_markers[offsets[i]:offsets[i + 1]] for i in idx.tolist()]
    results = est.estimate_many(clouds, grasp, strips)
    rot = run.tool_rotation()[idx].as_matrix()
    tilt = edge_tilt(rot, layout.edge_directions_tool, layout.world_up)
    tilt0 = edge_tilt(run.tool_rotation()[0].as_matrix(), layout.edge_directions_tool,
                      layout.world_up)
    series = CurvatureSeries(
        name=run.name,
        t=readonly(run.t[idx]),
        theta=readonly(np.array([r.theta for r in results]).reshape(-1, N_EDGES)),
        stderr=readonly(np.array([r.stderr for r in results]).reshape(-1, N_EDGES)),
        n_points=np.array([r.n_points for r in results]).reshape(-1, N_EDGES),
        ok=np.array([r.ok for r in results], dtype=bool).reshape(-1, N_EDGES),
        tilt=readonly(tilt - tilt0),
        tool_speed=readonly(np.linalg.norm(run.tool_vel[idx, :3], axis=1)),
    )
    logger.info("%s: %d frames, valid per edge %s", run.name, len(idx),
                np.round(series.ok.mean(axis=0), 2).tolist())
    return series


def quasi_static_mask(run: MocapRun, *,
                      max_linear_acc: float = QUASI_STATIC_MAX_LINEAR_ACC,
                      max_angular_speed: float = QUASI_STATIC_MAX_ANGULAR_SPEED,
                      hold_s: float = QUASI_STATIC_HOLD_S) -> np.ndarray:
    """Quasi-static frames of a MoCap run (:func:`fosplan.core.motion.quasi_static_frames`,
    the same rule as for testbed recordings; thresholds in m/s^2, rad/s and s).

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    return quasi_static_frames(run.t, run.tool_acc[:, :3], run.tool_vel[:, 3:],
                               max_linear_acc=max_linear_acc,
                               max_angular_speed=max_angular_speed, hold_s=hold_s)
