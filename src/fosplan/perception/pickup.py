"""Initial static curvature of a picked package from the depth camera (Sec. IV-A).

At pickup the tool is level and at rest, and the camera's cloud of the envelope top
is expressed in the TCP frame, whose z axis points out of the suction face, i.e.
*down* into the package. Eq. 1 wants z up, so the grasp frame turns the TCP frame
by 180 deg about its x axis (y and z flip). That reverses the sense in which the
package's edges go round: the estimator's edges +x, +y, -x, -y of the grasp frame
are the package's edges 1, 4, 3, 2, which this module maps back.
"""

from __future__ import annotations

import numpy as np

from fosplan.core import GripperSpec, PackageSpec
from fosplan.errors import ValidationError
from fosplan.perception.grasp import DEFAULT_HALF_WIDTH, GraspFrame, StripGeometry
from fosplan.perception.results import CurvatureEstimate, EdgeCurvature
from fosplan.perception.strip import RobustStripEstimator

__all__ = ["TCP_TO_GRASP", "pickup_curvature"]

#: Grasp axes in TCP coordinates: x kept, y and z flipped (z up, away from the package).
TCP_TO_GRASP = np.diag([1.0, -1.0, -1.0])
#: Package edge of each grasp-frame edge (0-based): grasp +x, +y, -x, -y.
_ORDER = np.array([0, 3, 2, 1])


def pickup_curvature(
    points_tcp: np.ndarray,
    package: PackageSpec,
    gripper: GripperSpec,
    *,
    half_width: float = DEFAULT_HALF_WIDTH,
    method: str = "huber",
) -> CurvatureEstimate:
    """θ^s(0) of edges 1..4 of ``package`` from a pickup cloud in the TCP frame.

    Parameters
    ----------
    points_tcp : ndarray, shape (N, 3)
        Envelope-top points, m, TCP frame (z down into the package); NaN rows allowed.
    package : PackageSpec
        Observed package: edge directions v_j (TCP frame, each the previous turned by
        +90 deg about TCP z) and the grasp-to-edge distances d_f.
    gripper : GripperSpec
        Cup layout: d_c of each edge is the reach of the outermost cup lip along v_j.
    half_width : float
        Strip half-width, m.
    method : {"huber", "ransac"}

    Returns
    -------
    CurvatureEstimate
        Edges in the package's order (edge 1 along v_1 ...).
    """
    v = package.edge_directions
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 deg about z
    if not np.allclose(v[1:], v[:-1] @ turn.T, atol=1e-9):
        raise ValidationError(
            "pickup_curvature needs edge directions that turn by +90 deg about the TCP z "
            f"axis from one edge to the next; got {np.round(v, 6).tolist()}"
        )
    psi = float(np.arctan2(v[0, 1], v[0, 0]))  # yaw of v_1 in the TCP frame
    d_c = np.array([gripper.reach_m(vj) for vj in v])[_ORDER]
    d_f = np.asarray(package.edge_extent_m)[_ORDER]
    grasp = GraspFrame(center=np.zeros(3), rotation=TCP_TO_GRASP)
    # In grasp coordinates (y flipped) v_1 has yaw -ψ.
    strips = StripGeometry(d_c=d_c, d_f=d_f, yaw_rad=-psi, half_width=half_width)
    est = RobustStripEstimator(method=method).estimate(points_tcp, grasp, strips)
    edges = []
    for j in range(4):
        e = est.edges[int(np.flatnonzero(_ORDER == j)[0])]
        edges.append(EdgeCurvature(j + 1, e.theta_rad, e.stderr_rad, e.n_points,
                                   e.n_candidates, e.status))
    return CurvatureEstimate(tuple(edges), est.n_dropped)
