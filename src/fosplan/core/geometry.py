"""Tool geometry shared by every layer: how far each package edge dips below horizontal.

Edge j has direction v_j in the tool frame (in the plane of the suction face). Its tilt
α_j is the angle by which v_j dips below the horizontal::

    α_j = arcsin(v_j · ĝ_tool),   ĝ_tool = R^T (-up_world)

where R maps tool to world coordinates and ĝ_tool is the unit gravity direction in the
tool frame; α_j > 0 when edge j goes down. Model 1 (Eq. 2-3 of the paper) and the
MoCap curvature pipeline both use it (:mod:`fosplan.models.static`).
"""

from __future__ import annotations

import numpy as np

from fosplan.errors import ShapeError, ValidationError

__all__ = ["edge_tilt"]


def edge_tilt(
    rotation: np.ndarray,
    edge_directions: np.ndarray,
    up_world: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> np.ndarray:
    """Tilt α_j of every edge: the angle by which v_j dips below the horizontal.

    Parameters
    ----------
    rotation : ndarray, shape (T, 3, 3) or (3, 3)
        Tool orientation; columns are the tool axes in the world frame.
    edge_directions : ndarray, shape (J, 3)
        Unit edge directions v_j in the tool frame.
    up_world : ndarray, shape (3,)
        World direction opposite to gravity (z for a robot base, y for a
        y-up motion-capture frame).

    Returns
    -------
    ndarray, shape (T, J) or (J,)
        α_j, rad, in [-π/2, π/2]; > 0 when edge j points below the horizontal.
    """
    rot = np.asarray(rotation, dtype=np.float64)
    single = rot.ndim == 2
    rot = rot[None] if single else rot
    if rot.shape[1:] != (3, 3):
        raise ShapeError.expected("rotation", rot.shape, "(T, 3, 3)")
    v = np.asarray(edge_directions, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ShapeError.expected("edge_directions", v.shape, "(J, 3)")
    up = np.asarray(up_world, dtype=np.float64)
    n = np.linalg.norm(up)
    if up.shape != (3,) or not np.isfinite(n) or n == 0:
        raise ValidationError(f"up_world = {up} is not a finite non-zero 3-vector")
    g_tool = np.einsum("tij,i->tj", rot, -up / n)  # R^T ĝ_world, (T, 3)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    alpha = np.arcsin(np.clip(g_tool @ v.T, -1.0, 1.0))
    return alpha[0] if single else alpha
