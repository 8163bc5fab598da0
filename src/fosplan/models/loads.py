"""Lateral and axial loads of the package on the gripper (Eq. 9 of the paper).

The paper computes a *pseudo load* φ "from the tangential acceleration of gripper TCP
and weight of the package" and projects it on the edge directions v_j (lateral load)
and on the gripper axis v_a (axial load). Implemented here:

    φ_world = m (g − a_TCP)            pseudo load the package exerts on the gripper, N
    φ       = R^T φ_world              the same vector in TCP axes
    L_l,j   = φ · v_j                  lateral load toward edge j, N     (Eq. 9)
    L_a     = φ · v_a,  v_a = TCP z    axial load, N                     (Eq. 9)

``g`` is the gravity vector of the base frame (``(0, 0, -9.80665)`` m/s^2, z up) and
``a_TCP`` the acceleration of the TCP point (:attr:`TcpMotion.linear_acceleration`).
The package is treated as a point mass at the TCP: the centripetal and Euler terms
ω × (ω × r) and ω̇ × r of the package's centre of mass offset r from the TCP are
neglected, as in the paper, which uses only the TCP acceleration.

Signs. The TCP z axis points out of the suction face, into the package, so a level
package held from above at rest pulls along +z: L_a = +m·g N, L_l = 0. L_l,j > 0
when the load pulls toward edge j (that edge hangs down or the TCP accelerates away
from it); opposite edges carry opposite lateral loads.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from fosplan.core import DEFAULT_EDGE_DIRECTIONS, TcpMotion
from fosplan.core.checks import as_array, check_positive
from fosplan.core.constants import GRAVITY_BASE
from fosplan.errors import ShapeError, ValidationError

__all__ = ["STANDARD_GRAVITY", "Loads", "check_edge_directions", "package_loads"]

logger = logging.getLogger(__name__)

#: Gravity vector of a z-up robot base frame, m/s^2.
#: Gravity in the base frame (z up), m/s^2: :data:`fosplan.core.constants.GRAVITY_BASE`.
STANDARD_GRAVITY: tuple[float, float, float] = GRAVITY_BASE


@dataclass(frozen=True, eq=False)
class Loads:
    """Pseudo load and its lateral and axial components at ``T`` frames (Eq. 9).

    Parameters
    ----------
    phi : ndarray, shape (T, 3)
        Pseudo load φ = R^T m (g − a_TCP) the package exerts on the gripper, in TCP
        axes, N.
    lateral : ndarray, shape (T, J)
        L_l,j = φ · v_j, load toward edge j, N (J = 4 edges for the default package).
    axial : ndarray, shape (T,)
        L_a = φ · z_TCP, load along the gripper axis into the package, N (> 0 pulls
        the package off the cup).

    All arrays are read-only float64.
    """

    phi: np.ndarray
    lateral: np.ndarray
    axial: np.ndarray

    def __post_init__(self) -> None:
        phi = as_array("phi", self.phi, (None, 3), unit="N")
        n = phi.shape[0]
        lat = as_array("lateral", self.lateral, (n, None), unit="N")
        ax = as_array("axial", self.axial, (n,), unit="N")
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "lateral", lat)
        object.__setattr__(self, "axial", ax)

    def __len__(self) -> int:
        return int(self.phi.shape[0])


def check_edge_directions(edge_directions: object) -> np.ndarray:
    """Edge directions as a read-only (J, 3) array of unit vectors in the TCP x-y plane.

    Raises
    ------
    ShapeError
        When the array is not (J, 3) with J >= 1.
    ValidationError
        When a direction is not finite, not of unit length or not in the plane z = 0
        (to 1e-9).
    """
    v = np.asarray(edge_directions, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 1:
        raise ShapeError.expected("edge_directions", v.shape, "(J, 3) with J >= 1")
    v = as_array("edge_directions", v, (None, 3))
    norms = np.linalg.norm(v, axis=1)
    if not np.allclose(norms, 1.0, atol=1e-9) or not np.allclose(v[:, 2], 0.0, atol=1e-9):
        raise ValidationError(
            "edge_directions must be unit vectors in the TCP x-y plane (z = 0); got "
            f"norms {np.round(norms, 6).tolist()} and z {np.round(v[:, 2], 6).tolist()}"
        )
    return v


def package_loads(
    tcp: TcpMotion,
    mass_kg: float,
    edge_directions: np.ndarray = DEFAULT_EDGE_DIRECTIONS,
    gravity: np.ndarray | tuple[float, float, float] = STANDARD_GRAVITY,
) -> Loads:
    """Lateral and axial loads of a package of mass ``mass_kg`` along a TCP motion (Eq. 9).

    Parameters
    ----------
    tcp : TcpMotion
        TCP motion at ``T`` frames in the robot base frame; uses ``rotation``
        (T, 3, 3) and ``linear_acceleration`` (T, 3), m/s^2.
    mass_kg : float
        Package mass m, kg (> 0).
    edge_directions : ndarray, shape (J, 3)
        Unit edge directions v_j in the TCP frame, in the TCP x-y plane
        (default: :data:`fosplan.core.DEFAULT_EDGE_DIRECTIONS`, +x, +y, -x, -y).
    gravity : ndarray, shape (3,)
        Gravitational acceleration in the base frame, m/s^2 (default z up, standard
        gravity 9.80665).

    Returns
    -------
    Loads
        φ (T, 3) in TCP axes, lateral (T, J) and axial (T,) loads, N.

    Notes
    -----
    φ = m (g − a_TCP) treats the package as a point mass at the TCP: centripetal and
    Euler accelerations of its centre-of-mass offset from the TCP are neglected.
    """
    if not isinstance(tcp, TcpMotion):
        raise ValidationError(f"tcp must be a TcpMotion, got {type(tcp).__name__}")
    m = check_positive("mass_kg", mass_kg, unit="kg")
    v = check_edge_directions(edge_directions)
    g = as_array("gravity", gravity, (3,), unit="m/s^2")
    phi_world = m * (g[None, :] - tcp.linear_acceleration)  # (T, 3), N
    # Columns of R are the TCP axes in the base frame: φ_tcp = R^T φ_world.
    phi = np.einsum("tij,ti->tj", tcp.rotation, phi_world)
    lateral = phi @ v.T  # Eq. 9: L_l,j = φ · v_j
    axial = phi[:, 2]  # Eq. 9: L_a = φ · v_a, v_a = TCP z = (0, 0, 1) in TCP axes
    logger.debug("loads of a %.3g kg package at %d frames: |L_l| <= %.3g N, L_a in "
                 "[%.3g, %.3g] N", m, len(tcp), float(np.abs(lateral).max(initial=0.0)),
                 float(axial.min(initial=np.inf)), float(axial.max(initial=-np.inf)))
    return Loads(phi=phi, lateral=lateral, axial=axial)
